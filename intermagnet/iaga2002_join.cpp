// Joining IAGA-2002 files of one observatory into one series in time order.
#include <algorithm>
#include <limits>

#include <fmt/format.h>

#include "intermagnet/iaga2002.hpp"
#include "intermagnet/iaga2002_text.hpp"

namespace moura::iaga {

using detail::to_upper;

namespace {

// The files by their first record (stable: files without records last, in the given order).
std::vector<const File*> in_time_order(const std::vector<File>& files) {
  std::vector<const File*> order;
  for (const File& f : files)
    order.push_back(&f);
  std::stable_sort(order.begin(), order.end(), [](const File* a, const File* b) {
    const TimeNs ta = a->records.empty() ? std::numeric_limits<TimeNs>::max() : a->records.front().time;
    const TimeNs tb = b->records.empty() ? std::numeric_limits<TimeNs>::max() : b->records.front().time;
    return ta < tb;
  });
  return order;
}

// Can f be joined to the series that `first` starts?
std::optional<Error> joinable(const File& f, const File& first) {
  const Header& h = f.header;
  const Header& h0 = first.header;
  if (h.layout.columns != h0.layout.columns || h.elements != h0.elements)
    return Error{f.path, 0, 0, "Reported",
                 fmt::format("elements {} differ from {}'s {}; files can only be joined when they match",
                             h.reported(), first.path, h0.reported())};
  if (to_upper(h.iaga_code()) != to_upper(h0.iaga_code()))
    return Error{
        f.path, 0, 0, "IAGA Code",
        fmt::format("observatory {} differs from {}'s {}", h.iaga_code(), first.path, h0.iaga_code())};
  return std::nullopt;
}

std::string overlap_note(const File& f, std::size_t dropped) {
  return fmt::format("{}: {} records overlap the files before it and were passed over", f.path, dropped);
}

}  // namespace

std::optional<Error> join_in_time_order(const std::vector<File>& files, Joined& out) {
  const std::vector<const File*> order = in_time_order(files);
  out = Joined{};
  if (order.empty()) return std::nullopt;
  out.first = order.front();
  std::size_t total = 0;
  for (const File* f : order)
    total += f->records.size();
  out.records.reserve(total);
  for (const File* f : order) {
    if (auto e = joinable(*f, *out.first)) return e;
    std::size_t dropped = 0;
    for (const Record& r : f->records) {
      if (!out.records.empty() && r.time <= out.records.back().time) {
        ++dropped;
        continue;
      }
      out.records.push_back(r);
    }
    if (dropped > 0) out.notes.push_back(overlap_note(*f, dropped));
  }
  return std::nullopt;
}

std::optional<Error> join_in_time_order(const std::vector<File>& files, JoinedParts& out) {
  const std::vector<const File*> order = in_time_order(files);
  out = JoinedParts{};
  if (order.empty()) return std::nullopt;
  out.first = order.front();
  bool have_last = false;
  TimeNs last = 0;  // the time of the last record taken
  for (const File* f : order) {
    if (auto e = joinable(*f, *out.first)) return e;
    // The records at or before the last one taken: a prefix, the file being in increasing time.
    std::size_t dropped = 0;
    if (have_last)
      while (dropped < f->records.size() && f->records[dropped].time <= last)
        ++dropped;
    const std::span<const Record> taken(f->records.data() + dropped, f->records.size() - dropped);
    if (!taken.empty()) {
      out.parts.push_back(taken);
      have_last = true;
      last = taken.back().time;
    }
    if (dropped > 0) out.notes.push_back(overlap_note(*f, dropped));
  }
  return std::nullopt;
}

}  // namespace moura::iaga
