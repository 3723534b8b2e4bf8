// Rules the sources of service/, intermagnet/, fusion/ and core/ keep, checked by reading them (so
// that a change that breaks one fails here, not in an audit): the layers include only what they may
// (docs/architecture.md); nothing there starts another program, so no configuration string can reach
// a shell; SQL is compiled-in text with bound parameters, never formatted; TLS is always verified and
// no configuration key can turn that off.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <regex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "intermagnet/http.hpp"
#include "service/config.hpp"
#include "test_support.hpp"

namespace moura::test {
namespace {

namespace fs = std::filesystem;

struct Source {
  std::string path;  // relative to the source tree
  std::string code;  // comments blanked out, string literals kept
  std::string bare;  // comments and string literals blanked out
};

// Blanks comments (and, for `bare`, the insides of string and character literals) with spaces, so
// that offsets still line up and a rule never trips on prose or on text the code prints.
void strip(const std::string& in, std::string& code, std::string& bare) {
  code = bare = in;
  enum { normal, line_comment, block_comment, string, character, raw } st = normal;
  std::string raw_end;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const char c = in[i], n = i + 1 < in.size() ? in[i + 1] : '\0';
    switch (st) {
      case normal:
        if (c == '/' && n == '/') {
          st = line_comment;
        } else if (c == '/' && n == '*') {
          st = block_comment;
        } else if (c == 'R' && n == '"' && (i == 0 || !std::isalnum(static_cast<unsigned char>(in[i - 1])))) {
          const std::size_t open = in.find('(', i + 2);
          raw_end = ")" + in.substr(i + 2, open - i - 2) + "\"";
          st = raw;
          i = open;
          continue;
        } else if (c == '"') {
          st = string;
          continue;
        } else if (c == '\'') {
          st = character;
          continue;
        } else {
          continue;
        }
        code[i] = bare[i] = ' ';
        break;
      case line_comment:
        if (c == '\n') {
          st = normal;
          continue;
        }
        code[i] = bare[i] = ' ';
        break;
      case block_comment:
        if (c == '*' && n == '/') {
          code[i] = code[i + 1] = bare[i] = bare[i + 1] = ' ';
          ++i;
          st = normal;
          continue;
        }
        if (c != '\n') code[i] = bare[i] = ' ';
        break;
      case string:
      case character:
        if (c == '\\') {
          bare[i] = ' ';
          if (i + 1 < in.size()) bare[i + 1] = ' ';
          ++i;
          continue;
        }
        if (c == (st == string ? '"' : '\'')) {
          st = normal;
          continue;
        }
        bare[i] = ' ';
        break;
      case raw:
        if (in.compare(i, raw_end.size(), raw_end) == 0) {
          i += raw_end.size() - 1;
          st = normal;
          continue;
        }
        if (c != '\n') bare[i] = ' ';
        break;
    }
  }
}

const std::vector<Source>& sources() {
  static const std::vector<Source> all = [] {
    std::vector<Source> out;
    const fs::path root = MOURA_SOURCE_DIR;
    for (const char* dir : {"service", "intermagnet", "fusion", "core"})
      for (const auto& e : fs::recursive_directory_iterator(root / dir)) {
        const std::string ext = e.path().extension().string();
        if (!e.is_regular_file() ||
            (ext != ".cpp" && ext != ".hpp" && ext != ".h" && ext != ".c" && ext != ".in"))
          continue;
        Source s;
        s.path = fs::relative(e.path(), root).string();
        strip(read_all(e.path()), s.code, s.bare);
        out.push_back(std::move(s));
      }
    return out;
  }();
  return all;
}

std::size_t line_of(const std::string& text, std::size_t offset) {
  return 1 +
         static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<long>(offset), '\n'));
}

// Every match of `re` in `text` as "path:line: match".
std::vector<std::string> find(const Source& s, const std::string& text, const std::regex& re) {
  std::vector<std::string> out;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator(); ++it)
    out.push_back(s.path + ":" + std::to_string(line_of(text, static_cast<std::size_t>(it->position()))) +
                  ": " + it->str());
  return out;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v)
    s += "  " + x + "\n";
  return s;
}

