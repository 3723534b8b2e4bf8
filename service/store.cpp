#include "service/store.hpp"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string_view>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace moura {

namespace {

// Migration i takes a database from version i to i + 1 (PRAGMA user_version).
const char* const kMigrations[] = {
    // 0 -> 1
    R"sql(
CREATE TABLE minutes(
  station TEXT NOT NULL, time_ns INTEGER NOT NULL,
  b1_n REAL, b1_e REAL, b1_d REAL, b2_n REAL, b2_e REAL, b2_d REAL,
  tmp1 REAL, tmp2 REAL, coverage REAL,
  PRIMARY KEY(station, time_ns)) WITHOUT ROWID;
CREATE TABLE reference_minutes(
  observatory TEXT NOT NULL, time_ns INTEGER NOT NULL,
  x REAL, y REAL, z REAL, f REAL, data_type TEXT NOT NULL, rank INTEGER NOT NULL,
  PRIMARY KEY(observatory, time_ns)) WITHOUT ROWID;
CREATE TABLE comparisons(
  station TEXT NOT NULL, time_ns INTEGER NOT NULL,
  ref_x REAL, ref_y REAL, ref_z REAL, s1_x REAL, s1_y REAL, s1_z REAL, s2_x REAL, s2_y REAL, s2_z REAL,
  r_x1 REAL, r_y1 REAL, r_z1 REAL, r_x2 REAL, r_y2 REAL, r_z2 REAL, tmp1 REAL, tmp2 REAL,
  PRIMARY KEY(station, time_ns)) WITHOUT ROWID;
CREATE TABLE estimates(
  station TEXT NOT NULL, axis TEXT NOT NULL, time_ns INTEGER NOT NULL,
  eq22_ppm_per_c REAL, per_c REAL, stderr_per_c REAL, bias_nt REAL, temperature_span_c REAL,
  n INTEGER, status TEXT NOT NULL,
  PRIMARY KEY(station, axis, time_ns)) WITHOUT ROWID;
CREATE TABLE storm_events(
  station TEXT NOT NULL, source TEXT NOT NULL, onset_ns INTEGER NOT NULL,
  minimum_time_ns INTEGER, end_ns INTEGER, delta_h_nt REAL, class TEXT, sc_ns INTEGER, sc_nt REAL,
  PRIMARY KEY(station, source, onset_ns)) WITHOUT ROWID;
CREATE TABLE fetch_days(
  observatory TEXT NOT NULL, day INTEGER NOT NULL, minutes INTEGER NOT NULL, data_type TEXT,
  fetched_ns INTEGER, modified TEXT,
  PRIMARY KEY(observatory, day)) WITHOUT ROWID;
CREATE TABLE fetch_log(
  id INTEGER PRIMARY KEY, time_ns INTEGER NOT NULL, url TEXT, status INTEGER, outcome TEXT, seconds REAL);
CREATE INDEX fetch_log_time ON fetch_log(time_ns);
CREATE TABLE suppressions(
  station TEXT NOT NULL, day INTEGER NOT NULL, axis TEXT NOT NULL, reason TEXT NOT NULL, count INTEGER NOT NULL,
  PRIMARY KEY(station, day, axis, reason)) WITHOUT ROWID;
CREATE TABLE state(name TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;
CREATE TABLE samples(
  station TEXT NOT NULL, time_ns INTEGER NOT NULL, seq INTEGER,
  b1_n REAL, b1_e REAL, b1_d REAL, b2_n REAL, b2_e REAL, b2_d REAL, flags INTEGER,
  PRIMARY KEY(station, time_ns)) WITHOUT ROWID;
)sql",
    // 1 -> 2 (issue 16): the adopted ΔOFFSET with its σs beside the regression's, and the joint fit's
    // rotation estimates (an estimate stored before has NULL (NaN) there and source ''); and
    // storm_events.delta_h_nt becomes the observed ΔH: the latitude-scaled (Dst-equivalent) one, which
    // schema 1 kept there, moves to its own column. Schema 1 did not keep the scale, so the observed value
    // of a storm stored before is unknown: NULL.
    R"sql(
ALTER TABLE estimates ADD COLUMN source TEXT NOT NULL DEFAULT '';
ALTER TABLE estimates ADD COLUMN new_per_c REAL;
ALTER TABLE estimates ADD COLUMN sigma_per_c REAL;
ALTER TABLE estimates ADD COLUMN sigma_statistical_per_c REAL;
ALTER TABLE estimates ADD COLUMN sigma_systematic_per_c REAL;
ALTER TABLE estimates ADD COLUMN eq22_per_c REAL;
ALTER TABLE estimates ADD COLUMN eq22_sigma_per_c REAL;
ALTER TABLE estimates ADD COLUMN gain_drift_per_c REAL;
ALTER TABLE estimates ADD COLUMN gain_drift_sigma_per_c REAL;
ALTER TABLE estimates ADD COLUMN offset_gain_correlation REAL;
ALTER TABLE estimates ADD COLUMN gain_separable INTEGER NOT NULL DEFAULT 0;
ALTER TABLE estimates ADD COLUMN verdict TEXT NOT NULL DEFAULT '';
CREATE TABLE rotation_estimates(
  station TEXT NOT NULL, sensor TEXT NOT NULL, time_ns INTEGER NOT NULL,
  valid INTEGER NOT NULL, reason TEXT NOT NULL,
  matrix TEXT, configured TEXT,
  angle_n_deg REAL, angle_e_deg REAL, angle_d_deg REAL,
  sigma_n_deg REAL, sigma_e_deg REAL, sigma_d_deg REAL,
  sigma_statistical_n_deg REAL, sigma_statistical_e_deg REAL, sigma_statistical_d_deg REAL,
  sigma_systematic_n_deg REAL, sigma_systematic_e_deg REAL, sigma_systematic_d_deg REAL,
  sigma_total_deg REAL, scale_skew TEXT, scale_skew_sigma TEXT,
  tau_s REAL, tau_sigma_s REAL, clock_offset_s REAL, clock_offset_sigma_s REAL,
  adopted INTEGER NOT NULL, applied INTEGER NOT NULL, applied_since_ns INTEGER NOT NULL,
  n INTEGER, days INTEGER,
  PRIMARY KEY(station, sensor, time_ns)) WITHOUT ROWID;
ALTER TABLE storm_events ADD COLUMN delta_h_scaled_nt REAL;
UPDATE storm_events SET delta_h_scaled_nt = delta_h_nt, delta_h_nt = NULL;
)sql",
    // 2 -> 3 (issue 14): the K index of each stream per 3-hour UT interval, the running interval's
    // provisional one replaced by its final (Store::put_kindex).
    R"sql(
CREATE TABLE kindex(
  station TEXT NOT NULL, source TEXT NOT NULL, start_ns INTEGER NOT NULL,
  k INTEGER NOT NULL, range_nt REAL, range_x_nt REAL, range_y_nt REAL, minutes INTEGER NOT NULL,
  provisional INTEGER NOT NULL, k9_nt REAL NOT NULL, ak INTEGER NOT NULL, g INTEGER NOT NULL,
  PRIMARY KEY(station, source, start_ns)) WITHOUT ROWID;
)sql",
};
static_assert(std::size(kMigrations) == kSchemaVersion);

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double column_double(sqlite3_stmt* s, int i) {
  return sqlite3_column_type(s, i) == SQLITE_NULL ? kNaN : sqlite3_column_double(s, i);
}
std::string column_text(sqlite3_stmt* s, int i) {
  const unsigned char* t = sqlite3_column_text(s, i);
  return t ? reinterpret_cast<const char*>(t) : "";
}

