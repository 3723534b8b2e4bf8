// libFuzzer target: the IAGA-2002 reader on any bytes, then the frame conversion and the writer on
// whatever it accepted. Memory safety and undefined behaviour are what the sanitizers check; the
// invariants below are what the reader promises for any input.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (const bool skip_bad : {false, true}) {
    moura::iaga::Header header;
    std::vector<moura::iaga::Record> records;
    moura::iaga::Sink sink;
    sink.on_header = [&](const moura::iaga::Header& h) { header = h; };
    sink.on_records = [&](std::span<const moura::iaga::Record> b) {
      records.insert(records.end(), b.begin(), b.end());
    };
    const moura::iaga::ReadResult r = moura::iaga::parse_text(text, "fuzz", sink, {.skip_bad = skip_bad});
    if (!r) {
      // A rejected input names a place and a reason, and with skip_bad only whole-file problems remain.
      if (r.error->reason.empty()) std::abort();
      continue;
    }
    for (std::size_t i = 1; i < records.size(); ++i)
      if (records[i].time <= records[i - 1].time) std::abort();  // strictly increasing, always
    for (const auto& rec : records)
      for (std::size_t k = 0; k < 4; ++k)
        if ((rec.gap[k] == moura::iaga::Gap::present) != std::isfinite(rec.value[k]) &&
            rec.gap[k] != moura::iaga::Gap::present)
          std::abort();  // a gap never carries a value
    moura::iaga::XyzConverter conv;
    if (!moura::iaga::XyzConverter::make(header, header.data_type(), "fuzz", conv)) {
      std::vector<moura::iaga::XyzSample> xyz;
      conv.convert(records, xyz);
    }
    const std::string written = moura::iaga::write_text(header, records);
    (void)written;
  }
  return 0;
}
