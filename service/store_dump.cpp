#include "service/store_dump.hpp"

#include <sqlite3.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "service/store.hpp"

namespace moura {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kTableCount = 12;

struct Db {
  sqlite3* db = nullptr;
  ~Db() {
    if (db) sqlite3_close(db);
  }
};

struct Statement {
  sqlite3_stmt* st = nullptr;
  ~Statement() {
    if (st) sqlite3_finalize(st);
  }
};

bool open_db(const std::string& path, Db& d, std::string& error) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    error = fmt::format("{}: no such store", path);
    return false;
  }
  if (sqlite3_open_v2(path.c_str(), &d.db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    error = fmt::format("{}: {}", path, d.db ? sqlite3_errmsg(d.db) : "cannot open");
    return false;
  }
  return true;
}

// The schema's version and its tables must be the ones known here.
bool check_tables(const std::string& path, Db& d, std::string& error) {
  Statement v;
  if (sqlite3_prepare_v2(d.db, "PRAGMA user_version", -1, &v.st, nullptr) != SQLITE_OK ||
      sqlite3_step(v.st) != SQLITE_ROW) {
    error = fmt::format("{}: not a store ({})", path, sqlite3_errmsg(d.db));
    return false;
  }
  const int version = sqlite3_column_int(v.st, 0);
  if (version != kSchemaVersion) {
    error = fmt::format("{}: schema {}, not {} (open it with moura serve or moura reprocess first)", path,
                        version, kSchemaVersion);
    return false;
  }
  Statement t;
  if (sqlite3_prepare_v2(d.db, "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name", -1, &t.st,
                         nullptr) != SQLITE_OK) {
    error = fmt::format("{}: {}", path, sqlite3_errmsg(d.db));
    return false;
  }
  std::set<std::string> known;
  for (const StoreTable& k : store_tables())
    known.insert(k.name);
  while (sqlite3_step(t.st) == SQLITE_ROW) {
    const std::string name = reinterpret_cast<const char*>(sqlite3_column_text(t.st, 0));
    if (!known.contains(name) && !name.starts_with("sqlite_")) {
      error = fmt::format("{}: table {} is not known to the store's comparison (service/store_dump.cpp)",
                          path, name);
      return false;
    }
  }
  return true;
}

StoreValue value_of(sqlite3_stmt* st, int c) {
  StoreValue v;
  v.type = sqlite3_column_type(st, c);
  switch (v.type) {
    case SQLITE_INTEGER:
      v.bytes = std::to_string(sqlite3_column_int64(st, c));
      break;
    case SQLITE_FLOAT: {
      const double d = sqlite3_column_double(st, c);
      std::uint64_t bits;
      std::memcpy(&bits, &d, sizeof bits);
      v.bytes = fmt::format("{:016x}", bits);
      break;
    }
    case SQLITE_TEXT:
    case SQLITE_BLOB: {
      const void* p = sqlite3_column_blob(st, c);
      v.bytes.assign(static_cast<const char*>(p ? p : ""),
                     static_cast<std::size_t>(sqlite3_column_bytes(st, c)));
      break;
    }
    default:
      break;
  }
  return v;
}

