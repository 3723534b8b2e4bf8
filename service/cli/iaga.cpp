// `moura iaga info | dump | convert`: the IAGA-2002 tools.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "core/number_text.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"
#include "service/atomic_file.hpp"
#include "service/cli/command.hpp"
#include "service/cli/iaga_dump_text.hpp"
#include "service/cli/shared.hpp"

namespace moura::cli {

namespace {

using iaga::File;

// Runs job(i) for every i < n on every core (at most 8 threads), each i once; returns when all are done.
// The commands below then write what the jobs gave in i's order, as one thread would have.
template <class Job>
void on_every_core(std::size_t n, const Job& job) {
  std::atomic<std::size_t> next{0};
  const auto work = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < n;)
      job(i);
  };
  const std::size_t threads =
      std::min<std::size_t>({std::max(1u, std::thread::hardware_concurrency()), 8, n});
  std::vector<std::jthread> pool;
  try {
    for (std::size_t t = 1; t < threads; ++t)
      pool.emplace_back(work);
  } catch (const std::system_error&) {
    // No more threads to be had: the ones started and this one do the work.
  }
  work();
}

struct Loaded {
  std::vector<File> files;
  bool ok = true;
};

Loaded load(const std::vector<std::string>& paths, bool skip_bad) {
  Loaded l;
  l.ok = read_iaga_files(paths, l.files, skip_bad);
  return l;
}

// As load, the files read on every core: the same files, messages (in the files' order) and result.
Loaded load_on_every_core(const std::vector<std::string>& paths, bool skip_bad) {
  Loaded l;
  l.files.assign(paths.size(), File{});
  std::vector<iaga::ReadResult> results(paths.size());
  on_every_core(paths.size(), [&](std::size_t i) {
    results[i] = iaga::read_file(paths[i], l.files[i], {.skip_bad = skip_bad});
  });
  for (const iaga::ReadResult& r : results) {
    for (const Error& e : r.skipped)
      fmt::print(stderr, "skipped {}\n", e.to_string());
    if (!r) {
      fmt::print(stderr, "{}\n", r.error->to_string());
      l.ok = false;
    }
  }
  return l;
}

// What `info` says of a file's records, gathered as they stream by (iaga::RecordSummary, the reader's
// Sink::summary): nothing is kept of them, so that a file costs its parse alone (a year as one file or as 365
// day files alike), and the conformant records are not even made into Records.
using iaga::RecordSummary;

// ---- Reading files in parts on every core (issue 17: a year in one file is one parse otherwise) ----

constexpr std::size_t kPiece = 128 << 10;  // a pread(2) of this size: the buffer stays in the core's cache

// An open file descriptor, closed at the end of its scope.
struct Fd {
  int fd = -1;
  explicit Fd(const std::string& path) : fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC)) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
};

// This thread's read buffer, kept from read to read: fresh pages are costly on this machine
// (docs/benchmarks.md), a year of day files is 365 reads and a year in one file 300 pieces.
struct PieceBuffer {
  std::unique_ptr<char[]> data;
  std::size_t capacity = 0;
  void reserve(std::size_t n) {
    if (n <= capacity) return;
    auto bigger = std::make_unique_for_overwrite<char[]>(n);
    // (the caller copies what it keeps)
    data = std::move(bigger);
    capacity = n;
  }
};

PieceBuffer& thread_buffer() {
  thread_local PieceBuffer b;
  b.reserve(kPiece + 4096);
  return b;
}

ssize_t pread_full(int fd, char* into, std::size_t n, std::size_t offset) {
  std::size_t got = 0;
  while (got < n) {
    const ssize_t r = ::pread(fd, into + got, n - got, static_cast<off_t>(offset + got));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return -1;
    if (r == 0) break;
    got += static_cast<std::size_t>(r);
  }
  return static_cast<ssize_t>(got);
}

// Calls fn with the bytes [begin, end) of fd in pieces of whole lines (`end` is a line start or the file's
// end, whose last line may be unfinished); false when the bytes could not all be read.
template <class Fn>
bool for_each_piece(int fd, std::size_t begin, std::size_t end, Fn&& fn) {
  PieceBuffer& pb = thread_buffer();
  std::unique_ptr<char[]> own;  // a line longer than a piece (no IAGA-2002 line is): a buffer of its own
  char* buf = pb.data.get();
  std::size_t capacity = pb.capacity, have = 0, off = begin;
  while (off < end) {
    if (capacity - have < kPiece / 2) {
      auto bigger = std::make_unique_for_overwrite<char[]>(2 * capacity);
      std::memcpy(bigger.get(), buf, have);
      own = std::move(bigger);
      buf = own.get();
      capacity *= 2;
    }
    const ssize_t got = pread_full(fd, buf + have, std::min(capacity - have, end - off), off);
    if (got <= 0) return false;
    off += static_cast<std::size_t>(got);
    const std::size_t total = have + static_cast<std::size_t>(got);
    if (off == end) {
      fn(std::string_view(buf, total));
      return true;
    }
    const void* nl = ::memrchr(buf, '\n', total);
    if (!nl) {
      have = total;
      continue;
    }
    const std::size_t whole = static_cast<std::size_t>(static_cast<const char*>(nl) - buf) + 1;
    fn(std::string_view(buf, whole));
    have = total - whole;
    std::memmove(buf, buf + whole, have);
  }
  return true;
}