// A 3×3 matrix (row-major) as the text of a JSON array, NaN as null, each number to the bit.
std::string matrix_text(const std::array<double, 9>& m) {
  std::string out = "[";
  for (std::size_t i = 0; i < m.size(); ++i)
    out += (i ? "," : "") + (std::isfinite(m[i]) ? fmt::format("{:.17g}", m[i]) : std::string("null"));
  return out + "]";
}
std::array<double, 9> matrix_of(const std::string& t) {
  std::array<double, 9> m;
  m.fill(kNaN);
  const char* p = t.c_str();
  for (std::size_t i = 0; i < m.size() && *p; ++i) {
    while (*p == '[' || *p == ',' || *p == ' ')
      ++p;
    if (std::strncmp(p, "null", 4) == 0) {
      p += 4;
      continue;
    }
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    if (end == p) break;
    m[i] = v;
    p = end;
  }
  return m;
}

// Why the last Store::prepare of this thread failed (a Store is used by one thread): what a Bind of
// the null statement it returned gives back from step().
thread_local int t_prepare_rc = SQLITE_OK;

// Binds in order: a small helper so that every statement is bound, never formatted. A statement
// that could not be prepared (null) binds nothing and steps to the prepare's error: Debian's SQLite
// is built without SQLITE_ENABLE_API_ARMOR, and sqlite3_clear_bindings(NULL) would crash.
class Bind {
 public:
  explicit Bind(sqlite3_stmt* s) : s_(s) {
    if (!s_) return;
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  Bind& operator()(const std::string& v) {
    if (s_) sqlite3_bind_text(s_, ++i_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Bind& operator()(double v) {
    if (!s_)
      return *this;
    else if (std::isfinite(v))
      sqlite3_bind_double(s_, ++i_, v);
    else
      sqlite3_bind_null(s_, ++i_);
    return *this;
  }
  Bind& operator()(std::int64_t v) {
    if (s_) sqlite3_bind_int64(s_, ++i_, v);
    return *this;
  }
  Bind& operator()(int v) { return (*this)(static_cast<std::int64_t>(v)); }
  Bind& blob(std::string_view v) {
    if (s_) sqlite3_bind_blob(s_, ++i_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  int step() {
    if (!s_) return t_prepare_rc != SQLITE_OK ? t_prepare_rc : SQLITE_ERROR;
    const int rc = sqlite3_step(s_);
    if (rc != SQLITE_ROW) sqlite3_reset(s_);
    return rc;
  }

 private:
  sqlite3_stmt* s_;
  int i_ = 0;
};

int done(int rc) {
  return rc == SQLITE_DONE ? SQLITE_OK : rc;
}

}  // namespace

int data_type_rank(const std::string& t) {
  if (t == "definitive") return 4;
  if (t == "quasi-definitive") return 3;
  if (t == "provisional") return 2;
  if (t == "variation") return 1;
  return 0;
}

std::unique_ptr<Store> Store::open(const std::string& path, std::string& error, bool read_only) {
  std::unique_ptr<Store> s(new Store);
  s->path_ = path;
  const int flags = read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  if (sqlite3_open_v2(path.c_str(), &s->db_, flags | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
    error = fmt::format("{}: {}", path, s->db_ ? sqlite3_errmsg(s->db_) : "cannot open");
    return nullptr;
  }
  sqlite3_busy_timeout(s->db_, 2000);
  if (!read_only) {
    // WAL: readers never block the writer; FULL: a committed minute survives a power cut too.
    char* msg = nullptr;
    if (sqlite3_exec(s->db_, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;", nullptr, nullptr, &msg) !=
        SQLITE_OK) {
      error = fmt::format("{}: {}", path, msg ? msg : sqlite3_errmsg(s->db_));
      sqlite3_free(msg);
      return nullptr;
    }
  }
  if (!s->migrate(error)) return nullptr;
  return s;
}

Store::~Store() {
  for (auto& [sql, st] : statements_)
    sqlite3_finalize(st);
  if (db_) sqlite3_close(db_);
}

std::string Store::last_error() const {
  return db_ ? sqlite3_errmsg(db_) : "no database";
}

int Store::schema_version() {
  sqlite3_stmt* s = prepare("PRAGMA user_version");
  Bind b(s);
  const int v = b.step() == SQLITE_ROW ? sqlite3_column_int(s, 0) : -1;
  sqlite3_reset(s);
  return v;
}

bool Store::migrate(std::string& error) {
  const int v = schema_version();
  if (v < 0) {
    error = fmt::format("{}: cannot read the schema version: {}", path_, last_error());
    return false;
  }
  if (v > kSchemaVersion) {
    error = fmt::format("{}: schema version {} is newer than this moura's ({}); refusing to touch it", path_,
                        v, kSchemaVersion);
    return false;
  }
  for (int i = v; i < kSchemaVersion; ++i) {
    const std::string sql = std::string("BEGIN IMMEDIATE;") + kMigrations[i] +
                            fmt::format("PRAGMA user_version={}; COMMIT;", i + 1);
    char* msg = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &msg) != SQLITE_OK) {
      error = fmt::format("{}: migration to schema {} failed: {}", path_, i + 1, msg ? msg : "");
      sqlite3_free(msg);
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      return false;
    }
  }
  return true;
}

sqlite3_stmt* Store::prepare(const char* sql) {
  for (auto& [k, st] : statements_)
    if (k == sql) return st;
  sqlite3_stmt* st = nullptr;
  if (const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &st, nullptr);
      rc != SQLITE_OK || !st) {
    // Not kept: the next call prepares it again. Bind(nullptr) steps to this error.
    sqlite3_finalize(st);
    t_prepare_rc = rc != SQLITE_OK ? sqlite3_extended_errcode(db_) : SQLITE_ERROR;
    return nullptr;
  }
  statements_.emplace_back(sql, st);
  return st;
}

int Store::begin() {
  return sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr);
}
int Store::commit() {
  return sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
}
int Store::rollback() {
  return sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
}

int Store::put_minute(const MinuteRow& r) {
  static const char* sql = "INSERT OR REPLACE INTO minutes VALUES(?,?,?,?,?,?,?,?,?,?,?)";
  return done(Bind(prepare(sql))(r.station)(r.time)(r.b1[0])(r.b1[1])(r.b1[2])(r.b2[0])(r.b2[1])(r.b2[2])(
                  r.tmp1)(r.tmp2)(r.coverage)
                  .step());
}

int Store::put_reference(const ReferenceRow& r) {
  static const char* sql =
      "INSERT INTO reference_minutes VALUES(?,?,?,?,?,?,?,?) ON CONFLICT(observatory, time_ns) DO UPDATE SET "
      "x=excluded.x, y=excluded.y, z=excluded.z, f=excluded.f, data_type=excluded.data_type, "
      "rank=excluded.rank "
      "WHERE excluded.rank >= reference_minutes.rank";
  return done(
      Bind(prepare(sql))(r.observatory)(r.time)(r.x)(r.y)(r.z)(r.f)(r.data_type)(data_type_rank(r.data_type))
          .step());
}

int Store::put_comparison(const ComparisonRow& r) {
  static const char* sql = "INSERT OR REPLACE INTO comparisons VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)";
  Bind b(prepare(sql));
  b(r.station)(r.time);
  for (double v : r.reference)
    b(v);
  for (double v : r.sensor1)
    b(v);
  for (double v : r.sensor2)
    b(v);
  for (double v : r.residual)
    b(v);
  b(r.temperature1)(r.temperature2);
  return done(b.step());
}

int Store::put_estimate(const EstimateRow& r) {
  static const char* sql =
      "INSERT OR REPLACE INTO estimates(station, axis, time_ns, eq22_ppm_per_c, per_c, stderr_per_c, "
      "bias_nt, "
      "temperature_span_c, n, status, source, new_per_c, sigma_per_c, sigma_statistical_per_c, "
      "sigma_systematic_per_c, eq22_per_c, eq22_sigma_per_c, gain_drift_per_c, gain_drift_sigma_per_c, "
      "offset_gain_correlation, gain_separable, verdict) VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)";
  return done(Bind(prepare(sql))(r.station)(r.axis)(r.time)(r.eq22_ppm_per_c)(r.per_c)(r.stderr_per_c)(
                  r.bias_nt)(r.temperature_span_c)(r.n)(r.status)(r.source)(r.new_per_c)(r.sigma_per_c)(
                  r.sigma_statistical_per_c)(r.sigma_systematic_per_c)(r.eq22_per_c)(r.eq22_sigma_per_c)(
                  r.gain_drift_per_c)(r.gain_drift_sigma_per_c)(r.offset_gain_correlation)(
                  static_cast<int>(r.gain_separable))(r.verdict)
                  .step());
}

int Store::put_rotation(const RotationRow& r) {
  static const char* sql =
      "INSERT OR REPLACE INTO rotation_estimates "
      "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,"
      "?,?,?)";
  Bind b(prepare(sql));
  b(r.station)(r.sensor)(r.time)(static_cast<int>(r.valid))(r.reason)(matrix_text(r.matrix))(
      matrix_text(r.configured));
  for (const auto* a :
       {&r.angle_deg, &r.angle_sigma_deg, &r.angle_sigma_statistical_deg, &r.angle_sigma_systematic_deg})
    for (double v : *a)
      b(v);
  b(r.sigma_total_deg)(matrix_text(r.scale_skew))(matrix_text(r.scale_skew_sigma))(r.tau_s)(r.tau_sigma_s)(
      r.clock_offset_s)(r.clock_offset_sigma_s)(static_cast<int>(r.adopted))(static_cast<int>(r.applied))(
      r.applied_since)(r.n)(r.days);
  return done(b.step());
}

int Store::put_storm(const StormRow& r) {
  static const char* sql =
      "INSERT OR REPLACE INTO storm_events(station, source, onset_ns, minimum_time_ns, end_ns, delta_h_nt, "
      "class, "
      "sc_ns, sc_nt, delta_h_scaled_nt) VALUES(?,?,?,?,?,?,?,?,?,?)";
  return done(Bind(prepare(sql))(r.station)(r.source)(r.onset)(r.minimum_time)(r.end)(r.delta_h_nt)(
                  r.storm_class)(r.sudden_commencement)(r.sudden_commencement_nt)(r.delta_h_scaled_nt)
                  .step());
}

int Store::put_kindex(const KIndexRow& r) {
  // A final replaces whatever is there; a provisional replaces a provisional only, never a final.
  static const char* sql =
      "INSERT INTO kindex VALUES(?,?,?,?,?,?,?,?,?,?,?,?) ON CONFLICT(station, source, start_ns) DO UPDATE "
      "SET "
      "k=excluded.k, range_nt=excluded.range_nt, range_x_nt=excluded.range_x_nt, "
      "range_y_nt=excluded.range_y_nt, minutes=excluded.minutes, provisional=excluded.provisional, "
      "k9_nt=excluded.k9_nt, ak=excluded.ak, g=excluded.g WHERE kindex.provisional=1 OR "
      "excluded.provisional=0";
  return done(Bind(prepare(sql))(r.station)(r.source)(r.start)(r.k)(r.range_nt)(r.range_x_nt)(r.range_y_nt)(
                  r.minutes)(static_cast<int>(r.provisional))(r.k9_nt)(r.ak)(r.g)
                  .step());
}

int Store::put_fetch_day(const FetchDayRow& r) {
  static const char* sql = "INSERT OR REPLACE INTO fetch_days VALUES(?,?,?,?,?,?)";
  return done(Bind(prepare(sql))(r.observatory)(r.day)(r.minutes)(r.data_type)(r.fetched)(r.modified).step());
}

int Store::log_fetch(const FetchLogRow& r) {
  static const char* sql = "INSERT INTO fetch_log(time_ns, url, status, outcome, seconds) VALUES(?,?,?,?,?)";
  return done(Bind(prepare(sql))(r.time)(r.url)(r.status)(r.outcome)(r.seconds).step());
}

int Store::add_suppressions(const std::string& station, std::int64_t day, const std::string& axis,
                            const std::string& reason, std::int64_t count) {
  static const char* sql =
      "INSERT INTO suppressions VALUES(?,?,?,?,?) ON CONFLICT(station, day, axis, reason) DO UPDATE SET "
      "count = count + excluded.count";
  return done(Bind(prepare(sql))(station)(day)(axis)(reason)(count).step());
}

int Store::put_state(const std::string& name, const std::string& value) {
  // As a blob: a value may be binary (the comparison's checkpoint) and must come back byte for byte.
  static const char* sql = "INSERT OR REPLACE INTO state VALUES(?,?)";
  return done(Bind(prepare(sql))(name).blob(value).step());
}

int Store::put_sample(const SampleRow& r) {
  static const char* sql = "INSERT OR REPLACE INTO samples VALUES(?,?,?,?,?,?,?,?,?,?)";
  Bind b(prepare(sql));
  b(r.station)(r.time)(static_cast<std::int64_t>(r.seq));
  for (double v : r.b1)
    b(v);
  for (double v : r.b2)
    b(v);
  b(static_cast<std::int64_t>(r.flags));
  return done(b.step());
}

std::int64_t Store::sample_count(const std::string& station) {
  static const char* sql = "SELECT COUNT(*) FROM samples WHERE station=?";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station);
  std::int64_t n = 0;
  if (b.step() == SQLITE_ROW) n = sqlite3_column_int64(s, 0);
  sqlite3_reset(s);
  return n;
}

std::int64_t Store::for_each_sample(const std::string& station, TimeNs from, TimeNs to,
                                    const std::function<bool(const SampleRow&)>& row) {
  static const char* sql =
      "SELECT station, time_ns, seq, b1_n, b1_e, b1_d, b2_n, b2_e, b2_d, flags FROM samples "
      "WHERE station=? AND time_ns>=? AND time_ns<? ORDER BY time_ns";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::int64_t n = 0;
  SampleRow r;
  r.station = station;
  while (b.step() == SQLITE_ROW) {
    r.time = sqlite3_column_int64(s, 1);
    r.seq = static_cast<std::uint32_t>(sqlite3_column_int64(s, 2));
    for (int k = 0; k < 3; ++k)
      r.b1[static_cast<std::size_t>(k)] = column_double(s, 3 + k);
    for (int k = 0; k < 3; ++k)
      r.b2[static_cast<std::size_t>(k)] = column_double(s, 6 + k);
    r.flags = static_cast<std::uint32_t>(sqlite3_column_int64(s, 9));
    ++n;
    if (!row(r)) break;
  }
  if (s) sqlite3_reset(s);
  return n;
}

namespace {
std::int64_t count_of(sqlite3_stmt* s, const std::string& station, TimeNs from, TimeNs to) {
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::int64_t n = -1;
  if (b.step() == SQLITE_ROW) n = sqlite3_column_int64(s, 0);
  if (s) sqlite3_reset(s);
  return n;
}
}  // namespace

std::int64_t Store::count_minutes(const std::string& station, TimeNs from, TimeNs to) {
  return count_of(prepare("SELECT COUNT(*) FROM minutes WHERE station=? AND time_ns>=? AND time_ns<?"),
                  station, from, to);
}

std::int64_t Store::count_comparisons(const std::string& station, TimeNs from, TimeNs to) {
  return count_of(prepare("SELECT COUNT(*) FROM comparisons WHERE station=? AND time_ns>=? AND time_ns<?"),
                  station, from, to);
}

std::optional<std::pair<TimeNs, TimeNs>> Store::minute_span(const std::string& station) {
  sqlite3_stmt* s = prepare("SELECT min(time_ns), max(time_ns) FROM minutes WHERE station=?");
  Bind b(s);
  b(station);
  std::optional<std::pair<TimeNs, TimeNs>> out;
  if (b.step() == SQLITE_ROW && sqlite3_column_type(s, 0) != SQLITE_NULL)
    out = std::make_pair(sqlite3_column_int64(s, 0), sqlite3_column_int64(s, 1));
  if (s) sqlite3_reset(s);
  return out;
}

std::int64_t Store::prune(TimeNs before) {
  std::int64_t n = 0;
  return prune(before, n) == SQLITE_OK ? n : -1;
}

int Store::prune(TimeNs before, std::int64_t& deleted) {
  deleted = 0;
  for (const char* sql :
       {"DELETE FROM minutes WHERE time_ns < ?", "DELETE FROM comparisons WHERE time_ns < ?",
        "DELETE FROM fetch_log WHERE time_ns < ?", "DELETE FROM samples WHERE time_ns < ?"}) {
    if (const int rc = Bind(prepare(sql))(static_cast<std::int64_t>(before)).step(); rc != SQLITE_DONE)
      return rc;
    deleted += sqlite3_changes(db_);
  }
  return SQLITE_OK;
}

bool Store::in_transaction() const {
  return db_ && !sqlite3_get_autocommit(db_);
}

int Store::error_code() const {
  return db_ ? sqlite3_extended_errcode(db_) : SQLITE_MISUSE;
}

std::vector<MinuteRow> Store::minutes(const std::string& station, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT * FROM minutes WHERE station=? AND time_ns>=? AND time_ns<? ORDER BY time_ns";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<MinuteRow> out;
  while (b.step() == SQLITE_ROW) {
    MinuteRow r;
    r.station = column_text(s, 0);
    r.time = sqlite3_column_int64(s, 1);
    for (int k = 0; k < 3; ++k)
      r.b1[static_cast<std::size_t>(k)] = column_double(s, 2 + k);
    for (int k = 0; k < 3; ++k)
      r.b2[static_cast<std::size_t>(k)] = column_double(s, 5 + k);
    r.tmp1 = column_double(s, 8);
    r.tmp2 = column_double(s, 9);
    r.coverage = column_double(s, 10);
    out.push_back(r);
  }
  return out;
}

std::optional<TimeNs> Store::last_minute(const std::string& station) {
  static const char* sql = "SELECT max(time_ns) FROM minutes WHERE station=?";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station);
  std::optional<TimeNs> out;
  if (b.step() == SQLITE_ROW && sqlite3_column_type(s, 0) != SQLITE_NULL) out = sqlite3_column_int64(s, 0);
  sqlite3_reset(s);
  return out;
}

