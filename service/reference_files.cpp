#include "service/reference_files.hpp"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "intermagnet/reference_client.hpp"
#include "service/reference_sync.hpp"
#include "service/store.hpp"

namespace moura {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  for (char& c : s)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The rank of a file name's publication letter (higher is better), as the store's data_type_rank.
int letter_rank(char t) {
  switch (t) {
    case 'd':
      return data_type_rank("definitive");
    case 'q':
      return data_type_rank("quasi-definitive");
    case 'p':
      return data_type_rank("provisional");
    default:
      return data_type_rank("variation");
  }
}

}  // namespace

std::unique_ptr<ReferenceFiles> ReferenceFiles::open(const std::string& dir, const std::string& observatory,
                                                     std::string& error) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    error = fmt::format("{}: not a folder (the reference's IAGA-2002 day files)", dir);
    return nullptr;
  }
  std::unique_ptr<ReferenceFiles> r(new ReferenceFiles);
  r->dir_ = dir;
  r->observatory_ = observatory;
  const std::string code = lower(observatory);
  std::map<std::int64_t, int> rank;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const std::string n = lower(name);
    // <code>YYYYMMDD<t>min.min
    if (n.size() != code.size() + 16 || n.rfind(code, 0) != 0 || !n.ends_with("min.min")) continue;
    const std::string date = n.substr(code.size(), 8);
    if (!std::all_of(date.begin(), date.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
      continue;
    const auto t =
        parse_iso8601(date.substr(0, 4) + "-" + date.substr(4, 2) + "-" + date.substr(6, 2) + "T00:00:00Z");
    if (!t) continue;
    const std::int64_t day = floor_div(*t, kNsPerDay);
    const int k = letter_rank(n[code.size() + 8]);
    if (auto it = rank.find(day);
        it != rank.end() && (it->second > k || (it->second == k && name > r->by_day_[day])))
      continue;
    rank[day] = k;
    r->by_day_[day] = name;
  }
  return r;
}

bool ReferenceFiles::read_day(std::int64_t day, Day& out, std::string& error) const {
  out = Day{};
  const auto it = by_day_.find(day);
  if (it == by_day_.end()) return true;
  out.file = (fs::path(dir_) / it->second).string();
  std::ifstream in(out.file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in) {
    error = fmt::format("{}: cannot be read", out.file);
    return false;
  }
  std::vector<intermagnet::ReferenceMinute> minutes;
  iaga::Provenance provenance;
  if (!intermagnet::iaga_minutes(text.str(), out.file, observatory_, minutes, provenance, error))
    return false;
  const std::string type = data_type_name(provenance.data_type);
  const TimeNs begin = day * kNsPerDay, end = begin + kNsPerDay;
  for (const intermagnet::ReferenceMinute& m : minutes)
    if (m.time >= begin && m.time < end)
      out.minutes.push_back({observatory_, m.time, m.x, m.y, m.z, m.f, type});
  std::stable_sort(out.minutes.begin(), out.minutes.end(),
                   [](const ReferenceRow& a, const ReferenceRow& b) { return a.time < b.time; });
  return true;
}

}  // namespace moura
