// The reference observatory from IAGA-2002 one-minute day files in a folder, as `moura fetch` writes them
// (<code>YYYYMMDD<t>min.min, t the publication state v, p, q or d; any case), for `moura reprocess`: the
// minutes a day at a time, taken as the live service's client takes a GIN response (intermagnet::
// iaga_minutes), with the store's data type. A day with several files: the best publication state.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "service/store_rows.hpp"

namespace moura {

class ReferenceFiles {
 public:
  // nullptr with `error` when `dir` is not a folder.
  static std::unique_ptr<ReferenceFiles> open(const std::string& dir, const std::string& observatory,
                                              std::string& error);

  struct Day {
    std::string file;                   // the file read ("" when the day has none)
    std::vector<ReferenceRow> minutes;  // of that day, in time order
  };
  // The minutes of `day` (days since the epoch). False with `error` (file, line, field, reason) when
  // its file is not good IAGA-2002 of the observatory; a day without a file is true with no file.
  bool read_day(std::int64_t day, Day& out, std::string& error) const;
  std::size_t files() const { return by_day_.size(); }

 private:
  std::string dir_, observatory_;
  std::map<std::int64_t, std::string> by_day_;  // the best file of each day
};

}  // namespace moura