std::vector<ReferenceRow> Store::reference_minutes(const std::string& obs, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT * FROM reference_minutes WHERE observatory=? AND time_ns>=? AND time_ns<? ORDER BY time_ns";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(obs)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<ReferenceRow> out;
  while (b.step() == SQLITE_ROW)
    out.push_back({column_text(s, 0), sqlite3_column_int64(s, 1), column_double(s, 2), column_double(s, 3),
                   column_double(s, 4), column_double(s, 5), column_text(s, 6)});
  return out;
}

std::vector<ComparisonRow> Store::comparisons(const std::string& station, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT * FROM comparisons WHERE station=? AND time_ns>=? AND time_ns<? ORDER BY time_ns";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<ComparisonRow> out;
  while (b.step() == SQLITE_ROW) {
    ComparisonRow r;
    r.station = column_text(s, 0);
    r.time = sqlite3_column_int64(s, 1);
    for (std::size_t k = 0; k < 3; ++k)
      r.reference[k] = column_double(s, 2 + static_cast<int>(k));
    for (std::size_t k = 0; k < 3; ++k)
      r.sensor1[k] = column_double(s, 5 + static_cast<int>(k));
    for (std::size_t k = 0; k < 3; ++k)
      r.sensor2[k] = column_double(s, 8 + static_cast<int>(k));
    for (std::size_t k = 0; k < 6; ++k)
      r.residual[k] = column_double(s, 11 + static_cast<int>(k));
    r.temperature1 = column_double(s, 17);
    r.temperature2 = column_double(s, 18);
    out.push_back(r);
  }
  return out;
}

