// The clock offset from the cross-correlation of first differences: injected offsets of a few
// seconds on the Halloween storm day at one-minute resolution (ESK, 29 Oct 2003), and at one-second
// resolution on LLO's seconds.
#include "fusion/clock_offset.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fusion/minute_filter.hpp"
#include "fusion/synthetic_field.hpp"
#include "intermagnet/iaga2002.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

std::vector<iaga::Record> read(const char* name) {
  iaga::File f;
  EXPECT_TRUE(iaga::read_file(test::iaga_data(name).string(), f));
  return f.records;
}

// Catmull-Rom interpolation of a regular series (step `step_s`) at fractional index u.
double interpolate(const std::vector<double>& v, double u) {
  const auto n = static_cast<std::ptrdiff_t>(v.size());
  const auto i = static_cast<std::ptrdiff_t>(std::floor(u));
  const double f = u - static_cast<double>(i);
  const auto at = [&](std::ptrdiff_t k) {
    return v[static_cast<std::size_t>(std::clamp<std::ptrdiff_t>(k, 0, n - 1))];
  };
  const double p0 = at(i - 1), p1 = at(i), p2 = at(i + 1), p3 = at(i + 2);
  return p1 + 0.5 * f * (p2 - p0 + f * (2 * p0 - 5 * p1 + 4 * p2 - p3 + f * (3 * (p1 - p2) + p3 - p0)));
}

// MOURA's clock ahead by offset_s: it stamps t the field of t − offset_s. Noise of 0.2 nT.
ClockOffsetResult estimate(const std::vector<double>& ref, TimeNs start, TimeNs step, double offset_s,
                           const ClockOffsetOptions& o, std::uint64_t seed = 3) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, 0.2);
  ClockOffsetEstimator e(o);
  const double step_s = static_cast<double>(step) / kNsPerSecond;
  for (std::size_t k = 0; k < ref.size(); ++k) {
    const double moura = interpolate(ref, static_cast<double>(k) - offset_s / step_s) + noise(rng);
    e.push(start + static_cast<TimeNs>(k) * step, moura, ref[k]);
  }
  return e.result();
}

TEST(ClockOffset, FindsSecondsOnADisturbedDayFromMinuteData) {
  MOURA_REQUIRE_SHARED();
  const auto records = read("esk20031029dmin.min");
  std::vector<double> x;
  for (const iaga::Record& r : records)
    x.push_back(r.value[0]);
  double worst_phase = 0, worst_parabolic = 0;
  for (double injected : {-7.0, -4.5, -2.0, 0.0, 1.5, 3.0, 5.0, 8.0}) {
    ClockOffsetOptions o;
    o.step = kNsPerMinute;
    const ClockOffsetResult p = estimate(x, records.front().time, kNsPerMinute, injected, o);
    o.interpolation = PeakInterpolation::parabolic;
    const ClockOffsetResult q = estimate(x, records.front().time, kNsPerMinute, injected, o);
    ASSERT_TRUE(p.valid) << p.reason;
    ASSERT_TRUE(q.valid) << q.reason;
    std::printf(
        "ESK 2003-10-29 X, 1-min: injected %+5.1f s -> phase %+6.2f s, parabolic %+6.2f s (peak r %.3f)\n",
        injected, p.offset_s, q.offset_s, p.peak_correlation);
    worst_phase = std::max(worst_phase, std::abs(p.offset_s - injected));
    worst_parabolic = std::max(worst_parabolic, std::abs(q.offset_s - injected));
  }
  std::printf("ESK 1-min: worst error phase %.2f s, parabolic %.2f s\n", worst_phase, worst_parabolic);
  EXPECT_LT(worst_phase, 1.0);
  EXPECT_GT(worst_parabolic, 2.0);  // why it is not the default
}

