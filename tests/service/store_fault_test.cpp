// The store's writer under SQLite failures (ctest label `fault`; docs/reliability.md): a VFS of the
// test's own, registered as the default, wraps the platform's and fails chosen calls (xOpen, xRead,
// xWrite, xSync, xLock, xShmLock) with SQLITE_FULL (ENOSPC), SQLITE_IOERR_* (EIO) or SQLITE_BUSY, at
// each call a fixed workload makes, once or until lifted. The writer must never crash, say what is
// wrong meanwhile, commit everything once the fault is gone, and leave a store that passes
// `PRAGMA integrity_check` and holds exactly what the same workload stores without a fault (every
// table, the suppression counts and the fetch log included): no row lost, none counted twice.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <iterator>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "service/store.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

// The stores of these tests live on a tmpfs when there is one (/dev/shm): the faults are the VFS's,
// and the fsyncs of `synchronous=FULL` on a busy disk would be most of the time (37 s against 6 s on
// the shared machine). Elsewhere, the build tree's test folder.
class TempDir {
 public:
  TempDir() {
    std::error_code ec;
    if (std::filesystem::is_directory("/dev/shm", ec) && ::access("/dev/shm", W_OK) == 0) {
      const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
      path_ = std::filesystem::path("/dev/shm") /
              ("moura-" + std::string(info->name()) + "-" + std::to_string(::getpid()));
      std::filesystem::create_directories(path_, ec);
      if (!ec) return;
    }
    fallback_ = std::make_unique<test::TempDir>();
    path_ = fallback_->path();
  }
  ~TempDir() {
    std::error_code ec;
    if (!fallback_) std::filesystem::remove_all(path_, ec);
  }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
  std::unique_ptr<test::TempDir> fallback_;
};

// ------------------------------------------------------------------------------ the fault VFS

// shm_write: the exclusive xShmLock calls only (the WAL's write lock, as another process writing holds
// it); shm_lock: every xShmLock that takes a lock.
enum class Op { open, read, write, sync, lock, shm_lock, shm_write, count };
constexpr std::array<const char*, static_cast<std::size_t>(Op::count)> kOpNames{
    "xOpen", "xRead", "xWrite", "xSync", "xLock", "xShmLock", "xShmLock exclusive"};

// Calls counted since the last arm(); the calls after `after` fail with `rc`, `times` of them
// (negative: until disarm()).
class Faults {
 public:
  void arm(Op op, long after, int rc, long times) {
    std::lock_guard l(mu_);
    calls_.fill(0);
    op_ = op;
    after_ = after;
    rc_ = rc;
    left_ = times;
    failed_ = 0;
  }
  void disarm() {
    std::lock_guard l(mu_);
    left_ = 0;
  }
  // SQLITE_OK, or the error the call is to fail with.
  int check(Op op) {
    std::lock_guard l(mu_);
    const long n = calls_[static_cast<std::size_t>(op)]++;
    if (op != op_ || left_ == 0 || n < after_) return SQLITE_OK;
    if (left_ > 0) --left_;
    ++failed_;
    return rc_;
  }
  std::array<long, static_cast<std::size_t>(Op::count)> calls() const {
    std::lock_guard l(mu_);
    return calls_;
  }
  long failed() const {
    std::lock_guard l(mu_);
    return failed_;
  }

 private:
  mutable std::mutex mu_;
  std::array<long, static_cast<std::size_t>(Op::count)> calls_{};
  Op op_ = Op::count;
  long after_ = 0, left_ = 0, failed_ = 0;
  int rc_ = SQLITE_OK;
};

Faults& faults() {
  static Faults f;
  return f;
}

sqlite3_vfs* g_base = nullptr;

struct File {
  sqlite3_file base;
  sqlite3_file* real;  // the platform's file, in the same allocation after this
};
sqlite3_file* real(sqlite3_file* f) {
  return reinterpret_cast<File*>(f)->real;
}