// The arguments of each call of a function whose name matches `name` (a regex), split at top-level
// commas, with the call's offset.
struct Call {
  std::size_t offset;
  std::vector<std::string> args;
};
std::vector<Call> calls(const Source& s, const std::string& name) {
  std::vector<Call> out;
  const std::regex re("\\b(" + name + ")\\s*\\(");
  for (auto it = std::sregex_iterator(s.bare.begin(), s.bare.end(), re); it != std::sregex_iterator(); ++it) {
    std::size_t i = static_cast<std::size_t>(it->position() + it->length());
    int depth = 1;
    Call c{static_cast<std::size_t>(it->position()), {""}};
    for (; i < s.bare.size() && depth > 0; ++i) {
      const char b = s.bare[i];
      if (b == '(' || b == '{' || b == '[') ++depth;
      if (b == ')' || b == '}' || b == ']') --depth;
      if (depth == 0) break;
      if (depth == 1 && b == ',') {
        c.args.emplace_back();
        continue;
      }
      c.args.back() += s.code[i];  // the text with its literals
    }
    for (auto& a : c.args) {
      a.erase(0, a.find_first_not_of(" \n\t"));
      a.erase(a.find_last_not_of(" \n\t") + 1);
    }
    out.push_back(std::move(c));
  }
  return out;
}

TEST(SourceRules, TheSourcesAreFound) {
  EXPECT_GT(sources().size(), 40u);
  bool store = false;
  for (const auto& s : sources())
    store = store || s.path == "service/store.cpp";
  EXPECT_TRUE(store);
}

// The project headers a source includes (`#include "dir/file.hpp"`), with their lines.
struct Include {
  std::size_t line;
  std::string path;
};
std::vector<Include> project_includes(const std::string& code) {
  std::vector<Include> out;
  std::size_t line = 0, begin = 0;
  while (begin <= code.size()) {
    std::size_t end = code.find('\n', begin);
    if (end == std::string::npos) end = code.size();
    ++line;
    std::string_view l(code.data() + begin, end - begin);
    const std::size_t hash = l.find_first_not_of(" \t");
    if (hash != std::string_view::npos && l[hash] == '#') {
      std::string_view rest = l.substr(hash + 1);
      rest.remove_prefix(std::min(rest.find_first_not_of(" \t"), rest.size()));
      if (rest.starts_with("include")) {
        const std::size_t open = rest.find('"'), close = rest.rfind('"');
        if (open != std::string_view::npos && close > open)
          out.push_back({line, std::string(rest.substr(open + 1, close - open - 1))});
      }
    }
    begin = end + 1;
  }
  return out;
}

// What a layer may include of the project: core/ nothing but itself; fusion/ and intermagnet/ core/
// and themselves, side by side; service/ everything below it. A quoted include that names no layer
// (idlc's generated `moura.h`) belongs to service/ alone.
std::vector<std::string> layering_violations(const Source& s) {
  static const std::vector<std::pair<std::string, std::vector<std::string>>> kMay{
      {"core", {"core"}},
      {"fusion", {"core", "fusion"}},
      {"intermagnet", {"core", "intermagnet"}},
      {"service", {"core", "fusion", "intermagnet", "service", ""}},
  };
  const std::string layer = s.path.substr(0, s.path.find('/'));
  std::vector<std::string> out;
  for (const auto& [name, allowed] : kMay) {
    if (name != layer) continue;
    for (const auto& inc : project_includes(s.code)) {
      const std::size_t slash = inc.path.find('/');
      const std::string target = slash == std::string::npos ? "" : inc.path.substr(0, slash);
      if (std::find(allowed.begin(), allowed.end(), target) == allowed.end())
        out.push_back(s.path + ":" + std::to_string(inc.line) + ": " + layer + "/ includes \"" + inc.path +
                      "\"");
    }
  }
  return out;
}

