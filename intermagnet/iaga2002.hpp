// IAGA-2002: the exchange format of INTERMAGNET minute and second data (INTERMAGNET technical
// manual, IAGA-2002 appendix). A streaming reader that tolerates what real files do when it is
// unambiguous, and rejects, with file:line:column, what is not; and a writer whose records are
// 70 characters with the `|` bars, so that a conformant file read and written again is identical.
// One header for the format; the code is in iaga2002_reader.cpp, iaga2002_header.cpp (Header and File
// accessors), iaga2002_writer.cpp and iaga2002_join.cpp.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.hpp"
#include "core/time.hpp"

namespace moura::iaga {

enum class DataType { unknown, variation, provisional, quasi_definitive, definitive };
std::string_view to_string(DataType type);

enum class LineEnding { lf, crlf };

// Why a value is absent. IAGA-2002 writes 99999.00 for a missing value and 88888.00 for an
// element that was not recorded; files written "to the corresponding accuracy" carry 99999.90 and
// 88888.80. The exact sentinel is kept so that a file is written back as it was read.
enum class Gap : std::uint8_t {
  present = 0,
  missing,             // 99999.00
  not_recorded,        // 88888.00
  missing_tenths,      // 99999.90
  not_recorded_tenths  // 88888.80
};

// One line of the header block, in file order: a `Label  value |` field or a ` # ...` comment.
struct HeaderLine {
  enum class Kind { field, comment } kind = Kind::field;
  std::string label;  // fields: the label as written (trimmed); comments: empty
  std::string text;   // fields: the value (trimmed); comments: the text after '#' (right-trimmed)
};

// How the data records of a file are laid out, learnt from its first record (so that files with
// other column widths, such as Kyoto's ASY/SYM indices, are also written back as they were read).
struct RecordLayout {
  std::array<std::uint8_t, 4> width{13, 10, 10, 10};  // characters of each value after the DOY
  std::array<std::uint8_t, 4> decimals{2, 2, 2, 2};
  std::uint8_t columns = 4;
};

struct Header {
  std::vector<HeaderLine> lines;
  std::string column_line;                // the `DATE  TIME  DOY ...` line as read (no line end)
  std::array<std::string, 4> columns{};   // column names as written, e.g. "ESKX"
  std::array<std::string, 4> elements{};  // element names, upper case: "X", "D", "NUL", "SYM-H"
  RecordLayout layout;
  LineEnding line_ending = LineEnding::lf;
  bool final_newline = true;

  // Values of the standard fields (empty when absent or blank); labels match in any case.
  std::string field(std::string_view label) const;
  std::string iaga_code() const { return field("IAGA Code"); }
  std::optional<double> number_field(std::string_view label) const;
  // DECBAS comment: baseline declination in tenths of arc minutes (D of variation data is relative to it).
  std::optional<double> decbas_tenth_arcmin() const;
  // `# K9-limit  750` comment (INTERMAGNET practice): the observatory's K9 lower limit (nT).
  std::optional<double> k9_limit_nt() const;
  // `#Start Time` and `#Duration-in-seconds` comments, when present.
  std::optional<TimeNs> start_time() const;
  std::optional<double> duration_s() const;
  DataType data_type() const;                // from `Data Type` (variation, provisional, ...)
  std::optional<double> interval_s() const;  // from `Data Interval Type` (or the duration comment)
  std::string reported() const;              // the four elements joined, e.g. "XYZF", "UVWNUL"
};

struct Record {
  TimeNs time = 0;
  std::array<double, 4> value{};  // NaN where absent
  std::array<Gap, 4> gap{};
};

struct File {
  std::string path;
  Header header;
  std::vector<Record> records;
  // Interval from the records (smallest step), else from the header; 0 when unknown.
  double interval_s() const;
  DataType data_type() const;  // the header's, else the file name's letter (v, p, q, d)
};

struct ReadOptions {
  bool skip_bad = false;  // read past bad data lines; each one is reported in `skipped`
};

struct ReadResult {
  std::optional<Error> error;  // set when the file could not be read as IAGA-2002
  std::vector<Error> skipped;  // bad lines passed over (only with skip_bad)
  bool final_newline = true;   // known only at the end of a stream (the Header given to a sink says true)
  explicit operator bool() const { return !error.has_value(); }
};

// What a file's records come to, gathered as they pass, none of them kept (`moura iaga info`): their
// number, first and last time, smallest step, and the gaps of each element.
struct RecordSummary {
  std::size_t records = 0;
  TimeNs first = 0, last = 0;
  TimeNs smallest_step = 0;  // the smallest positive step between consecutive records (File::interval_s)
  std::array<std::size_t, 4> missing{}, not_recorded{};