int x_close(sqlite3_file* f) {
  return real(f)->pMethods->xClose(real(f));
}
int x_read(sqlite3_file* f, void* p, int n, sqlite3_int64 off) {
  if (const int rc = faults().check(Op::read)) return rc;
  return real(f)->pMethods->xRead(real(f), p, n, off);
}
int x_write(sqlite3_file* f, const void* p, int n, sqlite3_int64 off) {
  if (const int rc = faults().check(Op::write)) return rc;
  return real(f)->pMethods->xWrite(real(f), p, n, off);
}
int x_truncate(sqlite3_file* f, sqlite3_int64 size) {
  return real(f)->pMethods->xTruncate(real(f), size);
}
int x_sync(sqlite3_file* f, int flags) {
  if (const int rc = faults().check(Op::sync)) return rc;
  return real(f)->pMethods->xSync(real(f), flags);
}
int x_file_size(sqlite3_file* f, sqlite3_int64* size) {
  return real(f)->pMethods->xFileSize(real(f), size);
}
int x_lock(sqlite3_file* f, int level) {
  if (const int rc = faults().check(Op::lock)) return rc;
  return real(f)->pMethods->xLock(real(f), level);
}
int x_unlock(sqlite3_file* f, int level) {
  return real(f)->pMethods->xUnlock(real(f), level);
}
int x_check_reserved(sqlite3_file* f, int* out) {
  return real(f)->pMethods->xCheckReservedLock(real(f), out);
}
int x_file_control(sqlite3_file* f, int op, void* arg) {
  return real(f)->pMethods->xFileControl(real(f), op, arg);
}
int x_sector_size(sqlite3_file* f) {
  return real(f)->pMethods->xSectorSize(real(f));
}
int x_device(sqlite3_file* f) {
  return real(f)->pMethods->xDeviceCharacteristics(real(f));
}
int x_shm_map(sqlite3_file* f, int region, int size, int extend, void volatile** p) {
  return real(f)->pMethods->xShmMap(real(f), region, size, extend, p);
}
int x_shm_lock(sqlite3_file* f, int offset, int n, int flags) {
  // Only taking a lock fails (as another process holding it would); letting one go always works.
  if (flags & SQLITE_SHM_LOCK)
    if (const int rc = faults().check(Op::shm_lock)) return rc;
  if ((flags & SQLITE_SHM_LOCK) && (flags & SQLITE_SHM_EXCLUSIVE))
    if (const int rc = faults().check(Op::shm_write)) return rc;
  return real(f)->pMethods->xShmLock(real(f), offset, n, flags);
}
void x_shm_barrier(sqlite3_file* f) {
  real(f)->pMethods->xShmBarrier(real(f));
}
int x_shm_unmap(sqlite3_file* f, int del) {
  return real(f)->pMethods->xShmUnmap(real(f), del);
}
int x_fetch(sqlite3_file* f, sqlite3_int64 off, int n, void** p) {
  return real(f)->pMethods->xFetch(real(f), off, n, p);
}
int x_unfetch(sqlite3_file* f, sqlite3_int64 off, void* p) {
  return real(f)->pMethods->xUnfetch(real(f), off, p);
}

const sqlite3_io_methods kMethods{
    3,          x_close,       x_read,           x_write,        x_truncate,    x_sync,   x_file_size,
    x_lock,     x_unlock,      x_check_reserved, x_file_control, x_sector_size, x_device, x_shm_map,
    x_shm_lock, x_shm_barrier, x_shm_unmap,      x_fetch,        x_unfetch};

int x_open(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* f, int flags, int* out_flags) {
  File* w = reinterpret_cast<File*>(f);
  w->base.pMethods = nullptr;
  w->real = reinterpret_cast<sqlite3_file*>(reinterpret_cast<char*>(f) + sizeof(File));
  if (const int rc = faults().check(Op::open)) return rc;
  const int rc = g_base->xOpen(g_base, name, w->real, flags, out_flags);
  if (w->real->pMethods) w->base.pMethods = &kMethods;
  return rc;
}
int x_delete(sqlite3_vfs*, const char* name, int sync) {
  return g_base->xDelete(g_base, name, sync);
}
int x_access(sqlite3_vfs*, const char* name, int flags, int* out) {
  return g_base->xAccess(g_base, name, flags, out);
}
int x_full_pathname(sqlite3_vfs*, const char* name, int n, char* out) {
  return g_base->xFullPathname(g_base, name, n, out);
}
void* x_dl_open(sqlite3_vfs*, const char* name) {
  return g_base->xDlOpen(g_base, name);
}
void x_dl_error(sqlite3_vfs*, int n, char* msg) {
  g_base->xDlError(g_base, n, msg);
}
void (*x_dl_sym(sqlite3_vfs*, void* h, const char* sym))(void) {
  return g_base->xDlSym(g_base, h, sym);
}
void x_dl_close(sqlite3_vfs*, void* h) {
  g_base->xDlClose(g_base, h);
}
int x_randomness(sqlite3_vfs*, int n, char* out) {
  return g_base->xRandomness(g_base, n, out);
}
int x_sleep(sqlite3_vfs*, int us) {
  return g_base->xSleep(g_base, us);
}
int x_current_time(sqlite3_vfs*, double* t) {
  return g_base->xCurrentTime(g_base, t);
}
int x_last_error(sqlite3_vfs*, int n, char* msg) {
  return g_base->xGetLastError(g_base, n, msg);
}
int x_current_time64(sqlite3_vfs*, sqlite3_int64* t) {
  return g_base->xCurrentTimeInt64(g_base, t);
}

