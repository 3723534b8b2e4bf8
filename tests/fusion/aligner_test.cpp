// The minute join: late, out-of-order reference minutes, the horizon, time order of the output and
// bounded memory.
#include "fusion/aligner.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

namespace moura {
namespace {

using Aligner = MinuteAligner<double, double>;
constexpr TimeNs kMin = kNsPerMinute;
constexpr TimeNs kHour = 60 * kMin;

std::vector<Aligner::Output> drain(Aligner& a) {
  std::vector<Aligner::Output> out;
  while (auto o = a.pop())
    out.push_back(*o);
  return out;
}

TEST(Aligner, HoldsMouraMinutesUntilTheirReferenceArrives) {
  Aligner a(6 * kHour);
  for (int m = 0; m < 10; ++m)
    a.push_moura(m * kMin, m);
  EXPECT_TRUE(drain(a).empty());  // nothing to join yet, and the horizon is far
  // The reference arrives an hour later, newest first.
  for (int m = 9; m >= 0; --m)
    a.push_reference(m * kMin + 2 * kNsPerSecond, 100.0 + m);  // stamped a little off the minute
  const auto out = drain(a);
  ASSERT_EQ(out.size(), 10u);
  for (int m = 0; m < 10; ++m) {
    EXPECT_EQ(out[static_cast<std::size_t>(m)].minute, m * kMin);
    ASSERT_TRUE(out[static_cast<std::size_t>(m)].reference);
    EXPECT_EQ(*out[static_cast<std::size_t>(m)].reference, 100.0 + m);
  }
  EXPECT_EQ(a.counts().matched, 10u);
}

TEST(Aligner, ReleasesUnmatchedMinutesOnceTheHorizonHasPassed) {
  Aligner a(2 * kHour);
  for (int m = 0; m <= 180; ++m)
    a.push_moura(m * kMin, m);
  const auto out = drain(a);
  // Minutes older than 2 h before the newest (180) went out without a reference.
  ASSERT_EQ(out.size(), 60u);
  EXPECT_FALSE(out.front().reference);
  EXPECT_EQ(out.back().minute, 59 * kMin);
  EXPECT_EQ(a.held(), 121u);
  // A reference for a released minute is late: counted, dropped.
  a.push_reference(10 * kMin, 1);
  EXPECT_EQ(a.counts().late_reference, 1u);
}

TEST(Aligner, OutputStaysInTimeOrderWhenLaterMinutesMatchFirst) {
  Aligner a(3 * kHour);
  for (int m = 0; m < 5; ++m)
    a.push_moura(m * kMin, m);
  a.push_reference(3 * kMin, 3);  // matches, but 0..2 are still waiting
  EXPECT_TRUE(drain(a).empty());
  for (int m : {1, 0, 2})
    a.push_reference(m * kMin, m);
  const auto out = drain(a);
  ASSERT_EQ(out.size(), 4u);
  for (std::size_t i = 1; i < out.size(); ++i)
    EXPECT_LT(out[i - 1].minute, out[i].minute);
}

TEST(Aligner, ReferenceAheadOfMouraWaitsForIt) {
  Aligner a(kHour);
  a.push_moura(0, 0);
  a.push_reference(5 * kMin, 55);
  a.push_moura(5 * kMin, 5);
  a.advance_to(3 * kHour);  // the service's clock: the horizon has passed for everything
  const auto out = drain(a);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FALSE(out[0].reference);
  ASSERT_TRUE(out[1].reference);
  EXPECT_EQ(*out[1].reference, 55);
}

TEST(Aligner, MemoryIsBoundedByTheHorizonOverAMonthWithRandomLateness) {
  // A month of minutes; each reference minute arrives between 0 and 10 hours late, in random
  // order, and 1 % never arrive. With a 12 h horizon every arrived one is matched, and what is held
  // never exceeds the horizon's minutes.
  const TimeNs horizon = 12 * kHour;
  Aligner a(horizon);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> late(0, 10 * 3600);
  std::bernoulli_distribution lost(0.01);
  std::vector<std::pair<TimeNs, int>> pending;  // (arrival time, minute)
  const int minutes = 30 * 1440;
  std::size_t max_held = 0, max_ref = 0, never = 0, out = 0;
  for (int m = 0; m < minutes; ++m) {
    const TimeNs now = m * kMin;
    if (lost(rng))
      ++never;
    else
      pending.emplace_back(now + static_cast<TimeNs>(late(rng) * kNsPerSecond), m);
    std::sort(pending.begin(), pending.end());
    std::size_t k = 0;
    for (; k < pending.size() && pending[k].first <= now; ++k)
      a.push_reference(pending[k].second * kMin, pending[k].second);
    pending.erase(pending.begin(), pending.begin() + static_cast<std::ptrdiff_t>(k));
    a.push_moura(now, m);
    max_held = std::max(max_held, a.held());
    max_ref = std::max(max_ref, a.held_reference());
    out += drain(a).size();
  }
  a.finish();
  out += drain(a).size();
  EXPECT_EQ(out, static_cast<std::size_t>(minutes));
  EXPECT_LE(max_held, static_cast<std::size_t>(horizon / kMin) + 1);
  EXPECT_LE(max_ref, static_cast<std::size_t>(2 * horizon / kMin) + 1);
  // Unmatched: the lost ones, and the last 10 h whose reference had not arrived at the end.
  EXPECT_GE(a.counts().unmatched, never);
  EXPECT_EQ(a.counts().late_reference, 0u);
  std::printf(
      "a month, 0-10 h late reference: %zu matched, %zu unmatched (%zu lost), held at most %zu MOURA and %zu "
      "reference minutes\n",
      a.counts().matched, a.counts().unmatched, never, max_held, max_ref);
}

TEST(Aligner, ReferenceBeforeAnyMouraMinuteIsBounded) {
  Aligner a(kHour);
  for (int m = 0; m < 10000; ++m)
    a.push_reference(m * kMin, m);
  EXPECT_LE(a.held_reference(), 122u);
  a.push_moura(9999 * kMin, 1);
  const auto out = drain(a);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(*out[0].reference, 9999);
}

TEST(Aligner, DuplicatesAndDisorderAreCounted) {
  Aligner a(kHour);
  a.push_moura(5 * kMin, 1);
  a.push_moura(5 * kMin, 2);
  a.push_moura(4 * kMin, 3);
  a.push_reference(5 * kMin, 1);
  a.push_reference(5 * kMin, 1);
  EXPECT_EQ(a.counts().duplicate, 1u);
  EXPECT_EQ(a.counts().out_of_order, 1u);
  EXPECT_EQ(a.counts().matched, 1u);
  EXPECT_EQ(a.counts().late_reference, 1u);  // the second copy: its minute had gone out
}

}  // namespace
}  // namespace moura
