// Storm flags from H: the Halloween 2003 storm at Eskdalemuir, simulated quiet weeks (nothing
// flagged) and simulated storms (flagged with the right class, onset, minimum and commencement),
// spikes and gaps, and the agreement of two streams.
#include "fusion/storm_detector.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fusion/minute_filter.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/synthetic_field.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

std::vector<StormEvent> run(StormDetector& d, const std::vector<FieldSample>& field) {
  std::vector<StormEvent> out;
  for (const FieldSample& s : field) {
    d.push(s.time, s.x, s.y, s.z);
    while (auto e = d.pop())
      out.push_back(*e);
  }
  if (d.open_event()) out.push_back(*d.open_event());
  return out;
}

std::vector<FieldSample> halloween() {
  std::vector<iaga::File> files(3);
  const char* names[] = {"esk20031029dmin.min", "esk20031030dmin.min", "esk20031031dmin.min"};
  for (int i = 0; i < 3; ++i)
    EXPECT_TRUE(iaga::read_file(test::iaga_data(names[i]).string(), files[static_cast<std::size_t>(i)]));
  iaga::Joined joined;
  EXPECT_FALSE(iaga::join_in_time_order(files, joined));
  iaga::XyzConverter conv;
  EXPECT_FALSE(iaga::XyzConverter::make(joined.first->header, joined.first->data_type(), "esk", conv));
  std::vector<FieldSample> field;
  for (const iaga::Record& r : joined.records) {
    const iaga::XyzSample x = conv.convert(r);
    field.push_back({x.time, x.x, x.y, x.z});
  }
  return field;
}

TEST(StormDetector, FlagsTheHalloween2003StormAtEskdalemuir) {
  MOURA_REQUIRE_SHARED();
  StormDetector d({.source = "ESK"});
  const std::vector<StormEvent> events = run(d, halloween());
  for (const StormEvent& e : events)
    std::printf(
        "ESK: onset %s, minimum %s, dH %.0f nT (Dst-equivalent %.0f; 1-min %.0f nT at %s), %s, end %s, SC %s "
        "%.1f nT; latitude %.1f deg, scale %.2f\n",
        format_iso8601(e.onset).c_str(), format_iso8601(e.minimum_time).c_str(), e.delta_h_nt,
        e.delta_h_scaled_nt, e.delta_h_min_1min_nt, format_iso8601(e.delta_h_min_1min_time).c_str(),
        std::string(to_string(e.storm_class)).c_str(), e.end ? format_iso8601(*e.end).c_str() : "open",
        e.sudden_commencement ? format_iso8601(e.sudden_commencement->time).c_str() : "none",
        e.sudden_commencement ? e.sudden_commencement->amplitude_nt : 0.0, d.latitude_deg(),
        d.latitude_scale());
  ASSERT_FALSE(events.empty());
  // The great storm: Dst −383 nT; ESK (dipole latitude ≈ 54°) saw far more in H.
  const auto worst =
      std::min_element(events.begin(), events.end(),
                       [](const StormEvent& a, const StormEvent& b) { return a.delta_h_nt < b.delta_h_nt; });
  EXPECT_EQ(worst->storm_class, StormClass::extreme);
  // The commencement of 29 October, 06:11 UT: the first event starts with it. At ESK it is a rise of
  // only ≈ 7 nT before the electrojet drops H by 1000 nT, below the 15 nT an SC needs here; if one
  // is reported for the first event it must be that one.
  const TimeNs sc = *parse_iso8601("2003-10-29T06:11:00Z");
  EXPECT_GE(events.front().onset, sc - 10 * kNsPerMinute);
  EXPECT_LE(events.front().onset, sc + 30 * kNsPerMinute);
  if (events.front().sudden_commencement) {
    EXPECT_LE(std::llabs(events.front().sudden_commencement->time - sc), 10 * kNsPerMinute);
  }
  // Three days, the two Dst minima (−353 nT on 30 Oct ≈ 01 UT, −383 nT on 30 Oct ≈ 23 UT) inside
  // flagged events.
  for (const char* dst_min : {"2003-10-30T01:00:00Z", "2003-10-30T23:00:00Z"}) {
    const TimeNs t = *parse_iso8601(dst_min);
    EXPECT_TRUE(std::any_of(events.begin(), events.end(), [&](const StormEvent& e) {
      return e.onset <= t && (!e.end || *e.end >= t);
    })) << dst_min;
  }
  EXPECT_LE(events.size(), 4u);
}