std::vector<EstimateRow> Store::estimates(const std::string& station, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT station, axis, time_ns, eq22_ppm_per_c, per_c, stderr_per_c, bias_nt, temperature_span_c, n, "
      "status, source, new_per_c, sigma_per_c, sigma_statistical_per_c, sigma_systematic_per_c, eq22_per_c, "
      "eq22_sigma_per_c, gain_drift_per_c, gain_drift_sigma_per_c, offset_gain_correlation, gain_separable, "
      "verdict FROM estimates WHERE station=? AND time_ns>=? AND time_ns<? ORDER BY time_ns, axis";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<EstimateRow> out;
  while (b.step() == SQLITE_ROW) {
    EstimateRow r;
    r.station = column_text(s, 0);
    r.axis = column_text(s, 1);
    r.time = sqlite3_column_int64(s, 2);
    r.eq22_ppm_per_c = column_double(s, 3);
    r.per_c = column_double(s, 4);
    r.stderr_per_c = column_double(s, 5);
    r.bias_nt = column_double(s, 6);
    r.temperature_span_c = column_double(s, 7);
    r.n = sqlite3_column_int64(s, 8);
    r.status = column_text(s, 9);
    r.source = column_text(s, 10);
    r.new_per_c = column_double(s, 11);
    r.sigma_per_c = column_double(s, 12);
    r.sigma_statistical_per_c = column_double(s, 13);
    r.sigma_systematic_per_c = column_double(s, 14);
    r.eq22_per_c = column_double(s, 15);
    r.eq22_sigma_per_c = column_double(s, 16);
    r.gain_drift_per_c = column_double(s, 17);
    r.gain_drift_sigma_per_c = column_double(s, 18);
    r.offset_gain_correlation = column_double(s, 19);
    r.gain_separable = sqlite3_column_int(s, 20) != 0;
    r.verdict = column_text(s, 21);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<RotationRow> Store::rotations(const std::string& station, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT * FROM rotation_estimates WHERE station=? AND time_ns>=? AND time_ns<? ORDER BY time_ns, "
      "sensor";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<RotationRow> out;
  while (b.step() == SQLITE_ROW) {
    RotationRow r;
    r.station = column_text(s, 0);
    r.sensor = column_text(s, 1);
    r.time = sqlite3_column_int64(s, 2);
    r.valid = sqlite3_column_int(s, 3) != 0;
    r.reason = column_text(s, 4);
    r.matrix = matrix_of(column_text(s, 5));
    r.configured = matrix_of(column_text(s, 6));
    int c = 7;
    for (auto* a :
         {&r.angle_deg, &r.angle_sigma_deg, &r.angle_sigma_statistical_deg, &r.angle_sigma_systematic_deg})
      for (double& v : *a)
        v = column_double(s, c++);
    r.sigma_total_deg = column_double(s, 19);
    r.scale_skew = matrix_of(column_text(s, 20));
    r.scale_skew_sigma = matrix_of(column_text(s, 21));
    r.tau_s = column_double(s, 22);
    r.tau_sigma_s = column_double(s, 23);
    r.clock_offset_s = column_double(s, 24);
    r.clock_offset_sigma_s = column_double(s, 25);
    r.adopted = sqlite3_column_int(s, 26) != 0;
    r.applied = sqlite3_column_int(s, 27) != 0;
    r.applied_since = sqlite3_column_int64(s, 28);
    r.n = sqlite3_column_int64(s, 29);
    r.days = sqlite3_column_int64(s, 30);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<StormRow> Store::storms(const std::string& station, TimeNs from, TimeNs to) {
  // Storms that overlap [from, to): begun before `to` and not ended before `from`.
  static const char* sql =
      "SELECT station, source, onset_ns, minimum_time_ns, end_ns, delta_h_nt, class, sc_ns, sc_nt, "
      "delta_h_scaled_nt FROM storm_events WHERE station=? AND onset_ns<? AND (end_ns=0 OR end_ns>=?) ORDER "
      "BY "
      "onset_ns, source";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(to))(static_cast<std::int64_t>(from));
  std::vector<StormRow> out;
  while (b.step() == SQLITE_ROW)
    out.push_back({column_text(s, 0), column_text(s, 1), sqlite3_column_int64(s, 2),
                   sqlite3_column_int64(s, 3), sqlite3_column_int64(s, 4), column_double(s, 5),
                   column_text(s, 6), sqlite3_column_int64(s, 7), column_double(s, 8), column_double(s, 9)});
  return out;
}

std::vector<KIndexRow> Store::kindex(const std::string& station, TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT station, source, start_ns, k, range_nt, range_x_nt, range_y_nt, minutes, provisional, k9_nt, "
      "ak, "
      "g FROM kindex WHERE station=? AND start_ns>=? AND start_ns<? ORDER BY source, start_ns";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<KIndexRow> out;
  while (b.step() == SQLITE_ROW) {
    KIndexRow r;
    r.station = column_text(s, 0);
    r.source = column_text(s, 1);
    r.start = sqlite3_column_int64(s, 2);
    r.k = sqlite3_column_int(s, 3);
    r.range_nt = column_double(s, 4);
    r.range_x_nt = column_double(s, 5);
    r.range_y_nt = column_double(s, 6);
    r.minutes = sqlite3_column_int(s, 7);
    r.provisional = sqlite3_column_int(s, 8) != 0;
    r.k9_nt = column_double(s, 9);
    r.ak = sqlite3_column_int(s, 10);
    r.g = sqlite3_column_int(s, 11);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<FetchDayRow> Store::fetch_days(const std::string& obs) {
  static const char* sql = "SELECT * FROM fetch_days WHERE observatory=? ORDER BY day";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(obs);
  std::vector<FetchDayRow> out;
  while (b.step() == SQLITE_ROW)
    out.push_back({column_text(s, 0), sqlite3_column_int64(s, 1), sqlite3_column_int(s, 2), column_text(s, 3),
                   sqlite3_column_int64(s, 4), column_text(s, 5)});
  return out;
}

std::vector<FetchLogRow> Store::fetch_log(TimeNs from, TimeNs to) {
  static const char* sql =
      "SELECT time_ns, url, status, outcome, seconds FROM fetch_log WHERE time_ns>=? AND time_ns<? ORDER BY "
      "id";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(static_cast<std::int64_t>(from))(static_cast<std::int64_t>(to));
  std::vector<FetchLogRow> out;
  while (b.step() == SQLITE_ROW)
    out.push_back({sqlite3_column_int64(s, 0), column_text(s, 1),
                   static_cast<long>(sqlite3_column_int64(s, 2)), column_text(s, 3), column_double(s, 4)});
  return out;
}

std::optional<std::string> Store::state(const std::string& name) {
  static const char* sql = "SELECT value FROM state WHERE name=?";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(name);
  std::optional<std::string> out;
  if (b.step() == SQLITE_ROW) {
    const void* data = sqlite3_column_blob(s, 0);
    const int n = sqlite3_column_bytes(s, 0);
    out = data ? std::string(static_cast<const char*>(data), static_cast<std::size_t>(n)) : std::string();
  }
  sqlite3_reset(s);
  return out;
}

std::vector<std::tuple<std::string, std::string, std::int64_t>> Store::suppressions(
    const std::string& station, std::int64_t first_day, std::int64_t last_day) {
  static const char* sql =
      "SELECT axis, reason, sum(count) FROM suppressions WHERE station=? AND day>=? AND day<=? GROUP BY "
      "axis, reason "
      "ORDER BY axis, reason";
  sqlite3_stmt* s = prepare(sql);
  Bind b(s);
  b(station)(first_day)(last_day);
  std::vector<std::tuple<std::string, std::string, std::int64_t>> out;
  while (b.step() == SQLITE_ROW)
    out.emplace_back(column_text(s, 0), column_text(s, 1), sqlite3_column_int64(s, 2));
  return out;
}

std::optional<StoreSubjects> Store::subjects(std::string& error) {
  const auto column = [&](const char* sql, std::vector<std::string>& out) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db_, sql, -1, &st, nullptr) != SQLITE_OK) {
      error = fmt::format("{}: {}", path_, sqlite3_errmsg(db_));
      return false;
    }
    int rc = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW)
      if (const unsigned char* t = sqlite3_column_text(st, 0))
        out.emplace_back(reinterpret_cast<const char*>(t));
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) {
      error = fmt::format("{}: {}", path_, sqlite3_errmsg(db_));
      return false;
    }
    return true;
  };
  StoreSubjects s;
  const bool ok =
      column(
          "SELECT station FROM minutes GROUP BY station UNION SELECT station FROM comparisons GROUP BY "
          "station "
          "UNION SELECT station FROM estimates GROUP BY station ORDER BY 1",
          s.stations) &&
      column("SELECT observatory FROM reference_minutes GROUP BY observatory ORDER BY 1", s.observatories);
  if (!ok) return std::nullopt;
  return s;
}