// Registers the fault VFS as the default once; the platform's stays reachable by name ("unix"),
// which the test's own checking connections use.
void install_fault_vfs() {
  static sqlite3_vfs vfs{};
  static std::once_flag once;
  std::call_once(once, [] {
    g_base = sqlite3_vfs_find(nullptr);
    vfs.iVersion = 2;
    vfs.szOsFile = static_cast<int>(sizeof(File)) + g_base->szOsFile;
    vfs.mxPathname = g_base->mxPathname;
    vfs.zName = "moura-fault";
    vfs.xOpen = x_open;
    vfs.xDelete = x_delete;
    vfs.xAccess = x_access;
    vfs.xFullPathname = x_full_pathname;
    vfs.xDlOpen = x_dl_open;
    vfs.xDlError = x_dl_error;
    vfs.xDlSym = x_dl_sym;
    vfs.xDlClose = x_dl_close;
    vfs.xRandomness = x_randomness;
    vfs.xSleep = x_sleep;
    vfs.xCurrentTime = x_current_time;
    vfs.xGetLastError = x_last_error;
    vfs.xCurrentTimeInt64 = x_current_time64;
    ASSERT_EQ(sqlite3_vfs_register(&vfs, 1), SQLITE_OK);
  });
}

// ------------------------------------------------------------------------------ checking a store

// A connection of the test's own, through the platform's VFS (no fault reaches it).
struct Direct {
  sqlite3* db = nullptr;
  explicit Direct(const std::filesystem::path& p) {
    EXPECT_EQ(sqlite3_open_v2(p.c_str(), &db, SQLITE_OPEN_READWRITE, g_base->zName), SQLITE_OK);
    sqlite3_busy_timeout(db, 5000);
    sqlite3_exec(db, "PRAGMA synchronous=OFF", nullptr, nullptr, nullptr);  // the test's; quick
  }
  ~Direct() { sqlite3_close(db); }
  std::vector<std::string> rows(const std::string& sql) {
    std::vector<std::string> out;
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK)
        << sql << ": " << sqlite3_errmsg(db);
    while (st && sqlite3_step(st) == SQLITE_ROW) {
      std::string row;
      for (int i = 0; i < sqlite3_column_count(st); ++i) {
        const unsigned char* t = sqlite3_column_text(st, i);
        row += (i ? "|" : "") + (t ? std::string(reinterpret_cast<const char*>(t)) : std::string("NULL"));
      }
      out.push_back(row);
    }
    sqlite3_finalize(st);
    return out;
  }
  void exec(const std::string& sql) {
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK)
        << sql << ": " << sqlite3_errmsg(db);
  }
};

// Every row of every table (the schema read from the file), in key order, as text.
std::string dump(const std::filesystem::path& p) {
  Direct d(p);
  std::string out;
  for (const std::string& table : d.rows("SELECT name FROM sqlite_schema WHERE type='table' ORDER BY name")) {
    out += "## " + table + "\n";
    std::vector<std::string> rows = d.rows("SELECT * FROM \"" + table + "\"");
    std::sort(rows.begin(), rows.end());
    for (const std::string& row : rows)
      out += row + "\n";
  }
  return out;
}

// The rows of one dump that the other does not have ("" when equal), the first few of each.
std::string difference(const std::string& got, const std::string& want) {
  const auto lines = [](const std::string& text) {
    std::multiset<std::string> out;
    std::istringstream in(text);
    for (std::string l; std::getline(in, l);)
      out.insert(l);
    return out;
  };
  const auto a = lines(got), b = lines(want);
  std::vector<std::string> extra, missing;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(extra));
  std::set_difference(b.begin(), b.end(), a.begin(), a.end(), std::back_inserter(missing));
  std::string out;
  for (std::size_t i = 0; i < std::min<std::size_t>(extra.size(), 5); ++i)
    out += "stored, not in the clean run: " + extra[i] + "\n";
  for (std::size_t i = 0; i < std::min<std::size_t>(missing.size(), 5); ++i)
    out += "in the clean run, not stored: " + missing[i] + "\n";
  return out;
}

std::string integrity(const std::filesystem::path& p) {
  Direct d(p);
  std::string out;
  for (const std::string& r : d.rows("PRAGMA integrity_check"))
    out += r;
  return out;
}

// ------------------------------------------------------------------------------ the workload

constexpr TimeNs kT0 = 1361404800LL * kNsPerSecond;  // 2013-02-21T00:00:00Z

MinuteRow minute(int i) {
  MinuteRow m;
  m.station = "TOLEDO";
  m.time = kT0 + i * kNsPerMinute;
  m.b1 = {20000.0 + i, -1089.5, 34981.2};
  m.b2 = {20001.0 + i, NAN, 34982.2};
  m.tmp1 = 5.25;
  m.tmp2 = 5.5;
  m.coverage = 1;
  return m;
}