constexpr TimeNs kDay = kNsPerDay;
const TimeNs kStart = *parse_iso8601("2013-06-20T00:00:00Z");

std::vector<FieldSample> simulate(std::uint64_t seed, int days, std::vector<SyntheticStorm> storms = {}) {
  SyntheticFieldOptions o;
  o.seed = seed;
  o.storms = std::move(storms);
  SyntheticField f(o);
  return f.generate(kStart, kNsPerMinute, static_cast<std::size_t>(days) * 1440);
}

TEST(StormDetector, FlagsNothingOnSimulatedQuietWeeks) {
  // Sq of 30 nT in X, day-to-day changes of 15 %, a 12 h random walk of ≈ 2.4 nT, noise 0.3 nT.
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    StormDetector d({.source = "SIM"});
    const auto events = run(d, simulate(seed, 7));
    EXPECT_TRUE(events.empty()) << "seed " << seed << ": " << events.size() << " events, first at "
                                << (events.empty() ? "" : format_iso8601(events[0].onset));
  }
}

TEST(StormDetector, FlagsSimulatedStormsWithClassOnsetMinimumAndCommencement) {
  struct Case {
    double delta_h;
    StormClass expected;
  };
  // Latitude scaling off, so that the simulated ΔH is the Dst-equivalent one.
  for (const Case c :
       {Case{-45, StormClass::weak}, Case{-80, StormClass::moderate}, Case{-150, StormClass::intense},
        Case{-280, StormClass::severe}, Case{-500, StormClass::extreme}}) {
    const TimeNs onset = kStart + 3 * kDay + 9 * 3600 * kNsPerSecond + 17 * kNsPerMinute;
    const SyntheticStorm storm{.onset = onset,
                               .sc_amplitude_nt = 25,
                               .main_phase_h = 6,
                               .delta_h_min_nt = c.delta_h,
                               .recovery_h = 10};
    StormDetector d({.source = "SIM", .latitude_scaling = false});
    const auto events = run(d, simulate(7, 7, {storm}));
    ASSERT_EQ(events.size(), 1u) << c.delta_h;
    const StormEvent& e = events[0];
    std::printf(
        "simulated %.0f nT: flagged %.1f nT %s, onset %+.0f min, minimum %+.0f min, SC %s %.1f nT, "
        "end %s\n",
        c.delta_h, e.delta_h_nt, std::string(to_string(e.storm_class)).c_str(),
        static_cast<double>(e.onset - onset) / kNsPerMinute,
        static_cast<double>(e.minimum_time - (onset + 6 * 3600 * kNsPerSecond)) / kNsPerMinute,
        e.sudden_commencement ? "yes" : "no",
        e.sudden_commencement ? e.sudden_commencement->amplitude_nt : 0.0,
        e.end ? format_iso8601(*e.end).c_str() : "open");
    EXPECT_EQ(e.storm_class, c.expected) << c.delta_h;
    EXPECT_NEAR(e.delta_h_nt, c.delta_h, 8 + 0.05 * std::abs(c.delta_h));
    EXPECT_LE(std::llabs(e.minimum_time - (onset + 6 * 3600 * kNsPerSecond)), 90 * kNsPerMinute);
    ASSERT_TRUE(e.sudden_commencement) << c.delta_h;
    EXPECT_LE(std::llabs(e.sudden_commencement->time - onset), 3 * kNsPerMinute);
    EXPECT_NEAR(e.sudden_commencement->amplitude_nt, 25, 6);
    EXPECT_EQ(e.onset, e.sudden_commencement->time);
    ASSERT_TRUE(e.end);
    EXPECT_GT(*e.end, e.minimum_time);
  }
}