// ---------------------------------------------------------------------------------------------

namespace {

std::string state_of(int rc, const std::string& detail) {
  switch (rc & 0xff) {
    case SQLITE_FULL:
      return "disk full";
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return "locked";
    case SQLITE_IOERR:
      return "I/O error: " + detail;
    case SQLITE_READONLY:
      return "read-only: " + detail;
    default:
      return std::string(sqlite3_errstr(rc)) + ": " + detail;
  }
}

// Errors that may go away by themselves (space freed, a lock released, a disk back): the batch waits.
// The others are the work's own (SQLITE_ERROR: no such table or column; a constraint; a value too
// big): trying it again gives the same.
bool transient(int rc) {
  switch (rc & 0xff) {
    case SQLITE_ERROR:
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
    case SQLITE_TOOBIG:
    case SQLITE_RANGE:
    case SQLITE_MISUSE:
    case SQLITE_AUTH:
      return false;
    default:
      return true;
  }
}

}  // namespace

StoreWriter::StoreWriter(std::unique_ptr<Store> store, std::size_t max_queue, double retry_s)
    : store_(std::move(store)), max_queue_(max_queue), retry_s_(retry_s), thread_([this] { run(); }) {}

StoreWriter::~StoreWriter() {
  flush(5.0);
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

// Beyond max_queue_ queued writes, the oldest are dropped and counted (with mu_ held); true at the
// first drop ever, which is logged once.
bool StoreWriter::trim_locked() {
  bool first_drop = false;
  while (queue_.size() > max_queue_) {
    queue_.pop_front();
    first_drop = first_drop || dropped_++ == 0;
    dropped_any_ = true;
  }
  // A checkpoint after what was dropped is never committed (the rows it stands after are gone).
  if (dropped_any_ && pending_) {
    pending_.reset();
    ++held_;
  }
  return first_drop;
}

void StoreWriter::log_first_drop() const {
  spdlog::error(
      "store: {} writes queued, the most it keeps: the oldest are dropped, and no checkpoint is stored "
      "from now on, so that a restart makes them again from the raw journal",
      max_queue_);
}

void StoreWriter::push(Work w) {
  bool first_drop = false;
  {
    std::lock_guard<std::mutex> l(mu_);
    queue_.push_back(std::move(w));
    first_drop = trim_locked();
  }
  if (first_drop) log_first_drop();
  cv_.notify_one();
}

StoreWriter::CheckpointWork StoreWriter::merge(CheckpointWork older, CheckpointWork newer) {
  // The older's state goes (freed here); its increments run before the newer's, in one transaction.
  CheckpointWork out{std::move(older.increments), std::move(newer.state)};
  if (!out.increments) {
    out.increments = std::move(newer.increments);
  } else if (newer.increments) {
    out.increments = [a = std::move(out.increments), b = std::move(newer.increments)](Store& s) {
      const int rc = a(s);
      return rc != SQLITE_OK ? rc : b(s);
    };
  }
  return out;
}

void StoreWriter::push_checkpoint(CheckpointWork w) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (dropped_any_) {
      ++held_;
      return;
    }
    const std::size_t ahead = queue_.size() + in_flight_rows_;
    if (pending_) {
      pending_->work = merge(std::move(pending_->work), std::move(w));
      pending_->ahead = ahead;
      ++replaced_;
    } else {
      pending_ = PendingCheckpoint{std::move(w), ahead};
    }
  }
  cv_.notify_one();
}