// The batches of the workload, each one transaction: every kind of write the service makes, the
// checkpoint's (suppression counts added, its blob and meta) and retention's among them.
std::vector<std::vector<StoreWriter::Work>> workload() {
  std::vector<std::vector<StoreWriter::Work>> out(5);
  for (int i = 0; i < 120; ++i)
    out[0].push_back(store_work(minute(i)));
  for (int i = 0; i < 40; ++i)
    out[0].push_back(store_work(SampleRow{
        "TOLEDO", kT0 + i * kNsPerSecond, static_cast<std::uint32_t>(i), {1.0 * i, 2, 3}, {4, 5, 6}, 0}));
  out[1].push_back([](Store& s) {
    for (int i = 0; i < 90; ++i)
      if (const int rc = s.put_reference({"SPT", kT0 + i * kNsPerMinute, 1.0 * i, 2, 3, 4, "variation"}))
        return rc;
    return s.put_fetch_day({"SPT", 15757, 90, "variation", kT0, "stamp"});
  });
  for (int k = 0; k < 3; ++k)
    out[1].push_back([k](Store& s) { return s.log_fetch({kT0 + k, "http://127.0.0.1/x", 200, "ok", 0.25}); });
  for (int i = 0; i < 30; ++i) {
    ComparisonRow c;
    c.station = "TOLEDO";
    c.time = kT0 + i * kNsPerMinute;
    c.reference = {1.0 * i, 2, 3};
    c.residual = {0.5, 0.25, NAN, 1, 2, 3};
    out[2].push_back(store_work(c));
  }
  for (int i = 0; i < 6; ++i) {
    EstimateRow e;
    e.station = "TOLEDO";
    e.axis = i % 2 ? "X1" : "Y2";
    e.time = kT0 + i * kNsPerMinute;
    e.eq22_ppm_per_c = -3700;
    e.per_c = -0.0037;
    e.stderr_per_c = 1e-5;
    e.bias_nt = 2;
    e.temperature_span_c = 12;
    e.n = 100 + i;
    e.status = "ok";
    e.source = "joint_fit";
    e.new_per_c = -0.0036;
    e.sigma_per_c = 2e-5;
    e.verdict = "separable";
    out[2].push_back(store_work(e));
  }
  out[2].push_back(
      store_work(StormRow{"TOLEDO", "moura1", kT0, kT0 + 3600 * kNsPerSecond, 0, -120, "intense", 0, 0}));
  // As Checkpoints::take: counts added, then the blob and the meta row.
  const auto checkpoint = [](int n) {
    return [n](Store& s) {
      for (const char* reason : {"crc", "spike"})
        if (const int rc = s.add_suppressions("TOLEDO", 15757, "Y2", reason, n)) return rc;
      if (const int rc =
              s.put_state("checkpoint.comparison", std::string("\0blob\xff", 6) + std::to_string(n)))
        return rc;
      return s.put_state("checkpoint.meta", "{\"n\":" + std::to_string(n) + "}");
    };
  };
  out[2].push_back(checkpoint(3));
  // Retention, between two checkpoints: its DELETEs must fail the batch, not be passed over.
  out[3].push_back(checkpoint(4));
  out[3].push_back(prune_work(kT0 + 30 * kNsPerMinute));
  out[3].push_back(checkpoint(5));
  out[3].push_back([](Store& s) { return s.log_fetch({kT0 + 99, "http://127.0.0.1/y", 503, "retry", 1.5}); });
  for (int i = 120; i < 180; ++i)
    out[4].push_back(store_work(minute(i)));
  out[4].push_back([](Store& s) {
    for (int i = 0; i < 90; i += 3)
      if (const int rc = s.put_reference({"SPT", kT0 + i * kNsPerMinute, 10.0 * i, 20, 30, 40, "definitive"}))
        return rc;
    return SQLITE_OK;
  });
  out[4].push_back(store_work(StormRow{"TOLEDO", "moura1", kT0, kT0 + 3600 * kNsPerSecond,
                                       kT0 + 7200 * kNsPerSecond, -150, "intense", 0, 0}));
  out[4].push_back(checkpoint(6));
  return out;
}

// A store made and closed before the faults (so that the writer's connection reads its schema
// from the file like a restarted service's).
void make_store(const std::filesystem::path& db) {
  std::string error;
  ASSERT_TRUE(Store::open(db.string(), error)) << error;
}

// A new store at `db` and its writer (retrying every 10 ms), both through the fault VFS; null when the
// store does not open.
std::unique_ptr<StoreWriter> writer_on_fault_vfs(const std::filesystem::path& db, std::size_t max_queue) {
  install_fault_vfs();
  make_store(db);
  std::string error;
  auto store = Store::open(db.string(), error);
  EXPECT_TRUE(store) << error;
  if (!store) return nullptr;
  return std::make_unique<StoreWriter>(std::move(store), max_queue, 0.01);
}