TEST(SourceRules, EachLayerIncludesOnlyWhatItMay) {
  std::vector<std::string> found;
  std::size_t core = 0;
  for (const auto& s : sources()) {
    core += s.path.starts_with("core/");
    for (auto& f : layering_violations(s))
      found.push_back(f);
  }
  EXPECT_GT(core, 2u);
  EXPECT_TRUE(found.empty()) << "a layer includes what it may not (docs/architecture.md):\n" << joined(found);
}

// The rule's own check: an include across the layers is caught, with its line, and a commented-out
// one or one of the layer's own is not.
TEST(SourceRules, TheLayeringRuleCatchesWhatItLooksFor) {
  const auto check = [](const std::string& path, const std::string& text) {
    Source s{path, "", ""};
    strip(text, s.code, s.bare);
    return layering_violations(s);
  };
  const std::string text =
      "#include <vector>\n#include \"core/time.hpp\"\n// #include \"service/store.hpp\"\n"
      "  #  include \"service/store.hpp\"\n#include \"fusion/raw_frame.hpp\"\n#include \"moura.h\"\n";
  const auto core = check("core/x.hpp", text);
  ASSERT_EQ(core.size(), 3u) << joined(core);
  EXPECT_EQ(core[0], "core/x.hpp:4: core/ includes \"service/store.hpp\"");
  EXPECT_EQ(check("fusion/x.cpp", text).size(), 2u);       // service/, and moura.h
  EXPECT_EQ(check("intermagnet/x.cpp", text).size(), 3u);  // service/, fusion/ and moura.h
  EXPECT_TRUE(check("service/x.cpp", text).empty());
}

// The `moura` front end (service/main.cpp) and the offline tools it runs (service/cli/, but fetch.cpp)
// include of the project only what moura_tools links: core/, fusion/, intermagnet/'s IAGA-2002 and HAPI
// CSV, service/cli/ and the files of moura_config and moura_common; never the daemon, DDS, the store or
// the HTTP client, which are the module's (service/CMakeLists.txt checks the links, this the includes).
bool is_front_end_source(const std::string& path) {
  if (path == "service/main.cpp") return true;
  return path.starts_with("service/cli/") && !path.starts_with("service/cli/daemon/") &&
         path != "service/cli/fetch.cpp";
}

std::vector<std::string> front_end_violations(const Source& s) {
  static const std::vector<std::string> kMay{"core/",
                                             "fusion/",
                                             "intermagnet/iaga2002",
                                             "intermagnet/frame.hpp",
                                             "intermagnet/hapi_csv.hpp",
                                             "service/cli/",
                                             "service/config.hpp",
                                             "service/atomic_file.hpp",
                                             "service/raw_frame_file.hpp",
                                             "service/rows.hpp",
                                             "service/version.hpp"};
  std::vector<std::string> out;
  if (!is_front_end_source(s.path)) return out;
  for (const auto& inc : project_includes(s.code)) {
    const bool may =
        !inc.path.starts_with("service/cli/daemon/") &&
        std::any_of(kMay.begin(), kMay.end(), [&](const std::string& m) { return inc.path.starts_with(m); });
    if (!may)
      out.push_back(s.path + ":" + std::to_string(inc.line) + ": the front end's tools include \"" +
                    inc.path + "\"");
  }
  return out;
}

TEST(SourceRules, TheFrontEndAndItsToolsIncludeNothingOfTheModule) {
  std::vector<std::string> found;
  std::size_t tools = 0;
  for (const auto& s : sources()) {
    tools += is_front_end_source(s.path);
    for (auto& f : front_end_violations(s))
      found.push_back(f);
  }
  EXPECT_GT(tools, 8u);
  EXPECT_TRUE(found.empty()) << "the front end includes what only the module may (docs/architecture.md §2):\n"
                             << joined(found);
  // The rule's own check.
  Source s{"service/cli/x.cpp", "", ""};
  strip(
      "#include \"service/cli/shared.hpp\"\n#include \"intermagnet/iaga2002.hpp\"\n"
      "#include \"intermagnet/reference_client.hpp\"\n#include \"service/store.hpp\"\n"
      "#include \"service/cli/daemon/serve.hpp\"\n",
      s.code, s.bare);
  const auto caught = front_end_violations(s);
  ASSERT_EQ(caught.size(), 3u) << joined(caught);
  EXPECT_EQ(caught[0],
            "service/cli/x.cpp:3: the front end's tools include \"intermagnet/reference_client.hpp\"");
  s.path = "service/cli/fetch.cpp";
  EXPECT_TRUE(front_end_violations(s).empty());
}

