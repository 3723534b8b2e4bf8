// The INTERMAGNET minute filter: the convolution against USGS's own minutes (docs/architecture.md §7), the
// shipped symmetric coefficients, the 90 % rule and the reduction of faster input.
#include "fusion/minute_filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "intermagnet/iaga2002.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

struct Comparison {
  double max_abs = 0;
  std::size_t compared = 0;
};

// Filters LLO's seconds (U V W) with `coef` and compares with LLO's minutes where both have a value.
Comparison compare_llo(const FilterCoefficients& coef) {
  iaga::File sec, min;
  EXPECT_TRUE(iaga::read_file(test::iaga_data("LLO20200106vsec.sec").string(), sec));
  EXPECT_TRUE(iaga::read_file(test::iaga_data("LLO20200106vmin.min").string(), min));
  MinuteFilter f(3, coef);
  std::vector<MinuteValue> out;
  const auto drain = [&] {
    while (auto m = f.pop())
      out.push_back(*m);
  };
  for (const iaga::Record& r : sec.records) {
    f.push(r.time, std::span<const double>(r.value.data(), 3));
    drain();
  }
  f.finish();
  drain();
  Comparison c;
  for (const MinuteValue& m : out)
    for (const iaga::Record& r : min.records)
      if (r.time == m.time)
        for (std::size_t k = 0; k < 3; ++k)
          if (std::isfinite(m.value[k]) && std::isfinite(r.value[k])) {
            c.max_abs = std::max(c.max_abs, std::abs(m.value[k] - r.value[k]));
            ++c.compared;
          }
  return c;
}

TEST(MinuteFilter, ShippedCoefficientsAreTheIntermagnetTable) {
  const FilterCoefficients c = FilterCoefficients::intermagnet();
  ASSERT_EQ(c.weights.size(), 91u);
  EXPECT_EQ(c.first_offset_s, -45);
  EXPECT_DOUBLE_EQ(c.weights[45], 0.0251958);
  EXPECT_DOUBLE_EQ(c.weights[0], 0.000459);
  for (std::size_t k = 0; k < 45; ++k)
    EXPECT_EQ(c.weights[k], c.weights[90 - k]);
  EXPECT_NEAR(std::accumulate(c.weights.begin(), c.weights.end(), 0.0), 1.0, 1e-5);
}

TEST(MinuteFilter, OffCentrePeriodicWindowReproducesUsgsMinutesOnLlo) {
  MOURA_REQUIRE_SHARED();
  // USGS geomag-algorithms: a periodic 91-tap Gaussian, σ = 15.8734 s, whose peak sits half a second
  // after the minute.
  const Comparison c = compare_llo(FilterCoefficients::gaussian(91, 15.8734, 0.5));
  const Comparison other_side = compare_llo(FilterCoefficients::gaussian(91, 15.8734, -0.5));
  std::printf(
      "LLO 2020-01-06, off-centre window: max |moura - USGS| = %.4f nT over %zu values "
      "(peak half a second early instead: %.4f nT)\n",
      c.max_abs, c.compared, other_side.max_abs);
  EXPECT_GT(c.compared, 3u * 230);    // four hours of minutes, less the edges
  EXPECT_LE(c.max_abs, 0.01 + 1e-9);  // the file's values are rounded to 0.01 nT
  EXPECT_GT(other_side.max_abs, 0.05);
}

TEST(MinuteFilter, SymmetricFilterDiffersFromUsgsByAFewNanotesla) {
  MOURA_REQUIRE_SHARED();
  const Comparison c = compare_llo(FilterCoefficients::intermagnet());
  std::printf("LLO 2020-01-06, shipped symmetric INTERMAGNET filter: max |moura - USGS| = %.3f nT over %zu\n",
              c.max_abs, c.compared);
  EXPECT_GT(c.max_abs, 0.05);
  EXPECT_LT(c.max_abs, 6.0);
}