struct Outcome {
  bool flushed = true;              // every batch committed in the end
  std::vector<std::string> states;  // the writer's state when a batch did not commit in time
};

// Runs the workload through a writer, each batch flushed before the next. Before each batch the
// test's own connection writes a row of its own (as another process would), so that the writer's
// page cache is stale and every statement reads the file: a read fault can meet each of them.
// `on_stall` is called when a batch does not commit within `patience_s` (the fault holds): it may
// lift the fault.
Outcome run_workload(const std::filesystem::path& db, double patience_s,
                     const std::function<void()>& on_stall, const std::function<void()>& arm) {
  Outcome o;
  struct Disarm {
    ~Disarm() { faults().disarm(); }
  } disarm_last;  // after the writer and its store are gone
  std::string error;
  auto store = Store::open(db.string(), error);
  EXPECT_TRUE(store) << error;
  if (!store) return {false, {}};
  StoreWriter w(std::move(store), 1'000'000, 0.005);
  arm();
  int k = 0;
  for (auto& batch : workload()) {
    {
      Direct other(db);
      other.exec("CREATE TABLE IF NOT EXISTS other(k INTEGER PRIMARY KEY)");
      other.exec("INSERT OR REPLACE INTO other VALUES(" + std::to_string(k++) + ")");
    }
    // The batch is pushed while the writer waits in a gate of its own (an empty transaction), so that
    // it takes the batch whole: the same transactions, and calls, as in the clean run.
    // (A fault that stops the writer before the gate leaves it closed: the test waits a second.)
    struct Gate {
      std::atomic<bool> entered{false}, open{false};
    };
    const auto gate = std::make_shared<Gate>();
    w.push([gate](Store&) {
      gate->entered = true;
      while (!gate->open)
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      return SQLITE_OK;
    });
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(1);
    while (!gate->entered && std::chrono::steady_clock::now() < give_up)
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    for (auto& work : batch)
      w.push(std::move(work));
    gate->open = true;
    // Committed, or the writer says what holds it (within `patience_s`).
    const auto give_up_at = std::chrono::steady_clock::now() + std::chrono::duration<double>(patience_s);
    bool flushed = false;
    while (!(flushed = w.flush(0.02)) && w.state() == "ok" && std::chrono::steady_clock::now() < give_up_at) {
    }
    if (!flushed) {
      o.states.push_back(w.state());
      on_stall();
      if (!w.flush(20)) {
        o.flushed = false;
        break;
      }
    }
  }
  EXPECT_EQ(w.state(), "ok");
  EXPECT_EQ(w.dropped(), 0u);
  EXPECT_EQ(w.refused(), 0u) << w.last_refused();
  return o;  // the writer closes the store here, the fault still armed: SQLite checkpoints its WAL
}

struct Case {
  Op op;
  int rc;
  const char* name;  // of the error
};

// The calls of each kind that the workload makes without a fault, and what it stores.
struct Baseline {
  std::array<long, static_cast<std::size_t>(Op::count)> calls{};
  std::string dump;
};

Baseline baseline(const TempDir& dir) {
  install_fault_vfs();
  const auto db = dir / "clean.db";
  make_store(db);
  Baseline b;
  const Outcome o = run_workload(
      db, 20, [] {}, [] { faults().arm(Op::count, 0, SQLITE_OK, 0); });
  EXPECT_TRUE(o.flushed);
  EXPECT_TRUE(o.states.empty());
  b.calls = faults().calls();
  b.dump = dump(db);
  return b;
}

// Up to `most` call numbers spread over [0, n), the first and the last among them.
std::vector<long> points(long n, long most) {
  std::vector<long> out;
  if (n <= 0) return out;
  if (n <= most) {
    for (long i = 0; i < n; ++i)
      out.push_back(i);
    return out;
  }
  for (long k = 0; k < most; ++k)
    out.push_back(k * (n - 1) / (most - 1));
  return out;
}

// ------------------------------------------------------------------------------ the tests