// The waiting checkpoint can go with a batch of the `taken` works at the queue's front.
bool StoreWriter::checkpoint_ready_locked(std::size_t taken) const {
  return pending_ && pending_->ahead <= taken;
}

std::uint64_t StoreWriter::held_checkpoints() const {
  return held_;
}

std::uint64_t StoreWriter::replaced_checkpoints() const {
  std::lock_guard<std::mutex> l(mu_);
  return replaced_;
}

bool StoreWriter::flush(double seconds) {
  std::unique_lock<std::mutex> l(mu_);
  cv_.notify_one();
  return done_cv_.wait_for(l, std::chrono::duration<double>(seconds),
                           [this] { return queue_.empty() && in_flight_ == 0 && !pending_; });
}

std::string StoreWriter::state() const {
  std::lock_guard<std::mutex> l(mu_);
  return state_;
}
std::size_t StoreWriter::backlog() const {
  std::lock_guard<std::mutex> l(mu_);
  return queue_.size() + in_flight_ + (pending_ ? 1 : 0);
}
std::uint64_t StoreWriter::dropped() const {
  std::lock_guard<std::mutex> l(mu_);
  return dropped_;
}
std::uint64_t StoreWriter::refused() const {
  std::lock_guard<std::mutex> l(mu_);
  return refused_;
}
std::string StoreWriter::last_refused() const {
  std::lock_guard<std::mutex> l(mu_);
  return last_refused_;
}

