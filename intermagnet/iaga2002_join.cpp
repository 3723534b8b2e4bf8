// Joining IAGA-2002 files of one observatory into one series in time order.
#include <algorithm>
#include <limits>

#include <fmt/format.h>

#include "intermagnet/iaga2002.hpp"
#include "intermagnet/iaga2002_text.hpp"

namespace moura::iaga {

using detail::to_upper;

std::optional<Error> join_in_time_order(const std::vector<File>& files, Joined& out) {
  std::vector<const File*> order;
  for (const File& f : files)
    order.push_back(&f);
  std::stable_sort(order.begin(), order.end(), [](const File* a, const File* b) {
    const TimeNs ta = a->records.empty() ? std::numeric_limits<TimeNs>::max() : a->records.front().time;
    const TimeNs tb = b->records.empty() ? std::numeric_limits<TimeNs>::max() : b->records.front().time;
    return ta < tb;
  });
  out = Joined{};
  if (order.empty()) return std::nullopt;
  out.first = order.front();
  const Header& h0 = out.first->header;
  std::size_t total = 0;
  for (const File* f : order)
    total += f->records.size();
  out.records.reserve(total);
  for (const File* f : order) {
    const Header& h = f->header;
    if (h.layout.columns != h0.layout.columns || h.elements != h0.elements)
      return Error{f->path, 0, 0, "Reported",
                   fmt::format("elements {} differ from {}'s {}; files can only be joined when they match",
                               h.reported(), out.first->path, h0.reported())};
    if (to_upper(h.iaga_code()) != to_upper(h0.iaga_code()))
      return Error{
          f->path, 0, 0, "IAGA Code",
          fmt::format("observatory {} differs from {}'s {}", h.iaga_code(), out.first->path, h0.iaga_code())};
    std::size_t dropped = 0;
    for (const Record& r : f->records) {
      if (!out.records.empty() && r.time <= out.records.back().time) {
        ++dropped;
        continue;
      }
      out.records.push_back(r);
    }
    if (dropped > 0)
      out.notes.push_back(
          fmt::format("{}: {} records overlap the files before it and were passed over", f->path, dropped));
  }
  return std::nullopt;
}

}  // namespace moura::iaga