// Line starts of fd in [from, size), about `parts` runs apart: from, ..., size (at least {from, size}).
std::vector<std::size_t> line_cuts(int fd, std::size_t from, std::size_t size, std::size_t parts) {
  std::vector<std::size_t> cuts{from};
  for (std::size_t k = 1; k < parts; ++k) {
    const std::size_t c = from + (size - from) / parts * k;
    if (c <= cuts.back()) continue;
    // The first line start at or after c: just after the first line end at or after c - 1.
    std::size_t start = 0;
    char buf[4096];
    for (std::size_t off = c - 1; off < size && start == 0;) {
      const ssize_t got = pread_full(fd, buf, std::min(sizeof buf, size - off), off);
      if (got <= 0) break;
      if (const void* nl = std::memchr(buf, '\n', static_cast<std::size_t>(got)))
        start = off + static_cast<std::size_t>(static_cast<const char*>(nl) - buf) + 1;
      off += static_cast<std::size_t>(got);
    }
    if (start == 0 || start >= size) break;  // the rest is one line
    if (start > cuts.back()) cuts.push_back(start);
  }
  cuts.push_back(size);
  return cuts;
}

// What a first reading of a file gives: its header and the summary of its records, and either the reader's
// messages (`parted` false: read as one stream) or, when it was read in parts without one, where its records
// start and its first record (`parted` true).
struct Scan {
  bool parted = false;
  iaga::ReadResult result;  // the reader's errors and skipped lines; final_newline
  iaga::Header header;
  RecordSummary sum;
  iaga::TextHead head;
  iaga::Record first_record;
  std::size_t size = 0;
  std::shared_ptr<const Fd> fd;  // when asked for, the file still open (for dump's second reading)
};

constexpr std::size_t kPartBytes = 4 << 20;  // a file of more is read in parts, on every core

// The file read as its head and parts (on every core when it has several); false when that was not clean
// (a message to give, or the head not in the first piece): the caller reads it as one stream instead.
bool scan_in_parts(const std::string& path, std::size_t part_bytes, bool keep_fd, Scan& s) {
  auto owned = std::make_shared<const Fd>(path);
  const Fd& fd = *owned;
  struct stat st {};
  if (fd.fd < 0 || ::fstat(fd.fd, &st) != 0 || st.st_size <= 0) return false;
  s.size = static_cast<std::size_t>(st.st_size);
  PieceBuffer& pb = thread_buffer();
  const ssize_t n = pread_full(fd.fd, pb.data.get(), std::min(kPiece, s.size), 0);
  if (n <= 0) return false;
  const std::string_view first(pb.data.get(), static_cast<std::size_t>(n));
  iaga::Sink hs;
  hs.on_header = [&s](const iaga::Header& h) { s.header = h; };
  hs.on_records = [&s](std::span<const iaga::Record> b) {
    s.sum.add(b);
    s.first_record = b.front();
  };
  s.head = iaga::parse_head(first, path, hs);
  if (!s.head.clean) return false;
  bool final_newline = true;
  const std::size_t rest = s.size - s.head.end;
  const std::size_t nparts = std::clamp<std::size_t>(rest / part_bytes, 1, 64);
  TimeNs last = s.head.first_time;
  if (static_cast<std::size_t>(n) == s.size && nparts == 1) {  // the whole file is in the first piece
    RecordSummary part;
    iaga::Sink ps;
    ps.summary = &part;
    iaga::PartParser pp(s.head, ps);
    pp.feed(first.substr(s.head.end));
    const iaga::PartResult r = pp.finish();
    if (!r.clean || (r.records && r.first <= last)) return false;
    s.sum.merge(part);
    final_newline = first.back() == '\n';
  } else {
    const std::vector<std::size_t> cuts = line_cuts(fd.fd, s.head.end, s.size, nparts);
    const std::size_t m = cuts.size() - 1;
    std::vector<RecordSummary> sums(m);
    std::vector<iaga::PartResult> results(m);
    std::vector<char> read_ok(m, 0);
    on_every_core(m, [&](std::size_t i) {
      iaga::Sink ps;
      ps.summary = &sums[i];
      iaga::PartParser pp(s.head, ps);
      read_ok[i] = for_each_piece(fd.fd, cuts[i], cuts[i + 1], [&pp](std::string_view l) { pp.feed(l); });
      results[i] = pp.finish();
    });
    for (std::size_t i = 0; i < m; ++i) {
      const iaga::PartResult& r = results[i];
      if (!read_ok[i] || !r.clean || (r.records && r.first <= last)) return false;
      if (r.records) last = r.last;
      s.sum.merge(sums[i]);
    }
    char c = 0;
    if (pread_full(fd.fd, &c, 1, s.size - 1) != 1) return false;
    final_newline = c == '\n';
  }
  s.header.final_newline = final_newline;
  s.result.final_newline = final_newline;
  s.parted = true;
  if (keep_fd) s.fd = std::move(owned);
  return true;
}

