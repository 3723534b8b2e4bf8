// The tests' and benchmarks' HTTP server: the loopback server of `moura demo`
// (service/cli/daemon/loopback_http.hpp) answering with what a handler gives, and able to misbehave
// the way real servers do (error statuses, HTML pages served with 200, bodies cut short, stalls,
// slow answers, connections closed without a word).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "service/cli/daemon/loopback_http.hpp"

namespace moura {

struct HttpReply {
  enum class Mode { normal, truncate, stall, close_silently };
  int status = 200;
  std::string content_type = "text/plain";
  std::string body;
  Mode mode = Mode::normal;
  int delay_ms = 0;  // before answering
  int stall_ms = 0;  // stall: after half the body, wait this long, then close
};

class HttpServer {
 public:
  using Handler = std::function<HttpReply(const std::string& target)>;

  explicit HttpServer(Handler handler) : handler_(std::move(handler)) {}
  ~HttpServer() { stop_ = true; }  // cuts a delay or stall short; then server_ stops

  std::string base_url() const { return server_.base_url(); }
  int port() const { return server_.port(); }
  std::vector<std::string> requests() const { return server_.requests(); }

 private:
  void respond(int c, const std::string& target) {
    const HttpReply r = handler_(target);
    if (r.delay_ms > 0) sleep_ms(r.delay_ms);
    if (r.mode == HttpReply::Mode::close_silently) return;
    LoopbackHttpServer::send_all(c, LoopbackHttpServer::head(r.status, r.content_type, r.body.size()));
    if (r.mode == HttpReply::Mode::normal) {
      LoopbackHttpServer::send_all(c, r.body);
    } else {
      LoopbackHttpServer::send_all(c, r.body.substr(0, r.body.size() / 2));
      if (r.mode == HttpReply::Mode::stall) sleep_ms(r.stall_ms);
    }
  }

  void sleep_ms(int ms) {
    for (int t = 0; t < ms && !stop_; t += 10)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  Handler handler_;
  std::atomic<bool> stop_{false};
  // Last: it starts serving once the rest is made, and is stopped (its thread joined) first.
  LoopbackHttpServer server_{[this](int c, const std::string& target) { respond(c, target); }};
};

}  // namespace moura