TEST(MinuteFilter, RenormalisesOverMissingSecondsAndAppliesTheNinetyPercentRule) {
  // A ramp: the symmetric filter returns the value at the minute exactly, whatever is missing
  // symmetrically; with a missing block on one side it shifts, but the weight fraction is exact.
  const auto run = [](auto missing) {
    MinuteFilter f(1);
    for (int s = -200; s <= 200; ++s) {
      const double v = missing(s) ? std::nan("") : 100.0 + 0.5 * s;
      f.push(static_cast<TimeNs>(600 + s) * kNsPerSecond, std::span<const double>(&v, 1));
    }
    f.finish();
    std::optional<MinuteValue> at_600;
    while (auto m = f.pop())
      if (m->time == 600 * kNsPerSecond) at_600 = m;
    return *at_600;
  };
  const MinuteValue full = run([](int) { return false; });
  EXPECT_NEAR(full.value[0], 100.0, 1e-9);
  EXPECT_NEAR(full.weight_present[0], 1.0, 1e-12);
  // Every tenth second missing, symmetric about the minute: still there, still exact.
  const MinuteValue sparse = run([](int s) { return s != 0 && std::abs(s) % 10 == 0; });
  EXPECT_NEAR(sparse.value[0], 100.0, 1e-9);
  EXPECT_GT(sparse.weight_present[0], 0.9);
  // The centre seven seconds missing: 17 % of the weight, so no value.
  const MinuteValue holed = run([](int s) { return std::abs(s) <= 3; });
  EXPECT_LT(holed.weight_present[0], 0.9);
  EXPECT_TRUE(std::isnan(holed.value[0]));
}

TEST(MinuteFilter, TenHertzInputIsReducedToSecondsFirst) {
  MinuteFilter at_1hz(1), at_10hz(1);
  const auto field = [](double t_s) { return 20000 + 30 * std::sin(t_s / 900.0); };
  for (int s = 0; s < 600; ++s) {
    const double v = field(s);
    at_1hz.push(s * kNsPerSecond, std::span<const double>(&v, 1));
    // Ten samples centred on the second (s − 0.45 … s + 0.45): their mean is the second's value
    // to O(1e-6 nT).
    for (int k = 0; k < 10; ++k) {
      const double t = s - 0.45 + 0.1 * k;
      const double w = field(t);
      at_10hz.push(static_cast<TimeNs>(std::llround(t * 1e9)), std::span<const double>(&w, 1));
    }
  }
  at_1hz.finish();
  at_10hz.finish();
  std::size_t n = 0;
  while (auto a = at_1hz.pop()) {
    auto b = at_10hz.pop();
    ASSERT_TRUE(b);
    EXPECT_EQ(a->time, b->time);
    if (std::isfinite(a->value[0])) {
      EXPECT_NEAR(a->value[0], b->value[0], 1e-4);
      ++n;
    }
  }
  EXPECT_GE(n, 8u);
}

TEST(MinuteFilter, OutOfOrderSamplesAreCountedAndIgnored) {
  MinuteFilter f(1);
  const double v = 1;
  f.push(10 * kNsPerSecond, std::span<const double>(&v, 1));
  f.push(11 * kNsPerSecond, std::span<const double>(&v, 1));
  f.push(5 * kNsPerSecond, std::span<const double>(&v, 1));
  EXPECT_EQ(f.out_of_order(), 1u);
}

TEST(MinuteFilter, LongGapsEmitNoEmptyMinutes) {
  MinuteFilter f(1);
  const double v = 7;
  for (int s = 0; s < 300; ++s)
    f.push(s * kNsPerSecond, std::span<const double>(&v, 1));
  for (int s = 86400; s < 86700; ++s)
    f.push(s * kNsPerSecond, std::span<const double>(&v, 1));
  f.finish();
  std::size_t n = 0;
  while (auto m = f.pop()) {
    ++n;
    EXPECT_TRUE(m->time < 400 * kNsPerSecond || m->time > 86300 * kNsPerSecond);
  }
  EXPECT_LE(n, 14u);
}

}  // namespace
}  // namespace moura