// `head`: dump's second reading needs where the records start, which only a reading in parts says; info
// reads a file of less than two parts as one stream (as fast, and no second copy of its header).
// keep_fd: the file left open in the Scan (a reading in parts only).
Scan scan_file(const std::string& path, bool skip_bad, bool head, bool keep_fd = false,
               std::size_t part_bytes = kPartBytes) {
  Scan s;
  struct stat st {};
  const bool one_part = !head && ::stat(path.c_str(), &st) == 0 &&
                        static_cast<std::uint64_t>(st.st_size) < 2 * static_cast<std::uint64_t>(part_bytes);
  if (!one_part && scan_in_parts(path, part_bytes, keep_fd, s)) return s;
  s = Scan{};
  iaga::Sink sink;
  sink.on_header = [&s](const iaga::Header& h) { s.header = h; };
  sink.summary = &s.sum;
  s.result = iaga::read_stream(path, sink, {.skip_bad = skip_bad});
  s.header.final_newline = s.result.final_newline;
  return s;
}

void put_value(std::string& out, double v, int decimals, bool json) {
  if (!std::isfinite(v)) {
    if (json) out += "null";
    return;  // CSV: an empty field
  }
  append_fixed_as_fmt(out, v, decimals);  // fmt's "{:.Nf}" text, fast for the values a file held
}

int max_decimals(const iaga::Header& h) {
  int d = 0;
  for (int i = 0; i < h.layout.columns; ++i)
    d = std::max<int>(d, h.layout.decimals[static_cast<std::size_t>(i)]);
  return d;
}

bool flush(std::string& buf, bool force) {
  if (buf.size() < (1u << 20) && !force) return true;
  const bool ok = std::fwrite(buf.data(), 1, buf.size(), stdout) == buf.size();
  buf.clear();
  return ok;
}

// The records as dump writes them, appended to `out`.
struct DumpFormat {
  const iaga::Header& h;
  bool json;
  int decimals;                   // of X Y Z F: the most of the file's columns
  const iaga::XyzConverter* xyz;  // null: the native elements
  std::string s_name;             // F, or G

  void append(std::string& buf, std::span<const iaga::Record> records) const {
    if (xyz) {
      for (const iaga::Record& r : records) {
        const iaga::XyzSample x = xyz->convert(r);
        if (json) {
          buf += "{\"time\":\"";
          append_iso8601(buf, x.time);
          buf += "\",\"X\":";
          put_value(buf, x.x, decimals, true);
          buf += ",\"Y\":";
          put_value(buf, x.y, decimals, true);
          buf += ",\"Z\":";
          put_value(buf, x.z, decimals, true);
          buf += ",\"" + s_name + "\":";
          put_value(buf, x.s, decimals, true);
          buf += "}\n";
        } else {
          append_iso8601(buf, x.time);
          for (double v : {x.x, x.y, x.z, x.s}) {
            buf += ',';
            put_value(buf, v, decimals, false);
          }
          buf += '\n';
        }
      }
      return;
    }
    const int n = h.layout.columns;
    for (const iaga::Record& r : records) {
      if (json) {
        buf += "{\"time\":\"";
        append_iso8601(buf, r.time);
        buf += '"';
      } else {
        append_iso8601(buf, r.time);
      }
      for (int i = 0; i < n; ++i) {
        const auto k = static_cast<std::size_t>(i);
        if (json)
          buf += ",\"" + h.elements[k] + "\":";
        else
          buf += ',';
        put_value(buf, r.value[k], h.layout.decimals[k], json);
      }
      buf += json ? "}\n" : "\n";
    }
  }
};

bool write_out(const std::string& text) {
  return std::fwrite(text.data(), 1, text.size(), stdout) == text.size();
}

std::string detail_upper(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  return out;
}

// A growable output buffer whose pages are kept from use to use (no zero-filling, no shrinking).
struct TextBuffer {
  std::unique_ptr<char[]> data;
  std::size_t size = 0, capacity = 0;
  char* room(std::size_t n) {  // at least n bytes free at the end
    if (capacity - size < n) {
      const std::size_t c = std::max(2 * capacity, size + n);
      auto bigger = std::make_unique_for_overwrite<char[]>(c);
      if (size) std::memcpy(bigger.get(), data.get(), size);
      data = std::move(bigger);
      capacity = c;
    }
    return data.get() + size;
  }
  void append(std::string_view t) {
    std::memcpy(room(t.size()), t.data(), t.size());
    size += t.size();
  }
};

// dump's second reading: a run of lines of one file, [begin, end), as dump's text; first_record: the file's
// first record (the head's) goes before them.
struct DumpUnit {
  std::size_t file = 0;  // in time order
  std::size_t begin = 0, end = 0;
  bool first_of_file = false;
};

