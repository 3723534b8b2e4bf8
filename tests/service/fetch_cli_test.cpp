// `moura fetch` against a real HTTP server on 127.0.0.1.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <string>

#include "support/http_server.hpp"
#include "test_support.hpp"

namespace moura::test {
namespace {

TEST(MouraFetch, WritesTheServedDaysAsIaga2002FilesAndLogsEveryAttempt) {
  MOURA_REQUIRE_SHARED();
  const std::string d29 = read_all(iaga_data("esk20031029dmin.min"));
  const std::string d30 = read_all(iaga_data("esk20031030dmin.min"));
  std::atomic<int> n{0};
  HttpServer server([&](const std::string& target) {
    if (++n == 1) return HttpReply{500, "text/plain", "oops"};
    return HttpReply{200, "text/plain", target.find("2003-10-29") != std::string::npos ? d29 : d30};
  });
  TempDir dir;
  const RunResult r =
      run_moura("fetch --observatory ESK --start 2003-10-29 --days 2 --attempts 2 --base-url " +
                    server.base_url() + " --out '" + (dir / "ref").string() + "'",
                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Served as conformant IAGA-2002, written back byte for byte.
  EXPECT_EQ(read_all(dir / "ref" / "esk20031029dmin.min"), d29);
  EXPECT_EQ(read_all(dir / "ref" / "esk20031030dmin.min"), d30);
  const std::string log = read_all(dir / "ref" / "fetch-log.jsonl");
  EXPECT_NE(log.find("\"outcome\":\"HTTP status 500\""), std::string::npos) << log;
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 3);
}

TEST(MouraFetch, AFailingServerGivesExit1AndSaysWhy) {
  HttpServer server([&](const std::string&) { return HttpReply{200, "text/html", "<html>down</html>"}; });
  TempDir dir;
  const RunResult r = run_moura("fetch --start 2013-06-28 --attempts 1 --base-url " + server.base_url() +
                                    " --out '" + (dir / "ref").string() + "'",
                                dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("HTML page"), std::string::npos) << r.err;
  EXPECT_EQ(run_moura("fetch --start 2013-13-01 --out x", dir).exit_code, 2);
}

}  // namespace
}  // namespace moura::test
