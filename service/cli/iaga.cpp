// `moura iaga info | dump | convert`: the IAGA-2002 tools.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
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

// The files are read on every core, and their records formatted on every core, in slices of at most
// kSlice records, a window of slices at a time, each window written in order: the output of one thread.
int run_dump(const std::vector<std::string>& paths, const std::string& frame, const std::string& format,
             bool skip_bad) {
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

// What `info` says of a file's records, gathered as they stream by: nothing is kept of them, so that a
// file costs its parse alone (a year as one file or as 365 day files alike).
struct RecordSummary {
  std::size_t records = 0;
  TimeNs first = 0, last = 0;
  TimeNs smallest_step = 0;  // the smallest positive step between consecutive records (File::interval_s)
  std::array<std::size_t, 4> missing{}, not_recorded{};

  void add(std::span<const iaga::Record> batch) {
    for (const iaga::Record& rec : batch) {
      if (records == 0) {
        first = rec.time;
      } else {
        const TimeNs d = rec.time - last;
        if (d > 0 && (smallest_step == 0 || d < smallest_step)) smallest_step = d;
      }
      last = rec.time;
      ++records;
      for (std::size_t k = 0; k < 4; ++k) {
        if (rec.gap[k] == iaga::Gap::present) continue;
        ++missing[k];
        if (rec.gap[k] == iaga::Gap::not_recorded || rec.gap[k] == iaga::Gap::not_recorded_tenths)
          ++not_recorded[k];
      }
    }
  }
};

// What `info` says of one file: its JSON line, or its error; the lines it skipped (--skip-bad).
struct InfoResult {
  std::vector<std::string> skipped;
  std::optional<std::string> error;
  std::string line;           // the JSON object and its newline
  std::exception_ptr thrown;  // from the JSON (text that is not UTF-8), given back in the file's turn
};

InfoResult info_of(const std::string& path, bool skip_bad) {
  InfoResult out;
  File f;  // the header and the path; the records are summarised, not kept
  f.path = path;
  RecordSummary sum;
  iaga::Sink sink;
  sink.on_header = [&f](const iaga::Header& h) { f.header = h; };
  sink.on_records = [&sum](std::span<const iaga::Record> b) { sum.add(b); };
  const iaga::ReadResult r = iaga::read_stream(path, sink, {.skip_bad = skip_bad});
  for (const Error& e : r.skipped)
    out.skipped.push_back(e.to_string());
  if (!r) {
    out.error = r.error->to_string();
    return out;
  }
  f.header.final_newline = r.final_newline;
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
