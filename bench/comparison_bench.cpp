// The comparison stages after calibration (issue 4), timed on a 90-day, 1 Hz campaign made by the
// synthetic field: the minute filter over 1 Hz samples (two sensors × 3 axes + 2 temperatures),
// then per minute the aligner, a storm detector per stream, the six offset-drift estimators, the
// clock offset and the rotation. Prints seconds per stage and the peak of held minutes; the
// `moura compare` benchmark itself (with the calibrator and CSV parsing) belongs to that command.
#include <chrono>
#include <cstdio>
#include <vector>

#include "fusion/aligner.hpp"
#include "fusion/clock_offset.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/offset_drift.hpp"
#include "fusion/rotation.hpp"
#include "fusion/storm_detector.hpp"
#include "fusion/synthetic_field.hpp"

int main(int argc, char** argv) {
  using namespace moura;
  using clock = std::chrono::steady_clock;
  const int days = argc > 1 ? std::atoi(argv[1]) : 90;
  const TimeNs start = 1'370'000'000 * kNsPerSecond;
  SyntheticFieldOptions fo;
  fo.storms.push_back({.onset = start + 20 * kNsPerDay, .delta_h_min_nt = -150});
  SyntheticField field(fo);

  MinuteFilter filter(8);
  struct Ref {
    double x, y, z;
  };
  MinuteAligner<MinuteValue, Ref> aligner(12 * 3600 * kNsPerSecond);
  StormDetector storms_moura({.source = "MOURA"}), storms_ref({.source = "SPT"});
  std::vector<OffsetDriftEstimator> drift;
  for (const char* axis : {"X1", "Y1", "Z1", "X2", "Y2", "Z2"})
    drift.emplace_back(AxisOffsetModel{axis, 0.9, -0.004, 25.9, 1000, 18.1, 0});
  ClockOffsetEstimator clock_offset;
  RotationEstimator rotation;

  double t_generate = 0, t_filter = 0, t_minutes = 0;
  std::size_t samples = 0, minutes = 0, max_held = 0;
  const std::size_t chunk = 3600;
  for (std::size_t c = 0; c < static_cast<std::size_t>(days) * 24; ++c) {
    auto t0 = clock::now();
    const auto b = field.generate(start + static_cast<TimeNs>(c * chunk) * kNsPerSecond, kNsPerSecond, chunk);
    auto t1 = clock::now();
    t_generate += std::chrono::duration<double>(t1 - t0).count();
    std::vector<MinuteValue> out;
    for (const FieldSample& s : b) {
      const double temp = 5 + 4 * std::sin(static_cast<double>(s.time % kNsPerDay) * 7.27e-14);
      const std::array<double, 8> v{-s.x, -s.y, s.z, s.x, s.y, s.z, temp, temp};
      filter.push(s.time, v);
      while (auto m = filter.pop())
        out.push_back(std::move(*m));
      ++samples;
    }
    auto t2 = clock::now();
    t_filter += std::chrono::duration<double>(t2 - t1).count();
    for (MinuteValue& m : out) {
      const TimeNs t = m.time;
      aligner.push_reference(t, Ref{-m.value[0], -m.value[1], m.value[2]});  // the reference: same field
      aligner.push_moura(t, std::move(m));
      while (auto a = aligner.pop()) {
        ++minutes;
        if (!a->reference) continue;
        const MinuteValue& mv = a->moura;
        const Ref& r = *a->reference;
        storms_moura.push(a->minute, mv.value[3], mv.value[4], mv.value[5]);
        storms_ref.push(a->minute, r.x, r.y, r.z);
        const double proj[6] = {-r.x, -r.y, r.z, r.x, r.y, r.z};
        for (std::size_t i = 0; i < 6; ++i)
          drift[i].push(a->minute, mv.value[6 + i / 3], mv.value[i] - proj[i]);
        clock_offset.push(a->minute, mv.value[3], r.x);
        rotation.push_field({mv.value[3], mv.value[4], mv.value[5]}, {r.x, r.y, r.z});
        rotation.push_gravity({0, 0, 1});
      }
      max_held = std::max(max_held, aligner.held());
    }
    t_minutes += std::chrono::duration<double>(clock::now() - t2).count();
  }
  auto t3 = clock::now();
  for (auto& d : drift)
    (void)d.result();
  const auto rot = rotation.result();
  const auto off = clock_offset.result();
  const double t_results = std::chrono::duration<double>(clock::now() - t3).count();
  std::printf("%d days, %zu samples at 1 Hz, %zu minutes\n", days, samples, minutes);
  std::printf("synthetic field        %7.3f s (not a stage)\n", t_generate);
  std::printf("minute filter (8 ch)   %7.3f s  %6.1f ns/sample\n", t_filter, 1e9 * t_filter / samples);
  std::printf(
      "per-minute stages      %7.3f s  %6.1f us/minute (aligner, 2 storm detectors, 6 offset drifts, "
      "clock offset, rotation)\n",
      t_minutes, 1e6 * t_minutes / minutes);
  std::printf("results                %7.3f s\n", t_results);
  std::printf("aligner held at most %zu minutes; clock offset %.2f s, rotation %s\n", max_held, off.offset_s,
              rot.valid ? "valid" : rot.reason.c_str());
  return 0;
}