// The design the code relies on travels with it: a source cites the project's own docs (each
// `docs/NAME.md` it names exists), never a notes file outside the repository.
TEST(SourceRules, TheCodeCitesOnlyTheProjectsOwnDocs) {
  const fs::path root = MOURA_SOURCE_DIR;
  std::vector<std::string> found;
  std::size_t cites = 0;
  for (const auto& s : sources()) {
    const std::string text = read_all(root / s.path);
    for (const char* outside : {"DESIGN.md", "STYLE.md", "shared/notes"})
      for (std::size_t at = text.find(outside); at != std::string::npos; at = text.find(outside, at + 1))
        found.push_back(s.path + ":" + std::to_string(line_of(text, at)) + ": cites " + outside);
    for (std::size_t at = text.find("docs/"); at != std::string::npos; at = text.find("docs/", at + 1)) {
      std::size_t end = at + 5;
      while (end < text.size() && (std::isalnum(static_cast<unsigned char>(text[end])) || text[end] == '_' ||
                                   text[end] == '-' || text[end] == '.'))
        ++end;
      std::string doc = text.substr(at, end - at);
      while (!doc.empty() && doc.back() == '.')
        doc.pop_back();
      if (!doc.ends_with(".md")) continue;
      ++cites;
      if (!fs::exists(root / doc))
        found.push_back(s.path + ":" + std::to_string(line_of(text, at)) + ": cites " + doc +
                        ", which is not there");
    }
  }
  EXPECT_GT(cites, 20u);
  EXPECT_TRUE(found.empty()) << joined(found);
}

// No shell, and no other program either: the service opens files, sockets and a serial line, and
// spawns nothing, so no string of a config file can end up on a command line.
TEST(SourceRules, NothingStartsAProgramOrAShell) {
  const std::regex spawn(
      R"(\b(std\s*::\s*)?(system|popen|fork|vfork|execl|execlp|execle|execv|execvp|execvpe|execve|fexecve|)"
      R"(posix_spawn|posix_spawnp|wordexp)\s*\()");
  const std::regex shell(R"re("(/bin/sh|/bin/bash|sh|bash)"|"-c")re");
  std::vector<std::string> found;
  for (const auto& s : sources()) {
    for (auto& f : find(s, s.bare, spawn))
      found.push_back(f);
    for (auto& f : find(s, s.code, shell))
      found.push_back(f);
  }
  EXPECT_TRUE(found.empty()) << "a program or shell is started:\n" << joined(found);
}

// The rule's own check: it does catch what it looks for, and not prose about it.
TEST(SourceRules, TheSpawnRuleCatchesWhatItLooksFor) {
  std::string code, bare;
  strip(
      "// std::system(cmd) is never used\nint x = std::system(cmd.c_str()); auto p = popen(\"a\", \"r\");\n"
      "const char* s = \"system(\";\n",
      code, bare);
  const std::regex spawn(R"(\b(std\s*::\s*)?(system|popen)\s*\()");
  Source s{"x.cpp", code, bare};
  const auto f = find(s, s.bare, spawn);
  ASSERT_EQ(f.size(), 2u) << joined(f);
  EXPECT_EQ(f[0], "x.cpp:2: std::system(");
}

// The string literals of this rule are found by hand, not with a std::regex such as
// `"([^"\\]|\\.)*"`: libstdc++'s matcher recurses once or more per character it repeats over, and
// the long literals of the sources (the schema, the report's page) overflowed the stack of a build
// under AddressSanitizer, whose frames are larger.

// True when `text` is one or more ordinary string literals and the blanks between them, nothing else.
bool only_literals(const std::string& text) {
  if (text.empty()) return false;
  std::size_t i = 0;
  while (i < text.size()) {
    if (text[i] != '"') return false;
    for (++i; i < text.size() && text[i] != '"'; ++i)
      if (text[i] == '\\') ++i;
    if (i >= text.size()) return false;
    ++i;
    while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i])))
      ++i;
  }
  return true;
}