constexpr std::size_t kUnitBytes = 256 << 10;  // input bytes of a unit: about 190 kB of CSV

// What a thread formats at a time and this one writes in one write(2): units [first, last), of 3/4 kUnitBytes
// or more together (a year's day file, 103 kB, is one unit: two day files go together).
struct DumpBatch {
  std::size_t first = 0, last = 0;
};

// `moura iaga dump` in native elements of files that read cleanly and follow each other in time (no
// overlap, the same elements): each file is read twice and kept in memory never (a year's records or its
// text, tens of MB, cost more in fresh pages than their making: docs/benchmarks.md). First every file is
// read for its summary (scan_file: no message, its time range); then, in time order, its lines are turned
// into text in units of kUnitBytes on every core, each unit written in order as soon as it and those before
// it are done. Conformant record lines are written from their text (RecordText), others from the reader's
// Record by DumpFormat. The same output as run_dump's general path, which takes every other case (nullopt).
std::optional<int> dump_streamed(const std::vector<std::string>& paths, bool json, bool skip_bad) {
  std::vector<Scan> scans(paths.size());
  // The first files stay open for the second reading (not opened again; a year of day files is 365), so
  // that many files cannot use up this process's descriptors.
  constexpr std::size_t kKeptOpen = 512;
  on_every_core(paths.size(),
                [&](std::size_t i) { scans[i] = scan_file(paths[i], skip_bad, true, i < kKeptOpen); });
  for (const Scan& sc : scans)
    if (!sc.parted || sc.sum.records == 0) return std::nullopt;
  std::vector<std::size_t> order(paths.size());
  for (std::size_t i = 0; i < order.size(); ++i)
    order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return scans[a].sum.first < scans[b].sum.first; });
  // The file of order[k], open: as the first reading left it, or again.
  const auto open_file = [&](std::size_t k) {
    const Scan& sc = scans[order[k]];
    return sc.fd ? sc.fd : std::make_shared<const Fd>(paths[order[k]]);
  };
  const iaga::Header& h = scans[order.front()].header;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const Scan& sc = scans[order[k]];
    if (sc.header.layout.columns != h.layout.columns || sc.header.elements != h.elements ||
        detail_upper(sc.header.iaga_code()) != detail_upper(h.iaga_code()))
      return std::nullopt;  // the general path says why they cannot be joined
    if (k > 0 && sc.sum.first <= scans[order[k - 1]].sum.last) return std::nullopt;  // an overlap: notes
  }
  const int n = h.layout.columns;
  const DumpFormat f{h, json, max_decimals(h), nullptr, {}};
  bool from_text = n == 4;
  for (int i = 0; i < n; ++i)
    from_text = from_text && h.layout.decimals[static_cast<std::size_t>(i)] == 2;
  RecordText rt;
  rt.json = json;
  for (std::size_t k = 0; k < 4; ++k)
    rt.keys[k] = ",\"" + h.elements[k] + "\":";

  std::string head;
  if (!json) {
    head += "time";
    for (int i = 0; i < n; ++i)
      head += "," + h.elements[static_cast<std::size_t>(i)];
    head += '\n';
  }
  if (!write_out(head) || std::fflush(stdout) != 0) return kFailure;  // then write(2) alone

  std::vector<DumpUnit> units;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const Scan& sc = scans[order[k]];
    const std::size_t rest = sc.size - sc.head.end;
    std::vector<std::size_t> cuts{sc.head.end, sc.size};
    if (rest > kUnitBytes) {
      const std::shared_ptr<const Fd> file = open_file(k);
      const Fd& fd = *file;
      if (fd.fd < 0) return std::nullopt;
      cuts = line_cuts(fd.fd, sc.head.end, sc.size, (rest + kUnitBytes - 1) / kUnitBytes);
    }
    for (std::size_t c = 0; c + 1 < cuts.size(); ++c)
      units.push_back({k, cuts[c], cuts[c + 1], c == 0});
  }
  std::vector<DumpBatch> batches;
  for (std::size_t u = 0, bytes = 0; u < units.size(); ++u) {
    if (bytes == 0) batches.push_back({u, u});
    batches.back().last = u + 1;
    bytes += units[u].end - units[u].begin;
    if (bytes >= kUnitBytes / 4 * 3) bytes = 0;  // a unit of a large file (just under kUnitBytes) alone
  }

  struct Slot {
    TextBuffer text;
    std::size_t batch = SIZE_MAX;            // the batch it holds, ready to write
    std::vector<std::size_t> ends, records;  // of each unit formatted: where its text ends, its records
  };
  // Appends unit u to `text` and its records to `unit_records`: false when the file could not be read as
  // it was at first.
  const auto format_unit = [&](const DumpUnit& u, TextBuffer& text, std::size_t& unit_records,
                               std::string& scratch) {
    const Scan& sc = scans[order[u.file]];
    const std::size_t base = text.size;
    unit_records = 0;
    scratch.clear();
    if (u.first_of_file) {
      f.append(scratch, std::span<const iaga::Record>(&sc.first_record, 1));
      text.append(scratch);
      unit_records = 1;
    }
    const std::shared_ptr<const Fd> file = open_file(u.file);
    const Fd& fd = *file;
    if (fd.fd < 0) return false;
    bool text_ok = from_text;
    std::size_t records = 0;
    if (text_ok) {
      const bool read = for_each_piece(fd.fd, u.begin, u.end, [&](std::string_view lines) {
        if (!text_ok) return;
        char* o = text.room((lines.size() / 64 + 1) * rt.room());
        char* const o0 = o;
        for (std::size_t pos = 0; pos < lines.size();) {
          // The guess that the line ends at column 70 (71 with CR), taken when the 70 characters are a
          // conformant record: RecordText checks each of them, so no line end lies among them.
          if (pos + 71 < lines.size()) {
            const char c70 = lines[pos + 70];
            const std::size_t e = c70 == '\n'                                ? pos + 70
                                  : (c70 == '\r' && lines[pos + 71] == '\n') ? pos + 71
                                                                             : 0;
            if (e != 0) {
              if (char* next = rt.line(lines.substr(pos, 70), o)) {
                o = next;
                ++records;
                pos = e + 1;
                continue;
              }
            }
          }
          const void* nl = std::memchr(lines.data() + pos, '\n', lines.size() - pos);
          const std::size_t e =
              nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - lines.data()) : lines.size();
          std::string_view line = lines.substr(pos, e - pos);
          pos = e + 1;
          if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
          if (char* next = rt.line(line, o)) {
            o = next;
            ++records;
            continue;
          }
          if (line.find_first_not_of(std::string_view(" \t\0", 3)) == std::string_view::npos) continue;
          text_ok = false;  // not a conformant record: this unit from the reader's records
          return;
        }
        text.size += static_cast<std::size_t>(o - o0);
      });
      if (!read) return false;
    }
    if (!text_ok) {
      text.size = base;
      unit_records = 0;
      if (u.first_of_file) {
        text.append(scratch);
        unit_records = 1;
      }
      records = 0;
      iaga::Sink sink;
      sink.on_records = [&](std::span<const iaga::Record> b) {
        scratch.clear();
        f.append(scratch, b);
        text.append(scratch);
        records += b.size();
      };
      iaga::PartParser pp(sc.head, sink);
      if (!for_each_piece(fd.fd, u.begin, u.end, [&pp](std::string_view l) { pp.feed(l); })) return false;
      if (!pp.finish().clean) return false;
    }
    unit_records += records;
    return true;
  };
  const auto format_batch = [&](const DumpBatch& b, Slot& slot, std::string& scratch) {
    slot.text.size = 0;
    slot.ends.clear();
    slot.records.clear();
    // Room for the whole batch at once: growing the buffer would copy (and so touch) its pages; pages
    // reserved and not written cost nothing.
    std::size_t bytes = 0;
    for (std::size_t u = b.first; u < b.last; ++u)
      bytes += units[u].end - units[u].begin + 2 * kPiece;
    slot.text.room((bytes / 64 + 1) * rt.room());
    for (std::size_t u = b.first; u < b.last; ++u) {
      std::size_t records = 0;
      if (!format_unit(units[u], slot.text, records, scratch)) return;  // the units after it are not
      slot.ends.push_back(slot.text.size);
      slot.records.push_back(records);
    }
  };

  // The batches on every core, written in order by this thread: a slot is reused once written.
  const std::size_t workers =
      std::min<std::size_t>({std::max(1u, std::thread::hardware_concurrency()), 8, batches.size()});
  std::vector<Slot> slots(2 * workers);
  std::mutex m;
  std::condition_variable cv;
  std::size_t written = 0;
  bool stop = false;
  std::atomic<std::size_t> next{0};
  const auto work = [&] {
    std::string scratch;
    for (std::size_t b; (b = next.fetch_add(1)) < batches.size();) {
      Slot& slot = slots[b % slots.size()];
      {
        std::unique_lock lock(m);
        cv.wait(lock, [&] { return stop || written + slots.size() > b; });
        if (stop) return;
      }
      format_batch(batches[b], slot, scratch);
      {
        std::lock_guard lock(m);
        slot.batch = b;
      }
      cv.notify_all();
    }
  };
  std::vector<std::jthread> pool;
  try {
    for (std::size_t t = 0; t < workers; ++t)
      pool.emplace_back(work);
  } catch (const std::system_error&) {
    // No more threads: the ones started do the work (none: this one, below).
  }
  int rc = kOk;
  std::size_t file_records = 0;
  for (std::size_t b = 0; b < batches.size() && rc == kOk; ++b) {
    Slot& slot = slots[b % slots.size()];
    if (pool.empty()) {
      std::string scratch;
      format_batch(batches[b], slot, scratch);
      slot.batch = b;
    }
    {
      std::unique_lock lock(m);
      cv.wait(lock, [&] { return slot.batch == b; });
    }
    // Unit by unit, as they were formatted: the text up to a unit that failed, or whose file's records
    // are not as many as at first, is written, then what it was.
    std::size_t good = 0;  // bytes of the slot's text to write
    for (std::size_t u = batches[b].first; u < batches[b].last; ++u) {
      const std::size_t i = u - batches[b].first;
      const bool formatted = i < slot.ends.size();
      if (formatted) file_records = units[u].first_of_file ? slot.records[i] : file_records + slot.records[i];
      const bool last_of_file = u + 1 == units.size() || units[u + 1].first_of_file;
      if (!formatted || (last_of_file && file_records != scans[order[units[u].file]].sum.records)) {
        if (!write_fully(STDOUT_FILENO, {slot.text.data.get(), good})) {
          rc = kFailure;
          break;
        }
        good = 0;
        fmt::print(stderr, "{}: changed while it was read\n", paths[order[units[u].file]]);
        rc = kFailure;
        break;
      }
      good = slot.ends[i];
    }
    if (rc == kOk && !write_fully(STDOUT_FILENO, {slot.text.data.get(), good})) rc = kFailure;
    {
      std::lock_guard lock(m);
      written = b + 1;
      if (rc != kOk) stop = true;
    }
    cv.notify_all();
  }
  pool.clear();
  if (rc != kOk) return rc;
  return std::fflush(stdout) == 0 ? kOk : kFailure;
}