  // The next record, after those summed so far.
  void add(TimeNs time, const std::array<Gap, 4>& gap) {
    if (records == 0) {
      first = time;
    } else {
      const TimeNs d = time - last;
      if (d > 0 && (smallest_step == 0 || d < smallest_step)) smallest_step = d;
    }
    last = time;
    ++records;
    for (std::size_t k = 0; k < 4; ++k) {
      if (gap[k] == Gap::present) continue;
      ++missing[k];
      if (gap[k] == Gap::not_recorded || gap[k] == Gap::not_recorded_tenths) ++not_recorded[k];
    }
  }
  void add(std::span<const Record> batch) {
    for (const Record& r : batch)
      add(r.time, r.gap);
  }
  // The summary of these records followed by b's (a later part of the same series).
  void merge(const RecordSummary& b) {
    if (b.records == 0) return;
    if (records == 0) {
      *this = b;
      return;
    }
    for (const TimeNs d : {b.first - last, b.smallest_step})
      if (d > 0 && (smallest_step == 0 || d < smallest_step)) smallest_step = d;
    last = b.last;
    records += b.records;
    for (std::size_t k = 0; k < 4; ++k) {
      missing[k] += b.missing[k];
      not_recorded[k] += b.not_recorded[k];
    }
  }
  bool operator==(const RecordSummary&) const = default;
};

// Streaming reader: constant memory in the file's length. `on_header` is called once the column
// line is reached; `on_records` with consecutive batches of records in file order. With `summary` set the
// records are summed into it instead, and `on_records` is not called: the conformant ones (70 characters,
// each value "%10.2f") are then never made into Records, their values never converted (only their gaps
// found), which is what `moura iaga info` needs and at about half the cost. The messages are the same.
struct Sink {
  std::function<void(const Header&)> on_header;
  std::function<void(std::span<const Record>)> on_records;
  RecordSummary* summary = nullptr;
};
ReadResult read_stream(const std::string& path, const Sink& sink, const ReadOptions& options = {});

// Parses text already in memory (`name` is used in messages).
ReadResult parse_text(std::string_view text, const std::string& name, const Sink& sink,
                      const ReadOptions& options = {});

// Whole-file convenience.
ReadResult read_file(const std::string& path, File& out, const ReadOptions& options = {});

// Reading one text in parts, one core each (a year in one file). parse_head reads the header block and the
// first data record as parse_text would, and gives them to `sink`; parse_part then reads any later run of
// whole lines (the text after the head, cut anywhere after a line end) on its own, from the state the head
// left. A part is clean when parse_text would have taken each of its lines without a message given the
// records before them, which the caller completes by checking that each part's first record comes after the
// last record before it (the head's, or the previous part's). Anything else (an error, a line --skip-bad
// would pass over, a header line, a head without a record) is unclean, with no message: the caller then reads
// the text with parse_text, which says what it is. Clean parts in order give the sinks the same records as
// parse_text, and the same Header (final_newline aside: the text's last character says it).
namespace detail {
struct HeadState;
}
struct TextHead {
  bool clean = false;
  std::size_t end = 0;    // where the lines after the first record start
  TimeNs first_time = 0;  // the first record's
  std::shared_ptr<const detail::HeadState> state;
};
TextHead parse_head(std::string_view text, const std::string& name, const Sink& sink,
                    const ReadOptions& options = {});

struct PartResult {
  bool clean = false;
  std::size_t records = 0;
  TimeNs first = 0, last = 0;  // of its records, when it has any
};
// A part is given in pieces of whole lines, in order: each piece ends with a line end, but the part's last
// piece may end with an unfinished line (the text's last). Its Sink's calls come from the thread that feeds
// it.
class PartParser {
 public:
  PartParser(const TextHead& head, const Sink& sink);
  ~PartParser();
  PartParser(const PartParser&) = delete;
  PartParser& operator=(const PartParser&) = delete;
  void feed(std::string_view lines);
  PartResult finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Which IAGA-2002 gap sentinel the value is, or Gap::present. Inline: the reader calls it per value.
inline Gap classify_sentinel(double v) {
  if (v < 88888.0) return Gap::present;  // the common case first
  if (v == 99999.0) return Gap::missing;
  if (v == 88888.0) return Gap::not_recorded;
  if (v == 99999.9) return Gap::missing_tenths;
  if (v == 88888.8) return Gap::not_recorded_tenths;
  return Gap::present;
}

// The value written for a gap.
inline double sentinel_value(Gap gap) {
  switch (gap) {
    case Gap::missing:
      return 99999.0;
    case Gap::not_recorded:
      return 88888.0;
    case Gap::missing_tenths:
      return 99999.9;
    case Gap::not_recorded_tenths:
      return 88888.8;
    case Gap::present:
      break;
  }
  return 99999.0;
}

struct WriteOptions {
  std::optional<LineEnding> line_ending;  // default: the header's
  std::optional<bool> final_newline;      // default: the header's
};

// Writes a whole file. Header fields are ` Label(23) Value(45)|`, comments ` #Text(67)|`.
std::string write_text(const Header& header, std::span<const Record> records,
                       const WriteOptions& options = {});
// Appends records only (no header) to `out`, as `write_text` lays them out.
void append_records(std::string& out, const Header& header, std::span<const Record> records,
                    std::string_view line_end);

// The standard column line for a header's IAGA code and elements.
std::string standard_column_line(std::string_view iaga_code, const std::array<std::string, 4>& elements,
                                 int element_count);

}  // namespace moura::iaga

namespace moura::iaga {

// Several files of one observatory (days, say) as one series in time order. The files are ordered
// by their first record; a record at or before the last one taken (an overlap) is passed over and
// counted in `notes`. Files whose elements differ cannot be joined: an Error names the file.
struct Joined {
  const File* first = nullptr;  // the file whose header describes the series
  std::vector<Record> records;
  std::vector<std::string> notes;
};
std::optional<Error> join_in_time_order(const std::vector<File>& files, Joined& out);

// The same series without a copy, for files whose records are in strictly increasing time (as the reader
// gives them): the part of each file that is taken, a suffix of its records, in order. Joined's `records`
// are these parts concatenated, and its notes and errors the same.
struct JoinedParts {
  const File* first = nullptr;
  std::vector<std::span<const Record>> parts;
  std::vector<std::string> notes;
};
std::optional<Error> join_in_time_order(const std::vector<File>& files, JoinedParts& out);

}  // namespace moura::iaga