// The string literals of a source, ordinary and raw, as [first, last] offsets of their quotes: in
// `bare` the only quotes left are the literals' own, in pairs.
std::vector<std::pair<std::size_t, std::size_t>> literal_spans(const Source& s) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  for (std::size_t a = s.bare.find('"'); a != std::string::npos;) {
    const std::size_t b = s.bare.find('"', a + 1);
    if (b == std::string::npos) break;
    out.emplace_back(a, b);
    a = s.bare.find('"', b + 1);
  }
  return out;
}

// SQL is compiled-in text: every statement given to SQLite is a string literal, or a `sql` that was
// initialised with one; values go in through sqlite3_bind_*. Nothing formats or concatenates SQL
// around a value. The one exception: the migrations, compiled-in scripts run with their schema
// number (an integer) by sqlite3_exec. Returns what breaks the rule; counts the statements seen.
std::vector<std::string> sql_problems(const Source& s, int& statements) {
  const std::regex sql_keyword(R"(\b(SELECT|INSERT|UPDATE|DELETE|REPLACE|WHERE|VALUES|CREATE|DROP)\b)");
  std::vector<std::string> bad;
  const auto where = [&](std::size_t offset) {
    return s.path + ":" + std::to_string(line_of(s.code, offset));
  };
  for (const Call& c : calls(s, "sqlite3_prepare|sqlite3_prepare_v2|sqlite3_prepare_v3|sqlite3_exec")) {
    ++statements;
    if (c.args.size() < 2) {
      bad.push_back(where(c.offset) + ": cannot read the call");
      continue;
    }
    const std::string& sql = c.args[1];
    if (only_literals(sql) || sql == "sql") continue;
    const std::size_t fn = s.code.rfind("bool Store::migrate(", c.offset);
    const bool migration = s.path == "service/store.cpp" && sql == "sql.c_str()" && fn != std::string::npos &&
                           s.code.find("kMigrations[i]", fn) < c.offset;
    if (!migration) bad.push_back(where(c.offset) + ": SQL is `" + sql + "`, not a literal");
  }
  // A `sql` is a literal.
  const std::regex sql_var(R"(\bconst\s+char\s*\*\s*sql\s*=\s*)");
  for (auto it = std::sregex_iterator(s.code.begin(), s.code.end(), sql_var); it != std::sregex_iterator();
       ++it) {
    const std::size_t from = static_cast<std::size_t>(it->position() + it->length());
    const std::size_t semicolon = s.code.find(';', from);
    if (semicolon == std::string::npos) continue;
    std::string init = s.code.substr(from, semicolon - from);
    init.erase(init.find_last_not_of(" \n\t") + 1);
    if (!only_literals(init))
      bad.push_back(where(static_cast<std::size_t>(it->position())) + ": sql = " + init);
  }
  // The Store's statement cache and the report's reader take `const char*` only.
  for (const Call& c : calls(s, "prepare|column"))
    if (!c.args.empty() && c.args[0].find(".c_str()") != std::string::npos)
      bad.push_back(where(c.offset) + ": a statement from a std::string");
  // No SQL made by formatting or concatenation, and none of SQLite's own printf.
  for (const Call& c : calls(s, "format|sqlite3_mprintf|sqlite3_snprintf|sqlite3_vmprintf"))
    for (const auto& a : c.args)
      if (std::regex_search(a, sql_keyword) && a.find('"') != std::string::npos)
        bad.push_back(where(c.offset) + ": SQL formatted: " + a.substr(0, 80));
  // A literal with a `+` before or after it.
  const auto blank = [&](std::size_t i) { return std::isspace(static_cast<unsigned char>(s.code[i])) != 0; };
  for (const auto& [a, b] : literal_spans(s)) {
    std::size_t first = a, last = b;
    std::size_t before = a > 0 && s.code[a - 1] == 'R' ? a - 1 : a;
    while (before > 0 && blank(before - 1))
      --before;
    std::size_t after = b + 1;
    while (after < s.code.size() && blank(after))
      ++after;
    if (before > 0 && s.code[before - 1] == '+')
      first = before - 1;
    else if (after < s.code.size() && s.code[after] == '+')
      last = after;
    else
      continue;
    const std::string text = s.code.substr(first, last - first + 1);
    if (std::regex_search(text, sql_keyword)) bad.push_back(where(first) + ": SQL concatenated: " + text);
  }
  return bad;
}