// The files are read on every core, and their records formatted on every core, in slices of at most
// kSlice records, a window of slices at a time, each window written in order: the output of one thread.
int run_dump(const std::vector<std::string>& paths, const std::string& frame, const std::string& format,
             bool skip_bad) {
  if (frame == "native")
    if (const std::optional<int> rc = dump_streamed(paths, format == "json", skip_bad)) return *rc;
  Loaded l = load_on_every_core(paths, skip_bad);
  if (!l.ok) return kBadInput;
  iaga::JoinedParts joined;  // the files' records in place, not copied into one series
  if (auto e = iaga::join_in_time_order(l.files, joined)) {
    fmt::print(stderr, "{}\n", e->to_string());
    return kBadInput;
  }
  for (const std::string& n : joined.notes)
    fmt::print(stderr, "note: {}\n", n);
  if (!joined.first) return kOk;
  const iaga::Header& h = joined.first->header;
  const bool json = format == "json";
  DumpFormat f{h, json, max_decimals(h), nullptr, {}};
  std::string head;
  iaga::XyzConverter conv;
  if (frame == "xyz") {
    if (auto e = iaga::XyzConverter::make(h, joined.first->data_type(), joined.first->path, conv)) {
      fmt::print(stderr, "{}\n", e->to_string());
      return kBadInput;
    }
    f.xyz = &conv;
    f.s_name = conv.scalar() == iaga::Scalar::g ? "G" : "F";
    if (!json) head += fmt::format("time,X,Y,Z,{}\n", f.s_name);
  } else if (!json) {
    head += "time";
    for (int i = 0; i < h.layout.columns; ++i)
      head += "," + h.elements[static_cast<std::size_t>(i)];
    head += '\n';
  }
  if (!write_out(head)) return kFailure;
  constexpr std::size_t kSlice = 16384;  // records: about 1 MB of CSV
  std::vector<std::span<const iaga::Record>> slices;
  for (const auto& part : joined.parts)
    for (std::size_t i = 0; i < part.size(); i += kSlice)
      slices.push_back(part.subspan(i, std::min(kSlice, part.size() - i)));
  constexpr std::size_t kWindow = 16;  // slices formatted at a time
  std::vector<std::string> text(std::min(kWindow, slices.size()));
  for (std::size_t w = 0; w < slices.size(); w += kWindow) {
    const std::size_t n = std::min(kWindow, slices.size() - w);
    on_every_core(n, [&](std::size_t i) {
      text[i].clear();
      f.append(text[i], slices[w + i]);
    });
    for (std::size_t i = 0; i < n; ++i)
      if (!write_out(text[i])) return kFailure;
  }
  return std::fflush(stdout) == 0 ? kOk : kFailure;
}