// One table's rows, one at a time.
class Cursor {
 public:
  // The rows of table i in its primary key's order (fetch_log, keyed by a row id that the order of
  // commits gives, by its values instead).
  bool open(Db& d, std::size_t table, std::string& error) {
    const char* sql;
    switch (table) {
      case 0:
        sql = "SELECT * FROM minutes ORDER BY station, time_ns";
        break;
      case 1:
        sql = "SELECT * FROM reference_minutes ORDER BY observatory, time_ns";
        break;
      case 2:
        sql = "SELECT * FROM comparisons ORDER BY station, time_ns";
        break;
      case 3:
        sql = "SELECT * FROM estimates ORDER BY station, axis, time_ns";
        break;
      case 4:
        sql = "SELECT * FROM rotation_estimates ORDER BY station, sensor, time_ns";
        break;
      case 5:
        sql = "SELECT * FROM storm_events ORDER BY station, source, onset_ns";
        break;
      case 6:
        sql = "SELECT * FROM kindex ORDER BY station, source, start_ns";
        break;
      case 7:
        sql = "SELECT * FROM suppressions ORDER BY station, day, axis, reason";
        break;
      case 8:
        sql = "SELECT * FROM state ORDER BY name";
        break;
      case 9:
        sql = "SELECT * FROM samples ORDER BY station, time_ns";
        break;
      case 10:
        sql = "SELECT * FROM fetch_days ORDER BY observatory, day";
        break;
      default:
        sql =
            "SELECT time_ns, url, status, outcome, seconds FROM fetch_log ORDER BY time_ns, url, status, "
            "outcome, "
            "seconds";
        break;
    }
    if (sqlite3_prepare_v2(d.db, sql, -1, &st_.st, nullptr) != SQLITE_OK) {
      error = sqlite3_errmsg(d.db);
      return false;
    }
    for (int c = 0; c < sqlite3_column_count(st_.st); ++c)
      columns_.emplace_back(sqlite3_column_name(st_.st, c));
    return true;
  }
  // False at the end (or on an error: error() says).
  bool next(std::vector<StoreValue>& row) {
    const int rc = sqlite3_step(st_.st);
    if (rc != SQLITE_ROW) {
      if (rc != SQLITE_DONE) error_ = sqlite3_errstr(rc);
      return false;
    }
    row.clear();
    for (int c = 0; c < static_cast<int>(columns_.size()); ++c)
      row.push_back(value_of(st_.st, c));
    return true;
  }
  const std::vector<std::string>& columns() const { return columns_; }
  const std::string& error() const { return error_; }

 private:
  Statement st_;
  std::vector<std::string> columns_;
  std::string error_;
};

std::string key_text(const StoreTable& t, const std::vector<StoreValue>& row) {
  std::string k;
  for (int c = 0; c < t.key_columns && c < static_cast<int>(row.size()); ++c)
    k += (c ? ", " : "") + row[static_cast<std::size_t>(c)].text();
  return "(" + k + ")";
}

bool read_file(const fs::path& p, std::string& out) {
  std::ifstream in(p, std::ios::binary);
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return static_cast<bool>(in) || in.eof();
}

std::vector<std::string> tree(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec))
    if (e.is_regular_file()) out.push_back(fs::relative(e.path(), dir).string());
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

std::string StoreValue::text() const {
  switch (type) {
    case SQLITE_INTEGER:
      return bytes;
    case SQLITE_FLOAT: {
      std::uint64_t bits = std::stoull(bytes, nullptr, 16);
      double d;
      std::memcpy(&d, &bits, sizeof d);
      return fmt::format("{:.17g}", d);
    }
    case SQLITE_TEXT:
    case SQLITE_BLOB: {
      const bool printable = std::all_of(bytes.begin(), bytes.end(), [](char c) {
        return static_cast<unsigned char>(c) >= 0x20 && c != 0x7f;
      });
      if (printable && bytes.size() <= 400) {
        std::string q = "\"";
        for (char c : bytes)
          q += c == '"' || c == '\\' ? std::string("\\") + c : std::string(1, c);
        return q + "\"";
      }
      const auto crc =
          crc32(0L, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size()));
      return fmt::format("<{} of {} bytes, CRC-32 {:08x}>", type == SQLITE_TEXT ? "text" : "blob",
                         bytes.size(), crc);
    }
    default:
      return "NULL";
  }
}

const std::vector<StoreTable>& store_tables() {
  static const std::vector<StoreTable> t{{"minutes", 2},   {"reference_minutes", 2},  {"comparisons", 2},
                                         {"estimates", 3}, {"rotation_estimates", 3}, {"storm_events", 3},
                                         {"kindex", 3},    {"suppressions", 4},       {"state", 1},
                                         {"samples", 2},   {"fetch_days", 2},         {"fetch_log", 5}};
  static_assert(kTableCount == 12);
  return t;
}