// One failed call at each call the workload makes (of every kind, up to 16 points a kind): the batch
// it hits is rolled back and tried again, and the store ends as the clean run's.
TEST(StoreFault, EveryCallFailingOnceLeavesTheStoreAsWithoutAFault) {
  TempDir dir;
  const Baseline clean = baseline(dir);
  for (std::size_t i = 0; i < clean.calls.size(); ++i)
    std::printf("clean workload: %ld %s call(s)\n", clean.calls[i], kOpNames[i]);
  const std::vector<Case> cases{{Op::read, SQLITE_IOERR_READ, "EIO"},   {Op::write, SQLITE_FULL, "ENOSPC"},
                                {Op::write, SQLITE_IOERR_WRITE, "EIO"}, {Op::sync, SQLITE_IOERR_FSYNC, "EIO"},
                                {Op::lock, SQLITE_BUSY, "busy"},        {Op::shm_lock, SQLITE_BUSY, "busy"}};
  int runs = 0;
  for (const Case& c : cases) {
    const long n = clean.calls[static_cast<std::size_t>(c.op)];
    ASSERT_GT(n, 0) << kOpNames[static_cast<std::size_t>(c.op)];
    for (const long at : points(n, 16)) {
      SCOPED_TRACE(std::string(kOpNames[static_cast<std::size_t>(c.op)]) + " " + c.name + " at call " +
                   std::to_string(at));
      const auto db = dir / ("case" + std::to_string(runs++) + ".db");
      make_store(db);
      const Outcome o = run_workload(
          db, 20, [] {}, [&] { faults().arm(c.op, at, c.rc, 1); });
      ASSERT_TRUE(o.flushed);
      EXPECT_EQ(faults().failed(), 1);
      EXPECT_EQ(integrity(db), "ok");
      EXPECT_EQ(difference(dump(db), clean.dump), "");
      std::filesystem::remove(db);
    }
  }
  std::printf("%d runs with one failed call each\n", runs);
}

// A fault that lasts (a full disk, a failing disk, another process holding the lock) from each of
// several points: the writer says so (`disk full`, `I/O error: …`, `locked`), keeps every row, and
// stores them all, once, when the fault is lifted.
TEST(StoreFault, ALastingFaultIsReportedAndEverythingIsStoredWhenItEnds) {
  TempDir dir;
  const Baseline clean = baseline(dir);
  struct Lasting {
    Case c;
    const char* state;  // how the writer's state begins meanwhile
    long most;          // points
  };
  const std::vector<Lasting> cases{{{Op::write, SQLITE_FULL, "ENOSPC"}, "disk full", 6},
                                   {{Op::write, SQLITE_IOERR_WRITE, "EIO"}, "I/O error", 4},
                                   {{Op::sync, SQLITE_IOERR_FSYNC, "EIO"}, "I/O error", 4},
                                   {{Op::read, SQLITE_IOERR_READ, "EIO"}, "I/O error", 4},
                                   {{Op::shm_write, SQLITE_BUSY, "busy"}, "locked", 2}};
  int runs = 0, stalled = 0;
  for (const Lasting& l : cases) {
    const long n = clean.calls[static_cast<std::size_t>(l.c.op)];
    for (const long at : points(n, l.most)) {
      SCOPED_TRACE(std::string(kOpNames[static_cast<std::size_t>(l.c.op)]) + " " + l.c.name + " from call " +
                   std::to_string(at));
      const auto db = dir / ("case" + std::to_string(runs++) + ".db");
      make_store(db);
      // SQLite waits out a busy lock for its busy timeout (2 s) before the writer hears of it.
      const double patience = l.c.rc == SQLITE_BUSY ? 5 : 2;
      const Outcome o = run_workload(
          db, patience, [] { faults().disarm(); }, [&] { faults().arm(l.c.op, at, l.c.rc, -1); });
      ASSERT_TRUE(o.flushed);
      EXPECT_GE(faults().failed(), 1);
      // It held one batch back; or it came at the close (SQLite's checkpoint of the WAL), after all.
      ASSERT_LE(o.states.size(), 1u);
      if (!o.states.empty()) {
        ++stalled;
        EXPECT_EQ(o.states[0].rfind(l.state, 0), 0u) << o.states[0];
      }
      EXPECT_EQ(integrity(db), "ok");
      EXPECT_EQ(difference(dump(db), clean.dump), "");
      std::filesystem::remove(db);
    }
  }
  std::printf("%d runs with a lasting fault, %d of them holding a batch back\n", runs, stalled);
  EXPECT_GE(stalled, runs - 5);
}

// The store cannot be opened (xOpen fails: EIO, ENOSPC): an error naming the file, no crash.
TEST(StoreFault, AStoreThatCannotBeOpenedIsAnError) {
  TempDir dir;
  install_fault_vfs();
  for (const int rc : {SQLITE_IOERR, SQLITE_FULL, SQLITE_CANTOPEN}) {
    faults().arm(Op::open, 0, rc, -1);
    std::string error;
    auto s = Store::open((dir / "moura.db").string(), error);
    faults().disarm();
    EXPECT_FALSE(s);
    EXPECT_NE(error.find("moura.db"), std::string::npos) << error;
  }
  // Its WAL cannot be opened (the second file): the same.
  make_store(dir / "moura.db");
  faults().arm(Op::open, 1, SQLITE_IOERR, -1);
  std::string error;
  auto s = Store::open((dir / "moura.db").string(), error);
  faults().disarm();
  if (s) {
    EXPECT_EQ(s->put_minute(minute(0)) & 0xff, SQLITE_OK);  // opened the WAL later, after the fault
  } else {
    EXPECT_NE(error.find("moura.db"), std::string::npos) << error;
  }
}