nlohmann::json number_or_null(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

// What `info` says of one file: its JSON line, or its error; the lines it skipped (--skip-bad).
struct InfoResult {
  std::vector<std::string> skipped;
  std::optional<std::string> error;
  std::string line;           // the JSON object and its newline
  std::exception_ptr thrown;  // from the JSON (text that is not UTF-8), given back in the file's turn
};

InfoResult info_of(const std::string& path, bool skip_bad) {
  InfoResult out;
  Scan scan = scan_file(path, skip_bad, false);  // a large file in parts, on every core
  const iaga::ReadResult& r = scan.result;
  for (const Error& e : r.skipped)
    out.skipped.push_back(e.to_string());
  if (!r) {
    out.error = r.error->to_string();
    return out;
  }
  File f;  // the header and the path; the records are summarised, not kept
  f.path = path;
  f.header = std::move(scan.header);
  const RecordSummary& sum = scan.sum;
  const iaga::Header& h = f.header;
  nlohmann::json j;
  j["file"] = path;
  j["iaga_code"] = h.iaga_code();
  j["station"] = h.field("Station Name");
  j["source"] = h.field("Source of Data");
  j["latitude"] = number_or_null(h.number_field("Geodetic Latitude"));
  j["longitude"] = number_or_null(h.number_field("Geodetic Longitude"));
  j["elevation"] = number_or_null(h.number_field("Elevation"));
  j["reported"] = h.reported();
  j["sensor_orientation"] = h.field("Sensor Orientation");
  j["data_type"] = std::string(iaga::to_string(f.data_type()));
  const double interval =
      sum.smallest_step > 0 ? seconds_from_ns(sum.smallest_step) : h.interval_s().value_or(0.0);
  j["interval_s"] = interval > 0 ? nlohmann::json(interval) : nlohmann::json(nullptr);
  j["first"] = sum.records == 0 ? nlohmann::json(nullptr) : nlohmann::json(format_iso8601(sum.first));
  j["last"] = sum.records == 0 ? nlohmann::json(nullptr) : nlohmann::json(format_iso8601(sum.last));
  j["records"] = sum.records;
  nlohmann::json missing = nlohmann::json::object(), not_recorded = nlohmann::json::object();
  for (int i = 0; i < h.layout.columns; ++i) {
    const auto k = static_cast<std::size_t>(i);
    missing[h.elements[k]] = sum.missing[k];
    not_recorded[h.elements[k]] = sum.not_recorded[k];
  }
  j["missing"] = missing;
  j["not_recorded"] = not_recorded;
  j["decbas_tenth_arcmin"] = number_or_null(h.decbas_tenth_arcmin());
  j["publication_date"] = h.field("Publication Date");
  j["line_ending"] = h.line_ending == iaga::LineEnding::crlf ? "crlf" : "lf";
  if (auto st = h.start_time()) j["start_time"] = format_iso8601(*st);
  if (auto d = h.duration_s()) j["duration_s"] = *d;
  if (!r.skipped.empty()) j["skipped_lines"] = r.skipped.size();
  out.line = json_text(j);
  out.line += '\n';
  return out;
}

// The files are read on every core (a year of day files is 365 independent parses), and what each gives
// is written in the files' order, as one reader would: the same stdout, stderr and exit status.
int run_info(const std::vector<std::string>& paths, bool skip_bad) {
  std::vector<InfoResult> results(paths.size());
  on_every_core(paths.size(), [&](std::size_t i) {
    try {
      results[i] = info_of(paths[i], skip_bad);
    } catch (...) {
      results[i].thrown = std::current_exception();
    }
  });
  int rc = kOk;
  std::string out;
  for (InfoResult& res : results) {
    for (const std::string& e : res.skipped)
      fmt::print(stderr, "skipped {}\n", e);
    if (res.thrown) std::rethrow_exception(res.thrown);
    if (res.error) {
      fmt::print(stderr, "{}\n", *res.error);
      rc = kBadInput;
      continue;
    }
    out += res.line;
    if (!flush(out, false)) return kFailure;
  }
  return flush(out, true) && std::fflush(stdout) == 0 ? rc : kFailure;
}

// The header of a converted series: elements X Y Z and the scalar, the standard layout.
iaga::Header xyz_header(const iaga::Header& in, const iaga::XyzConverter& conv) {
  iaga::Header h = in;
  const std::string scalar =
      conv.scalar() == iaga::Scalar::none ? "NUL" : std::string(iaga::to_string(conv.scalar()));
  h.elements = {"X", "Y", "Z", scalar};
  for (iaga::HeaderLine& l : h.lines)
    if (l.kind == iaga::HeaderLine::Kind::field &&
        (l.label == "Reported" || l.label == "REPORTED" || l.label == "reported"))
      l.text = "XYZ" + scalar;
  // D was relative to DECBAS; once in X Y Z that baseline no longer applies: drop the comment and
  // its continuation lines (comments whose text starts indented, as USGS writes them).
  if (conv.baseline_declination_rad() != 0) {
    std::vector<iaga::HeaderLine> kept;
    bool in_decbas = false;
    for (const iaga::HeaderLine& l : h.lines) {
      const bool comment = l.kind == iaga::HeaderLine::Kind::comment;
      if (comment && l.text.find("DECBAS") != std::string::npos) {
        in_decbas = true;
        continue;
      }
      if (in_decbas && comment && l.text.rfind("     ", 0) == 0) continue;
      in_decbas = false;
      kept.push_back(l);
    }
    h.lines = std::move(kept);
  }
  if (conv.native() != "XYZ")
    h.lines.push_back(
        {iaga::HeaderLine::Kind::comment,
         {},
         fmt::format(" X Y Z computed by moura from {}{}", conv.native(),
                     conv.baseline_declination_rad() != 0 ? ", D taken from its baseline" : "")});
  h.column_line.clear();
  const int d = max_decimals(in);
  h.layout = iaga::RecordLayout{};
  h.layout.decimals = {static_cast<std::uint8_t>(d), static_cast<std::uint8_t>(d),
                       static_cast<std::uint8_t>(d), static_cast<std::uint8_t>(d)};
  h.layout.width = {static_cast<std::uint8_t>(10 + 3), 10, 10, 10};
  return h;
}

int run_convert(const std::vector<std::string>& paths, const std::string& out_path, const std::string& frame,
                const std::string& line_ending, bool skip_bad) {
  Loaded l = load(paths, skip_bad);
  if (!l.ok) return kBadInput;
  iaga::Joined joined;
  if (auto e = iaga::join_in_time_order(l.files, joined)) {
    fmt::print(stderr, "{}\n", e->to_string());
    return kBadInput;
  }
  for (const std::string& n : joined.notes)
    fmt::print(stderr, "note: {}\n", n);
  if (!joined.first) return kBadInput;
  iaga::WriteOptions wo;
  if (line_ending == "lf") wo.line_ending = iaga::LineEnding::lf;
  if (line_ending == "crlf") wo.line_ending = iaga::LineEnding::crlf;
  std::string text;
  if (frame == "xyz") {
    iaga::XyzConverter conv;
    if (auto e = iaga::XyzConverter::make(joined.first->header, joined.first->data_type(), joined.first->path,
                                          conv)) {
      fmt::print(stderr, "{}\n", e->to_string());
      return kBadInput;
    }
    const iaga::Header h = xyz_header(joined.first->header, conv);
    std::vector<iaga::Record> recs;
    recs.reserve(joined.records.size());
    for (const iaga::Record& r : joined.records) {
      const iaga::XyzSample x = conv.convert(r);
      iaga::Record o;
      o.time = x.time;
      o.value = {x.x, x.y, x.z, x.s};
      for (std::size_t k = 0; k < 4; ++k)
        o.gap[k] = std::isfinite(o.value[k]) ? iaga::Gap::present : iaga::Gap::missing;
      if (conv.scalar() == iaga::Scalar::none) o.gap[3] = iaga::Gap::not_recorded;
      recs.push_back(o);
    }
    text = iaga::write_text(h, recs, wo);
  } else {
    text = iaga::write_text(joined.first->header, joined.records, wo);
  }
  if (auto e = write_file_atomically(out_path, text)) {
    fmt::print(stderr, "{}\n", *e);
    return kFailure;
  }
  return kOk;
}

}  // namespace