// A commencement larger than the quiet level (its own samples are disturbed), noise-free: as the
// reference observatory's minutes show it (a step between two minutes) and as the instrument's
// minutes do (one-second samples through the INTERMAGNET filter, which spreads the step over
// about three minutes). Both must be found, at the step, with the whole step as amplitude.
TEST(StormDetector, FindsALargeCommencementWithItsWholeAmplitude) {
  SyntheticFieldConfig c;
  c.storm = true;
  c.storm_onset = kStart + 2 * kDay + 6 * 3600 * kNsPerSecond;
  c.storm_commencement_nt = 40;  // above StormDetectorOptions::quiet_nt (25)
  const TimeNs end = kStart + 4 * kDay;
  std::vector<FieldSample> minutes, filtered;
  for (TimeNs t = kStart; t < end; t += kNsPerMinute) {
    const Vector3 b = synthetic_field(c, t);
    minutes.push_back({t, b[0], b[1], b[2]});
  }
  MinuteFilter filter(3);
  for (TimeNs t = kStart; t < end; t += kNsPerSecond) {
    const Vector3 b = synthetic_field(c, t);
    filter.push(t, b);
    while (auto m = filter.pop())
      filtered.push_back({m->time, m->value[0], m->value[1], m->value[2]});
  }
  for (const auto& [name, field] : {std::pair{"minutes", &minutes}, std::pair{"filtered", &filtered}}) {
    StormDetector d({.source = "SIM"});
    const auto events = run(d, *field);
    ASSERT_EQ(events.size(), 1u) << name;
    const StormEvent& e = events[0];
    ASSERT_TRUE(e.sudden_commencement) << name;
    std::printf("%s: SC %+.1f min from the step, %.2f nT\n", name,
                static_cast<double>(e.sudden_commencement->time - c.storm_onset) / kNsPerMinute,
                e.sudden_commencement->amplitude_nt);
    EXPECT_LE(std::llabs(e.sudden_commencement->time - c.storm_onset), kNsPerMinute) << name;
    // The step less its decay (e-folding 2 h) and the Sq change over the minutes of the rise.
    EXPECT_NEAR(e.sudden_commencement->amplitude_nt, 40, 1.5) << name;
    EXPECT_EQ(e.onset, e.sudden_commencement->time) << name;
  }
}

TEST(StormDetector, LatitudeScalingTurnsStationDeltaHIntoDstEquivalent) {
  // The simulated station: X 27000, Z 35000 nT, so tan I = 1.30 and the dipole latitude is 33°.
  const TimeNs onset = kStart + 3 * kDay + 2 * 3600 * kNsPerSecond;
  const auto field = simulate(3, 6, {{.onset = onset, .sc_amplitude_nt = 0, .delta_h_min_nt = -90}});
  StormDetector scaled({.source = "SIM"}), plain({.source = "SIM", .latitude_scaling = false});
  const auto a = run(scaled, field), b = run(plain, field);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_NEAR(scaled.latitude_deg(), std::atan(0.5 * 35000 / 27004.6) * 180 / M_PI, 0.5);
  // delta_h_nt is what the station saw, with or without the scaling; delta_h_scaled_nt the Dst-equivalent
  // one the class is decided from.
  EXPECT_NEAR(a[0].delta_h_scaled_nt / b[0].delta_h_scaled_nt,
              1 / std::cos(scaled.latitude_deg() * M_PI / 180), 0.02);
  EXPECT_NEAR(a[0].delta_h_scaled_nt, a[0].delta_h_nt * scaled.latitude_scale(), 1e-9);
  EXPECT_NEAR(a[0].delta_h_nt, b[0].delta_h_nt,
              2.0);  // the baselines differ a little (learning stops at the flag)
  EXPECT_EQ(b[0].delta_h_scaled_nt, b[0].delta_h_nt);
  EXPECT_NEAR(a[0].delta_h_nt, -90, 8 + 0.05 * 90);
  EXPECT_EQ(b[0].storm_class, StormClass::moderate);  // −90 at the station …
  EXPECT_EQ(a[0].storm_class, StormClass::intense);   // … is ≈ −107 of Dst
  EXPECT_FALSE(a[0].sudden_commencement);             // a gradual storm has none
}

TEST(StormDetector, SpikesAndGapsDoNotMakeStorms) {
  auto field = simulate(11, 5);
  // Spikes of −800 nT, single and double, every three hours; a 40-minute gap and a 5-hour gap.
  for (std::size_t k = 200; k < field.size(); k += 180) {
    field[k].x -= 800;
    if (k % 360 == 20) field[k + 1].x -= 800;
  }
  std::vector<FieldSample> gappy;
  for (const FieldSample& s : field) {
    const double day = static_cast<double>(s.time - kStart) / kDay;
    if ((day > 2.2 && day < 2.2 + 40.0 / 1440) || (day > 3.5 && day < 3.5 + 5.0 / 24)) continue;
    gappy.push_back(s);
  }
  StormDetector d({.source = "SIM"});
  EXPECT_TRUE(run(d, gappy).empty());
  EXPECT_GE(d.gaps(), 1u);
  // And a storm inside the same mess is still found.
  auto storm = simulate(11, 5, {{.onset = kStart + 3 * kDay, .delta_h_min_nt = -120}});
  for (std::size_t k = 200; k < storm.size(); k += 180)
    storm[k].x += 900;
  StormDetector d2({.source = "SIM", .latitude_scaling = false});
  const auto events = run(d2, storm);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].storm_class, StormClass::intense);
}