// A statement that cannot be prepared (here: another process dropped its table) is an error, not a
// null statement used (Debian's SQLite has no API armour: that crashed). The work is refused alone,
// logged and counted, and the rows around it are stored.
TEST(StoreFault, AStatementThatCannotBePreparedIsRefusedAndTheRestStored) {
  TempDir dir;
  const auto db = dir / "moura.db";
  const auto writer = writer_on_fault_vfs(db, 1'000'000);
  ASSERT_TRUE(writer);
  StoreWriter& w = *writer;
  w.push(store_work(minute(0)));
  ASSERT_TRUE(w.flush(10));
  Direct(db).exec("DROP TABLE storm_events");
  w.push(store_work(minute(1)));
  w.push(store_work(StormRow{"TOLEDO", "moura1", kT0, 0, 0, -120, "intense", 0, 0}));
  w.push(store_work(minute(2)));
  ASSERT_TRUE(w.flush(10));
  EXPECT_EQ(w.state(), "ok");
  EXPECT_EQ(w.refused(), 1u);
  EXPECT_NE(w.last_refused().find("no such table: storm_events"), std::string::npos) << w.last_refused();
  EXPECT_EQ(Direct(db).rows("SELECT count(*) FROM minutes"), std::vector<std::string>{"3"});
  // A read of it is empty, not a crash.
  std::string error;
  auto reader = Store::open(db.string(), error, true);
  ASSERT_TRUE(reader) << error;
  EXPECT_TRUE(reader->storms("TOLEDO", 0, INT64_MAX).empty());
  EXPECT_EQ(integrity(db), "ok");
}

// Retention that fails is a failed batch (it was reported as done): with the transaction rolled
// back by SQLite, the work after it in the batch was committed on its own, and again at the retry.
TEST(StoreFault, AFailedPruneIsAnError) {
  TempDir dir;
  install_fault_vfs();
  const auto db = dir / "moura.db";
  make_store(db);
  std::string error;
  auto store = Store::open(db.string(), error);
  ASSERT_TRUE(store) << error;
  ASSERT_EQ(store->put_minute(minute(0)), SQLITE_OK);
  Direct(db).exec("CREATE TABLE other(k)");  // the writer's cache is stale: the DELETE reads the file
  faults().arm(Op::read, 0, SQLITE_IOERR_READ, -1);
  EXPECT_EQ(store->prune(kT0 + kNsPerMinute), -1);
  std::int64_t deleted = 0;
  EXPECT_EQ(store->prune(kT0 + kNsPerMinute, deleted) & 0xff, SQLITE_IOERR);
  faults().disarm();
  EXPECT_EQ(store->prune(kT0 + kNsPerMinute), 1);
}

// The queue full while the store cannot be written (a disk full that lasts; the fault VFS, not a lock
// held by a second connection: whether two connections of one process exclude each other depends on
// the file system's locks, and on CI's they did not): the oldest writes are dropped and counted, and no
// checkpoint queued with or after them is stored: the store's checkpoint stays the one before the rows
// dropped, so that a restart makes them again from the raw journal. (Before, the next checkpoint was stored
// over them and they were lost for good.)
TEST(StoreFault, AFullQueueHoldsCheckpointsBack) {
  TempDir dir;
  const auto db = dir / "moura.db";
  const auto writer = writer_on_fault_vfs(db, 50);
  ASSERT_TRUE(writer);
  StoreWriter& w = *writer;
  const auto checkpoint = [](int n) {
    return [n](Store& s) { return s.put_state("checkpoint.meta", std::to_string(n)); };
  };
  w.push(store_work(minute(0)));
  w.push_checkpoint(checkpoint(1));
  ASSERT_TRUE(w.flush(10));
  faults().arm(Op::write, 0, SQLITE_FULL, -1);
  for (int i = 1; i <= 40; ++i)
    w.push(store_work(minute(i)));
  w.push_checkpoint(checkpoint(2));
  for (int i = 41; i <= 80; ++i)
    w.push(store_work(minute(i)));
  w.push_checkpoint(checkpoint(3));
  EXPECT_FALSE(w.flush(0.5));
  EXPECT_EQ(w.state(), "disk full");
  faults().disarm();
  ASSERT_TRUE(w.flush(20));
  Direct other(db);
  EXPECT_EQ(w.state(), "ok");
  EXPECT_GT(w.dropped(), 0u);
  EXPECT_GE(w.held_checkpoints(), 1u);
  EXPECT_EQ(other.rows("SELECT value FROM state WHERE name='checkpoint.meta'"),
            std::vector<std::string>{"1"});
  const auto n = other.rows("SELECT count(*) FROM minutes");
  ASSERT_EQ(n.size(), 1u);
  std::printf("queue of 50: %llu write(s) dropped, %llu checkpoint(s) held back, %s minutes stored\n",
              static_cast<unsigned long long>(w.dropped()),
              static_cast<unsigned long long>(w.held_checkpoints()), n[0].c_str());
}