TEST(ClockOffset, FindsFractionsOfASecondFromSecondData) {
  MOURA_REQUIRE_SHARED();
  const auto records = read("LLO20200106vsec.sec");
  std::vector<double> u;
  for (const iaga::Record& r : records)
    u.push_back(r.value[0]);
  double worst = 0;
  for (double injected : {-3.0, -1.25, 0.4, 2.0, 4.7}) {
    ClockOffsetOptions o;
    o.step = kNsPerSecond;
    const ClockOffsetResult r = estimate(u, records.front().time, kNsPerSecond, injected, o);
    ASSERT_TRUE(r.valid) << r.reason;
    std::printf("LLO 2020-01-06 U, 1-s: injected %+5.2f s -> %+6.3f s (peak r %.3f)\n", injected, r.offset_s,
                r.peak_correlation);
    worst = std::max(worst, std::abs(r.offset_s - injected));
  }
  EXPECT_LT(worst, 0.3);
}

TEST(ClockOffset, ThroughTheMinuteFilterOnAQuietDay) {
  // The realistic path: MOURA's seconds stamped `injected` late, both filtered to minutes, the
  // minutes correlated. LLO's 4 hours are quiet; say what that gives.
  MOURA_REQUIRE_SHARED();
  const auto records = read("LLO20200106vsec.sec");
  std::vector<double> u;
  for (const iaga::Record& r : records)
    u.push_back(r.value[0]);
  for (double injected : {-4.0, 3.0}) {
    MinuteFilter fm(1), fr(1);
    for (std::size_t k = 0; k < u.size(); ++k) {
      const double m = interpolate(u, static_cast<double>(k) - injected);
      fm.push(records[k].time, std::span<const double>(&m, 1));
      fr.push(records[k].time, std::span<const double>(&u[k], 1));
    }
    fm.finish();
    fr.finish();
    ClockOffsetEstimator e(ClockOffsetOptions{});
    while (auto a = fm.pop()) {
      auto b = fr.pop();
      e.push(a->time, a->value[0], b->value[0]);
    }
    const ClockOffsetResult r = e.result();
    std::printf("LLO through the minute filter: injected %+4.1f s -> %s %+6.2f s (peak r %.3f, %zu pairs)\n",
                injected, r.valid ? "valid" : r.reason.c_str(), r.offset_s, r.peak_correlation, r.n);
    ASSERT_TRUE(r.valid);
    EXPECT_LT(std::abs(r.offset_s - injected), 1.0);
  }
}

TEST(ClockOffset, IdenticalSeriesGiveZero) {
  // A truncated correlation's spectrum has negative side lobes: their phase (π) must not be read
  // as a delay (a bug the benchmark found: −10 s on identical series).
  SyntheticField f(SyntheticFieldOptions{});
  ClockOffsetEstimator e(ClockOffsetOptions{});
  for (const FieldSample& s : f.generate(0, kNsPerMinute, 3 * 1440))
    e.push(s.time, s.x, s.x);
  const ClockOffsetResult r = e.result();
  ASSERT_TRUE(r.valid) << r.reason;
  EXPECT_NEAR(r.offset_s, 0.0, 1e-6);
}

TEST(ClockOffset, UnrelatedSeriesGiveNoPeak) {
  std::mt19937_64 rng(9);
  std::normal_distribution<double> n;
  ClockOffsetEstimator e(ClockOffsetOptions{});
  double a = 0, b = 0;
  for (int k = 0; k < 1440; ++k) {
    a += n(rng), b += n(rng);
    e.push(k * kNsPerMinute, a, b);
  }
  EXPECT_FALSE(e.result().valid);
}

TEST(ClockOffset, GapsAreSkippedNotBridged) {
  ClockOffsetEstimator e(ClockOffsetOptions{});
  for (int k = 0; k < 100; ++k)
    e.push(k * kNsPerMinute, k % 10 == 0 ? std::nan("") : std::sin(k * 0.7), std::sin(k * 0.7));
  // 100 samples, 10 gaps, each removing two differences.
  EXPECT_EQ(e.result().n, 99u - 19u);
}

}  // namespace
}  // namespace moura