bool for_each_store_row(const std::string& path,
                        const std::function<bool(const StoreTable&, const std::vector<std::string>&,
                                                 const std::vector<StoreValue>&)>& row,
                        std::string& error) {
  Db d;
  if (!open_db(path, d, error) || !check_tables(path, d, error)) return false;
  const std::vector<StoreTable>& tables = store_tables();
  for (std::size_t i = 0; i < tables.size(); ++i) {
    Cursor c;
    if (!c.open(d, i, error)) {
      error = fmt::format("{}: {}: {}", path, tables[i].name, error);
      return false;
    }
    std::vector<StoreValue> values;
    while (c.next(values))
      if (!row(tables[i], c.columns(), values)) return true;
    if (!c.error().empty()) {
      error = fmt::format("{}: {}: {}", path, tables[i].name, c.error());
      return false;
    }
  }
  return true;
}

bool compare_stores(const std::string& a, const std::string& b, StoreComparison& out, std::string& error) {
  out = {};
  Db da, db;
  if (!open_db(a, da, error) || !check_tables(a, da, error) || !open_db(b, db, error) ||
      !check_tables(b, db, error))
    return false;
  const std::vector<StoreTable>& tables = store_tables();
  for (std::size_t i = 0; i < tables.size(); ++i) {
    const StoreTable& t = tables[i];
    Cursor ca, cb;
    if (!ca.open(da, i, error) || !cb.open(db, i, error)) {
      error = fmt::format("{}: {}", t.name, error);
      return false;
    }
    ++out.tables;
    std::vector<StoreValue> ra, rb;
    for (;;) {
      const bool ha = ca.next(ra), hb = cb.next(rb);
      if (!ca.error().empty() || !cb.error().empty()) {
        error = fmt::format("{}: {}", t.name, ca.error().empty() ? cb.error() : ca.error());
        return false;
      }
      if (!ha && !hb) break;
      if (ha != hb) {
        out.difference =
            fmt::format("table {}: row {} only in {}", t.name, key_text(t, ha ? ra : rb), ha ? a : b);
        return true;
      }
      ++out.rows;
      for (std::size_t c = 0; c < ra.size(); ++c)
        if (!(ra[c] == rb[c])) {
          const bool same_key =
              std::equal(ra.begin(), ra.begin() + std::min<long>(t.key_columns, ra.size()), rb.begin());
          out.difference =
              same_key ? fmt::format("table {}: row {}: column {}: {} in {}, {} in {}", t.name,
                                     key_text(t, ra), ca.columns()[c], ra[c].text(), a, rb[c].text(), b)
                       : fmt::format("table {}: row {} in {} where {} has row {}", t.name, key_text(t, ra), a,
                                     b, key_text(t, rb));
          return true;
        }
    }
  }
  return true;
}

std::string compare_trees(const std::string& a, const std::string& b, std::uint64_t& files) {
  files = 0;
  const std::vector<std::string> ta = tree(a), tb = tree(b);
  for (std::size_t i = 0; i < std::max(ta.size(), tb.size()); ++i) {
    if (i >= ta.size() || i >= tb.size() || ta[i] != tb[i]) {
      const bool in_a = i < ta.size() && (i >= tb.size() || ta[i] < tb[i]);
      return fmt::format("{} only in {}", in_a ? ta[i] : tb[i], in_a ? a : b);
    }
    std::string x, y;
    if (!read_file(fs::path(a) / ta[i], x) || !read_file(fs::path(b) / tb[i], y))
      return fmt::format("{}: cannot be read", ta[i]);
    if (x != y) {
      const auto at = std::mismatch(x.begin(), x.end(), y.begin(), y.end());
      return fmt::format("{}: differs from byte {} ({} and {} bytes)", ta[i], at.first - x.begin(), x.size(),
                         y.size());
    }
    ++files;
  }
  return "";
}

}  // namespace moura