// A store that cannot be written for a long time (a disk full that lasts) while the service goes on
// taking a checkpoint every `checkpoint_s`: the writer holds one checkpoint's state, not one per period
// (a 14-day comparison state is ≈ 4.4 MB: a day of them every 10 minutes would be 630 MB), the
// increments of every replaced checkpoint go into the one committed, none twice, and each checkpoint is
// committed after every row queued before it.
TEST(StoreFault, ANewerCheckpointReplacesTheOneWaitingAndCarriesItsIncrements) {
  TempDir dir;
  const auto db = dir / "moura.db";
  const auto writer = writer_on_fault_vfs(db, 1'000'000);
  ASSERT_TRUE(writer);
  StoreWriter& w = *writer;
  std::vector<std::weak_ptr<std::string>> states;  // each checkpoint's state, 1 MB
  std::mutex seen_mu;
  std::vector<std::pair<int, std::size_t>> seen;  // (checkpoint, minutes stored when it ran)
  const auto checkpoint = [&](int n) {
    auto state = std::make_shared<std::string>(1 << 20, static_cast<char>('a' + n % 26));
    states.push_back(state);
    StoreWriter::CheckpointWork c;
    c.increments = [](Store& s) { return s.add_suppressions("ST", 0, "X1", "spike", 1); };
    c.state = [&, n, state](Store& s) {
      {
        std::lock_guard<std::mutex> l(seen_mu);
        seen.emplace_back(n, s.minutes("TOLEDO", 0, INT64_MAX).size());
      }
      if (const int rc = s.put_state("checkpoint.state", *state); rc != SQLITE_OK) return rc;
      return s.put_state("checkpoint.meta", std::to_string(n));
    };
    return c;
  };
  faults().arm(Op::write, 0, SQLITE_FULL, -1);
  constexpr int kCheckpoints = 60;
  std::size_t most_alive = 0;
  for (int k = 1; k <= kCheckpoints; ++k) {
    for (int i = 0; i < 10; ++i)
      w.push(store_work(minute((k - 1) * 10 + i)));
    w.push_checkpoint(checkpoint(k));
    std::size_t alive = 0;
    for (const auto& s : states)
      alive += s.expired() ? 0 : 1;
    most_alive = std::max(most_alive, alive);
    if (k % 10 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(30));  // retries meanwhile
  }
  EXPECT_FALSE(w.flush(0.3));
  EXPECT_EQ(w.state(), "disk full");
  EXPECT_EQ(w.backlog(), kCheckpoints * 10u + 1u) << "the rows and one checkpoint wait";
  // One waiting, and at most one more in a batch being tried.
  EXPECT_LE(most_alive, 2u);
  faults().disarm();
  ASSERT_TRUE(w.flush(20));
  EXPECT_EQ(w.state(), "ok");
  EXPECT_EQ(w.dropped(), 0u);
  EXPECT_EQ(w.held_checkpoints(), 0u);
  EXPECT_GE(w.replaced_checkpoints(), static_cast<std::uint64_t>(kCheckpoints - 2));
  Direct other(db);
  EXPECT_EQ(other.rows("SELECT value FROM state WHERE name='checkpoint.meta'"),
            std::vector<std::string>{std::to_string(kCheckpoints)});
  EXPECT_EQ(other.rows("SELECT count FROM suppressions"),
            std::vector<std::string>{std::to_string(kCheckpoints)})
      << "every checkpoint's increments once";
  EXPECT_EQ(other.rows("SELECT count(*) FROM minutes"),
            std::vector<std::string>{std::to_string(kCheckpoints * 10)});
  // Each run of a checkpoint's state (the failed tries included) saw every row queued before it.
  for (const auto& [n, minutes] : seen)
    EXPECT_GE(minutes, static_cast<std::size_t>(n) * 10u) << "checkpoint " << n << " ran before its rows";
  std::printf("%d checkpoints of 1 MB against a full disk: %zu state(s) alive at most, %llu replaced\n",
              kCheckpoints, most_alive, static_cast<unsigned long long>(w.replaced_checkpoints()));
}

}  // namespace
}  // namespace moura
