// The reference observatory of the tests and benchmarks that drive the real `moura serve`: the
// synthetic field (service/synthetic_reference.hpp) served on 127.0.0.1, published 10 minutes after
// the fact on a clock that runs like the service's (`speed` times the wall clock from `origin`).
#pragma once

#include <chrono>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include "core/time.hpp"
#include "service/synthetic_reference.hpp"
#include "support/http_server.hpp"

namespace moura::test {

inline constexpr TimeNs kStart = 1361404800LL * kNsPerSecond;  // 2013-02-21T00:00:00Z

class ReferenceServer {
 public:
  ReferenceServer(const SyntheticFieldConfig& field, double speed, TimeNs origin = kStart)
      : field_(field), speed_(speed), origin_(origin) {}
  std::function<HttpReply(const std::string&)> fault;  // when set and it answers, that answer is given
  std::string base_url() const { return server_.base_url() + "/GIN_V1"; }
  std::vector<std::string> requests() const { return server_.requests(); }
  void restart_clock(TimeNs at) {
    std::lock_guard l(mu_);
    origin_ = at;
    wall0_ = std::chrono::steady_clock::now();
  }
  TimeNs now() const {
    std::lock_guard l(mu_);
    return origin_ + static_cast<TimeNs>(
                         std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0_).count() *
                         speed_ * 1e9);
  }

 private:
  HttpReply answer(const std::string& target) {
    if (fault) {
      HttpReply r = fault(target);
      if (r.status != 0) return r;
    }
    const auto req = parse_gin_request(target);
    if (!req) return HttpReply{404, "text/plain", "no such request\n"};
    return HttpReply{200, "text/plain",
                     synthetic_iaga(field_, "SPT", req->first_day, req->days, now() - 600 * kNsPerSecond)};
  }
  SyntheticFieldConfig field_;
  double speed_;
  mutable std::mutex mu_;
  TimeNs origin_;
  std::chrono::steady_clock::time_point wall0_ = std::chrono::steady_clock::now();
  HttpServer server_{[this](const std::string& t) { return answer(t); }};
};

}  // namespace moura::test