void StoreWriter::run() {
  constexpr std::size_t kMaxBatch = 20'000;
  std::vector<Work> batch;
  for (;;) {
    std::optional<PendingCheckpoint> checkpoint;  // committed with this batch, after its rows
    {
      std::unique_lock<std::mutex> l(mu_);
      cv_.wait(l, [this] { return stop_ || !queue_.empty() || checkpoint_ready_locked(0); });
      if (queue_.empty() && !checkpoint_ready_locked(0) && stop_) return;
      const std::size_t n = std::min(queue_.size(), kMaxBatch);
      batch.clear();
      for (std::size_t i = 0; i < n; ++i) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      if (checkpoint_ready_locked(n)) {
        checkpoint = std::move(pending_);
        pending_.reset();
      }
      in_flight_rows_ = n;
      in_flight_ = n + (checkpoint ? 1 : 0);
    }
    const std::size_t rows = batch.size();
    // A transaction left open by a failed rollback is ended first: BEGIN inside it would fail forever.
    if (store_->in_transaction()) store_->rollback();
    int rc = store_->begin();
    std::size_t failed = rows + 1;  // the work that failed, if one did (rows: the checkpoint)
    // SQLite rolls the whole transaction back by itself on some errors (an I/O error, a full disk,
    // no memory). Work that went on after one would be committed statement by statement, and
    // again when the batch is retried (`count = count + …` twice): the batch fails here instead.
    const auto run_one = [&](const Work& w, std::size_t index) {
      rc = w(*store_);
      if (rc == SQLITE_OK && !store_->in_transaction()) {
        rc = store_->error_code();
        if (rc == SQLITE_OK) rc = SQLITE_ABORT;
      }
      if (rc != SQLITE_OK) failed = index;
    };
    for (std::size_t i = 0; rc == SQLITE_OK && i < rows; ++i)
      run_one(batch[i], i);
    if (rc == SQLITE_OK && checkpoint && checkpoint->work.increments)
      run_one(checkpoint->work.increments, rows);
    if (rc == SQLITE_OK && checkpoint) run_one(checkpoint->work.state, rows);
    if (rc == SQLITE_OK && before_commit_) before_commit_();
    if (rc == SQLITE_OK) rc = store_->commit();  // its failure is no work's own: nothing refused
    if (rc == SQLITE_OK && after_commit_) after_commit_();
    std::unique_lock<std::mutex> l(mu_);
    if (rc == SQLITE_OK) {
      if (pending_) pending_->ahead -= std::min(pending_->ahead, rows);
      state_ = "ok";
      in_flight_ = in_flight_rows_ = 0;
      done_cv_.notify_all();
      continue;
    }
    // Keep the batch, in order, ahead of what came since; say why; try again later.
    const std::string detail = store_->last_error();
    store_->rollback();
    state_ = state_of(rc, detail);
    // A work that can never succeed (its statement does not compile against the file's schema, a
    // constraint) would hold every later row back for ever: it alone is refused, logged and counted
    // (Health says so), and the rest is tried again at once.
    const bool refuse = !transient(rc) && failed <= rows;
    if (refuse) {
      ++refused_;
      last_refused_ = state_;
      spdlog::error("store: a write refused for good and dropped ({}); {} so far", state_, refused_);
      if (failed < rows) {
        batch.erase(batch.begin() + static_cast<std::ptrdiff_t>(failed));
        if (pending_ && pending_->ahead > 0) --pending_->ahead;  // it counted the row refused
      } else {
        checkpoint.reset();
      }
    }
    // The checkpoint back to wait behind the rows put back, or, when a newer one came meanwhile, its
    // increments carried into that one (which counted these rows already).
    if (checkpoint) {
      if (pending_) {
        pending_->work = merge(std::move(checkpoint->work), std::move(pending_->work));
        ++replaced_;
      } else {
        pending_ = PendingCheckpoint{std::move(checkpoint->work), batch.size()};
      }
    }
    for (auto it = batch.rbegin(); it != batch.rend(); ++it)
      queue_.push_front(std::move(*it));
    in_flight_ = in_flight_rows_ = 0;
    // The batch back ahead of what was queued while it ran: the bound holds for both together (the
    // writes pushed meanwhile saw only the queue), so the oldest beyond it go now.
    if (trim_locked()) log_first_drop();
    if (stop_) return;
    if (refuse) continue;
    cv_.wait_for(l, std::chrono::duration<double>(retry_s_), [this] { return stop_; });
    if (stop_) return;
  }
}

StoreWriter::Work store_work(SampleRow r) {
  return [r = std::move(r)](Store& s) { return s.put_sample(r); };
}

StoreWriter::Work store_work(MinuteRow r) {
  return [r = std::move(r)](Store& s) { return s.put_minute(r); };
}

StoreWriter::Work store_work(ComparisonRow r) {
  return [r = std::move(r)](Store& s) { return s.put_comparison(r); };
}

StoreWriter::Work store_work(EstimateRow r) {
  return [r = std::move(r)](Store& s) { return s.put_estimate(r); };
}

StoreWriter::Work store_work(RotationRow r) {
  return [r = std::move(r)](Store& s) { return s.put_rotation(r); };
}

StoreWriter::Work store_work(StormRow r) {
  return [r = std::move(r)](Store& s) { return s.put_storm(r); };
}

StoreWriter::Work store_work(KIndexRow r) {
  return [r = std::move(r)](Store& s) { return s.put_kindex(r); };
}

StoreWriter::Work prune_work(TimeNs before) {
  return [before](Store& s) {
    std::int64_t deleted = 0;
    return s.prune(before, deleted);
  };
}

}  // namespace moura