TEST(SourceRules, SqlIsLiteralTextWithBoundParameters) {
  std::vector<std::string> bad;
  int statements = 0;
  for (const auto& s : sources())
    for (auto& b : sql_problems(s, statements))
      bad.push_back(b);
  EXPECT_GT(statements, 5) << "the rule found no statements: it reads the calls wrong";
  EXPECT_TRUE(bad.empty()) << joined(bad);
}

TEST(SourceRules, TheSqlRuleCatchesWhatItLooksFor) {
  std::string code, bare;
  strip(R"(static const char* sql = "SELECT x FROM t WHERE a = ?";
sqlite3_prepare_v2(db, sql, -1, &st, nullptr);
sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
const std::string q = fmt::format("SELECT * FROM t WHERE station = '{}'", name);
sqlite3_prepare_v2(db, q.c_str(), -1, &st, nullptr);
const char* sql = built.c_str();
std::string w = " WHERE station = '" + name + "'";
)",
        code, bare);
  Source s{"x.cpp", code, bare};
  int statements = 0;
  const auto bad = sql_problems(s, statements);
  EXPECT_EQ(statements, 3);
  ASSERT_EQ(bad.size(), 4u) << joined(bad);
  EXPECT_EQ(bad[0], "x.cpp:5: SQL is `q.c_str()`, not a literal");
  EXPECT_EQ(bad[1], "x.cpp:6: sql = built.c_str()");
  EXPECT_NE(bad[2].find("x.cpp:4: SQL formatted"), std::string::npos) << bad[2];
  EXPECT_NE(bad[3].find("x.cpp:7: SQL concatenated"), std::string::npos) << bad[3];
}

// TLS: intermagnet/http is the one HTTP client; it verifies peer and host unless told not to, and
// only code (tests of a plain-HTTP server) can tell it: no source of the service mentions the
// switch, and the loader refuses any key for it.
TEST(SourceRules, TlsVerificationCannotBeTurnedOffByConfiguration) {
  EXPECT_TRUE(intermagnet::HttpOptions{}.verify_tls);
  std::vector<std::string> found;
  const std::regex tls(R"(\bverify_tls\b|CURLOPT_SSL_VERIFY\w+|CURLOPT_PROXY_SSL_VERIFY\w+|curl_easy_init)");
  for (const auto& s : sources())
    for (auto& f : find(s, s.bare, tls))
      if (s.path != "intermagnet/http.hpp" && s.path != "intermagnet/http.cpp") found.push_back(f);
  EXPECT_TRUE(found.empty()) << "TLS is set up outside intermagnet/http:\n" << joined(found);
  const Source* http = nullptr;
  for (const auto& s : sources())
    if (s.path == "intermagnet/http.cpp") http = &s;
  ASSERT_TRUE(http);
  EXPECT_NE(http->bare.find("CURLOPT_SSL_VERIFYPEER, o.verify_tls ? 1L : 0L"), std::string::npos);
  EXPECT_NE(http->bare.find("CURLOPT_SSL_VERIFYHOST, o.verify_tls ? 2L : 0L"), std::string::npos);

  const std::string shipped = read_all(fs::path(MOURA_SOURCE_DIR) / "config" / "moura-qm.toml");
  for (const char* key : {"verify_tls = false", "insecure = true", "ssl_verify = false"}) {
    Config c;
    const ConfigResult r = parse_config(shipped + "[reference]\n" + key + "\n", "x.toml", c);
    ASSERT_FALSE(r) << key;
    EXPECT_NE(r.error->reason.find("unknown key"), std::string::npos) << r.error->to_string();
  }
}

}  // namespace
}  // namespace moura::test