void add_iaga_commands(CLI::App& app, int& exit_code) {
  CLI::App* iaga = app.add_subcommand("iaga", "IAGA-2002 tools: info, dump, convert");
  iaga->require_subcommand(1);

  struct Options {
    std::vector<std::string> files;
    std::string frame = "native";
    std::string format = "csv";
    std::string out;
    std::string line_ending = "keep";
    bool skip_bad = false;
  };
  auto opt = std::make_shared<Options>();

  CLI::App* info = iaga->add_subcommand("info", "JSON metadata of each file, one object a line");
  info->add_option("files", opt->files, "IAGA-2002 files")->required()->check(CLI::ExistingFile);
  info->add_flag("--skip-bad", opt->skip_bad, "read past bad data lines, naming each one on stderr");
  info->callback([opt, &exit_code] { exit_code = run_info(opt->files, opt->skip_bad); });

  CLI::App* dump = iaga->add_subcommand(
      "dump",
      "one record a line: ISO 8601 time, then the native elements or X,Y,Z,F (G where the file has G); "
      "several files are joined in time order; missing values are empty (CSV) or null (JSON)");
  dump->add_option("files", opt->files, "IAGA-2002 files")->required()->check(CLI::ExistingFile);
  dump->add_option("--frame", opt->frame, "native elements, or X Y Z (north, east, down)")
      ->check(CLI::IsMember({"native", "xyz"}));
  dump->add_option("--format", opt->format, "csv or json (one object a line)")
      ->check(CLI::IsMember({"csv", "json"}));
  dump->add_flag("--skip-bad", opt->skip_bad, "read past bad data lines, naming each one on stderr");
  dump->callback(
      [opt, &exit_code] { exit_code = run_dump(opt->files, opt->frame, opt->format, opt->skip_bad); });

  CLI::App* convert = iaga->add_subcommand("convert", "write IAGA-2002 (files joined in time order)");
  convert->add_option("files", opt->files, "IAGA-2002 files")->required()->check(CLI::ExistingFile);
  convert->add_option("--out", opt->out, "output file")->required();
  convert->add_option("--frame", opt->frame, "keep the native elements, or convert to XYZ")
      ->check(CLI::IsMember({"native", "xyz"}));
  convert->add_option("--line-ending", opt->line_ending, "keep (the first file's), lf or crlf")
      ->check(CLI::IsMember({"keep", "lf", "crlf"}));
  convert->add_flag("--skip-bad", opt->skip_bad, "read past bad data lines, naming each one on stderr");
  convert->callback([opt, &exit_code] {
    exit_code = run_convert(opt->files, opt->out, opt->frame, opt->line_ending, opt->skip_bad);
  });
}

}  // namespace moura::cli