TEST(StormDetector, ASubstormBayIsNotAStorm) {
  // A negative bay of −150 nT for 50 minutes (an electrojet): the hourly mean dips below −30 nT but
  // comes back within the two hours a storm needs.
  auto field = simulate(13, 5);
  for (FieldSample& s : field) {
    const double min = static_cast<double>(s.time - (kStart + 3 * kDay)) / kNsPerMinute;
    if (min >= 0 && min < 50) s.x -= 150 * std::sin(std::numbers::pi * min / 50);
  }
  StormDetector d({.source = "SIM", .latitude_scaling = false});
  EXPECT_TRUE(run(d, field).empty());
}

// The baseline's expectile (docs/activity.md): a field depressed by 10 nT every other day (a ring current
// too weak for a storm, within quiet_nt, so every sample teaches the baseline). At 0.5 the baseline
// learns the middle (−5 nT: a depressed day would read −5 nT); at 0.8 the quiet days' top (the expectile
// of {0, −10} at 0.8 is −2 nT: −8 nT). With the 2-day level and 3-day curve lagging the alternation, the
// last depressed day reads −3.6 nT at 0.5 and −6.4 nT at 0.8 (seed 21).
TEST(StormDetector, AnUpperExpectileBaselineKeepsTheQuietDaysLevel) {
  auto field = simulate(21, 14);
  for (FieldSample& s : field)
    if ((s.time - kStart) / kDay % 2 == 1) s.x -= 10;
  const auto last_depressed_day_mean = [&](double expectile) {
    StormDetector d({.source = "SIM", .latitude_scaling = false, .baseline_expectile = expectile});
    double sum = 0;
    int n = 0;
    for (const FieldSample& s : field) {
      d.push(s.time, s.x, s.y, s.z);
      if (s.time >= kStart + 13 * kDay + 2 * kNsPerMinute) sum += d.last_delta_h_nt(), ++n;
    }
    EXPECT_TRUE(d.pop() == std::nullopt && !d.open_event());
    return sum / n;
  };
  const double mean_05 = last_depressed_day_mean(0.5), mean_08 = last_depressed_day_mean(0.8);
  EXPECT_GT(mean_05, -5.0) << "the mean baseline";
  EXPECT_LT(mean_08, -5.5) << "the upper expectile";
  EXPECT_LT(mean_08, mean_05 - 2.0);
  EXPECT_GT(mean_08, -10.5);
}

TEST(StormDetector, AgreementPairsTheSameStormInTwoStreams) {
  const TimeNs onset = kStart + 3 * kDay;
  const auto a_field = simulate(21, 7, {{.onset = onset, .delta_h_min_nt = -150}});
  // The second stream: another noise, the storm 10 % weaker, and a second, weak storm of its own.
  const auto b_field =
      simulate(22, 7,
               {{.onset = onset, .delta_h_min_nt = -135},
                {.onset = onset + 2 * kDay + 6 * 3600 * kNsPerSecond, .delta_h_min_nt = -45}});
  StormDetector da({.source = "A", .latitude_scaling = false}),
      db({.source = "B", .latitude_scaling = false});
  const auto a = run(da, a_field), b = run(db, b_field);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 2u);
  const StormAgreement g = agree(a, b);
  ASSERT_EQ(g.matched.size(), 1u);
  EXPECT_EQ(g.matched[0].a, 0u);
  EXPECT_EQ(g.matched[0].b, 0u);
  EXPECT_NEAR(g.matched[0].delta_h_ratio, 0.9, 0.08);
  EXPECT_LE(std::abs(g.matched[0].onset_difference_s), 600);
  EXPECT_EQ(g.only_b, std::vector<std::size_t>{1});
  EXPECT_NEAR(g.score, 2.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(agree({}, {}).score, 1.0);
}

}  // namespace
}  // namespace moura
