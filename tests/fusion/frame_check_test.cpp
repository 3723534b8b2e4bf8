// Transmission errors injected by the simulator are found, per axis; clean frames are not suppressed.
#include "fusion/frame_check.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <vector>

#include "fusion/calibrated_sample.hpp"
#include "fusion/calibrator.hpp"
#include "fusion/instrument_fixture.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"

namespace moura {
namespace {

struct Detection {
  std::array<std::uint64_t, kAxisCount> injected{}, found{}, false_suppressed{}, clean{};
  double rate(const std::array<std::uint64_t, kAxisCount>& a,
              const std::array<std::uint64_t, kAxisCount>& b) const {
    std::uint64_t x = 0, y = 0;
    for (int i = 0; i < kAxisCount; ++i) {
      x += a[static_cast<std::size_t>(i)];
      y += b[static_cast<std::size_t>(i)];
    }
    return y ? static_cast<double>(x) / static_cast<double>(y) : 0;
  }
};

Detection run(const SimulatorConfig& sim, int frames, FrameCheckStats* stats = nullptr) {
  const InstrumentConfig qm = test::paper_instrument();
  Simulator simulator(qm, sim);
  FrameChecker checker(qm);
  Detection d;
  for (int k = 0; k < frames; ++k) {
    const TimeNs t = sim.start + k * kNsPerSecond;
    const SimulatedFrame f = simulator.next(t, synthetic_field(sim.field, t));
    const FrameVerdict v = checker.push(f.frame);
    for (int i = 0; i < kAxisCount; ++i) {
      const bool injected = (f.corrupted >> i) & 1u;
      const bool flagged = ((v.suppressed | v.saturated) >> i) & 1u;
      const auto ii = static_cast<std::size_t>(i);
      if (injected) {
        ++d.injected[ii];
        if (flagged) ++d.found[ii];
      } else {
        ++d.clean[ii];
        if (flagged) ++d.false_suppressed[ii];
      }
    }
  }
  if (stats) *stats = checker.stats();
  return d;
}

SimulatorConfig base() {
  SimulatorConfig s;
  s.temperature.amplitude_c = 10;
  return s;
}

TEST(FrameCheck, Table13RatesAreFoundAndCounted) {
  FrameCheckStats stats;
  const Detection d = run(base(), 86400, &stats);  // one day at 1 Hz, Table 13's rates
  const double detection = d.rate(d.found, d.injected), false_rate = d.rate(d.false_suppressed, d.clean);
  std::uint64_t injected = 0, found = 0, false_count = 0, clean = 0;
  for (int i = 0; i < kAxisCount; ++i) {
    injected += d.injected[static_cast<std::size_t>(i)];
    found += d.found[static_cast<std::size_t>(i)];
    false_count += d.false_suppressed[static_cast<std::size_t>(i)];
    clean += d.clean[static_cast<std::size_t>(i)];
  }
  std::printf(
      "Table 13 rates, 1 day at 1 Hz: %llu of %llu injected errors found (%.4f), %llu of %llu clean "
      "axis-frames suppressed\n",
      static_cast<unsigned long long>(found), static_cast<unsigned long long>(injected), detection,
      static_cast<unsigned long long>(false_count), static_cast<unsigned long long>(clean));
  EXPECT_GT(detection, 0.995);
  EXPECT_LT(false_rate, 1e-4);
  for (std::size_t c = 0; c < static_cast<std::size_t>(kChannelCount); ++c)  // clean: never screened
    EXPECT_EQ(stats.channel_spikes[c], 0u) << kChannelNames[c];
  // The Table 13-like counts come out near the rates that were put in (0.20, 0, 0.35, 0, 4.2, 4.2 %).
  const double expected[kAxisCount] = {0.0020, 0.0, 0.0035, 0.0, 0.042, 0.042};
  for (int i = 0; i < kAxisCount; ++i) {
    const double found =
        static_cast<double>(
            stats.transmission_errors(i) +
            stats.axis[static_cast<std::size_t>(i)][static_cast<std::size_t>(AxisReason::saturated)]) /
        static_cast<double>(stats.frames);
    EXPECT_NEAR(found, expected[i], 0.1 * expected[i] + 2e-4) << kAxisNames[static_cast<std::size_t>(i)];
  }
}

TEST(FrameCheck, HighErrorRatesAreStillFound) {
  SimulatorConfig s = base();
  s.axis_error_rate.fill(0.10);
  const Detection d = run(s, 20000);
  const double detection = d.rate(d.found, d.injected), false_rate = d.rate(d.false_suppressed, d.clean);
  std::printf("10 %% on every axis: detection %.4f, false suppression %.6f\n", detection, false_rate);
  EXPECT_GT(detection, 0.99);
  EXPECT_LT(false_rate, 1e-3);
}

TEST(FrameCheck, CleanFramesThroughAStormAndCoilSwitchingAreNotSuppressed) {
  SimulatorConfig s = base();
  s.axis_error_rate.fill(0);
  s.field.storm = true;
  s.field.storm_onset = s.start + 3600 * kNsPerSecond;
  s.field.storm_commencement_nt = 60;
  s.field.main_field_nt = {62000, 0, 20000};  // X near the coil threshold: the coils switch with Sq
  const Detection d = run(s, 43200);
  std::uint64_t fs = 0;
  for (auto v : d.false_suppressed)
    fs += v;
  EXPECT_LE(fs, 5u);
}

RawFrame plain(std::uint32_t seq, TimeNs t) {
  RawFrame f;
  f.seq = seq;
  f.time = t;
  f.vreg = 5;
  f.set.fill(1000);
  f.reset.fill(-1000);
  return f;
}

TEST(FrameCheck, RepeatsAndTimeGoingBackAreDroppedGapsCounted) {
  FrameChecker c(test::paper_instrument());
  EXPECT_EQ(c.push(plain(10, 100)).drop, FrameDrop::none);
  EXPECT_EQ(c.push(plain(10, 100)).drop, FrameDrop::repeat);
  EXPECT_EQ(c.push(plain(11, 90)).drop, FrameDrop::time_backwards);
  const FrameVerdict v = c.push(plain(14, 200));
  EXPECT_EQ(v.drop, FrameDrop::none);
  EXPECT_TRUE(v.flags & sample_flag::kSequenceGap);
  EXPECT_EQ(c.push(plain(0xFFFFFFFFu, 300)).drop, FrameDrop::none);        // a restart: a gap of unknown size
  EXPECT_EQ(c.push(plain(0, 400)).flags & sample_flag::kSequenceGap, 0u);  // the counter wraps
  EXPECT_EQ(c.stats().repeat, 1u);
  EXPECT_EQ(c.stats().time_backwards, 1u);
  EXPECT_EQ(c.stats().gaps, 2u);
  EXPECT_EQ(c.stats().frames_missing, 3u);  // 11 arrived, with a bad time, and was dropped: 11 12 13
}

TEST(FrameCheck, OutOfRangeAndSaturatedAxesAreSuppressedAlone) {
  FrameChecker c(test::paper_instrument());
  RawFrame f = plain(1, 1);
  f.set[1] = 40000;     // beyond a 16-bit ADC
  f.reset[4] = -32100;  // at the rail
  const FrameVerdict v = c.push(f);
  EXPECT_EQ(v.suppressed, 1u << 1);
  EXPECT_EQ(v.saturated, 1u << 4);
  EXPECT_EQ(v.reason[1], AxisReason::adc_range);
  EXPECT_TRUE(v.flags & sample_flag::suppressed(1));
  EXPECT_TRUE(v.flags & sample_flag::saturated(4));
}

TEST(FrameCheck, ARealStepIsAcceptedAfterAFewFrames) {
  FrameChecker c(test::paper_instrument());
  std::uint32_t seq = 0;
  for (int k = 0; k < 20; ++k, ++seq)
    c.push(plain(seq, (seq + 1) * kNsPerSecond));
  int suppressed = 0;
  for (int k = 0; k < 20; ++k, ++seq) {
    RawFrame f = plain(seq, (seq + 1) * kNsPerSecond);
    f.set[0] += 200;  // +400 counts of SET − RESET on X1 ≈ 440 nT, lasting; common mode +100
    f.reset[0] -= 0;
    if (c.push(f).suppressed & 1u) ++suppressed;
  }
  EXPECT_EQ(suppressed, 2);  // reseed_frames − 1: the third consistent frame re-seeds the window
}

// The other channels (TMP1, TMP2, VREG, the accelerometer): one bad reading in a clean day at 1 Hz.
// Each frame goes through the checker twice: as simulated (clean) and with the reading damaged; the
// damaged frame must be screened alone, replaced by its recent median, and leave the axes and the
// projections p_i (what the minute filter averages) as the clean frame has them.
struct ChannelRun {
  int screened_at_spike = 0;           // frames at the spike with the channel's bit set
  int screened_elsewhere = 0;          // any channel's bit on any other frame
  std::uint32_t axes_suppressed = 0;   // at the spike
  double max_projection_error_nt = 0;  // |p_i(repaired damaged frame) − p_i(clean frame)| at the spike
  double replacement_error = 0;        // |replacement − clean reading| of the damaged component
  FrameCheckStats stats;
  std::uint32_t flags = 0;
};

// `damage` spoils the frame's reading, `read` gives that reading back.
ChannelRun run_with_spike(Channel channel, const std::function<void(RawFrame&)>& damage,
                          const std::function<double(const RawFrame&)>& read) {
  const InstrumentConfig qm = test::paper_instrument();
  SimulatorConfig sim = base();
  sim.axis_error_rate.fill(0);
  Simulator simulator(qm, sim);
  FrameChecker checker(qm);
  const Calibrator calibrator(qm);
  constexpr int kFrames = 3600, kSpike = 1800;
  ChannelRun r;
  for (int k = 0; k < kFrames; ++k) {
    const TimeNs t = sim.start + k * kNsPerSecond;
    RawFrame f = simulator.next(t, synthetic_field(sim.field, t)).frame;
    if (k != kSpike) {
      const FrameVerdict v = checker.push(f);
      if (v.screened) ++r.screened_elsewhere;
      continue;
    }
    const RawFrame clean = f;
    damage(f);
    const FrameVerdict v = checker.push(f);
    r.flags = v.flags;
    if ((v.screened >> static_cast<int>(channel)) & 1u) ++r.screened_at_spike;
    if (v.screened & ~(1u << static_cast<int>(channel))) ++r.screened_elsewhere;
    r.axes_suppressed = v.suppressed | v.saturated;
    RawFrame repaired = f;
    v.repair(repaired);
    const auto p_clean = calibrator.projections(clean), p_repaired = calibrator.projections(repaired);
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i)
      r.max_projection_error_nt = std::max(r.max_projection_error_nt, std::abs(p_repaired[i] - p_clean[i]));
    r.replacement_error = std::abs(read(repaired) - read(clean));
  }
  r.stats = checker.stats();
  return r;
}

void expect_screened_alone(const ChannelRun& r, Channel c, double projection_tolerance_nt,
                           double replacement_tolerance) {
  const auto ci = static_cast<std::size_t>(c);
  EXPECT_EQ(r.screened_at_spike, 1) << kChannelNames[ci];
  EXPECT_EQ(r.screened_elsewhere, 0) << kChannelNames[ci];
  EXPECT_EQ(r.axes_suppressed, 0u) << kChannelNames[ci] << ": the axes were judged with the bad reading";
  EXPECT_TRUE(r.flags & sample_flag::screened(static_cast<int>(c))) << kChannelNames[ci];
  for (std::size_t k = 0; k < static_cast<std::size_t>(kChannelCount); ++k)
    EXPECT_EQ(r.stats.channel_spikes[k], k == ci ? 1u : 0u) << kChannelNames[k];
  for (std::size_t a = 0; a < static_cast<std::size_t>(kAxisCount); ++a)
    EXPECT_EQ(r.stats.transmission_errors(static_cast<int>(a)), 0u) << kAxisNames[a];
  EXPECT_LT(r.max_projection_error_nt, projection_tolerance_nt) << kChannelNames[ci];
  EXPECT_LT(r.replacement_error, replacement_tolerance) << kChannelNames[ci];
  std::printf("%s spike: replaced by the median (off the clean reading by %.4g), p_i within %.3f nT\n",
              kChannelNames[ci], r.replacement_error, r.max_projection_error_nt);
}

TEST(FrameCheckChannels, ASingleTmpSpikeIsReplacedAndLeavesTheProjections) {
  // +60 °C on TMP2 for one frame: Z2's ΔOFFSET (Table 5, −0.0379 /°C) makes that ≈ 3 200 nT on Z2 through
  // Eq. 18, and 60 °C in a minute of TMP2 would move the minute by ≈ 1.5 °C and open the span gate.
  const ChannelRun r = run_with_spike(
      Channel::tmp2, [](RawFrame& f) { f.tmp2 += 60; }, [](const RawFrame& f) { return f.tmp2; });
  // The replacement is the median of the last 9 readings (0.01 °C of noise on a slow daily cycle): p_i
  // move by (p·ΔGAIN + OFFSET·ΔOFFSET)/GAIN·δT, 150–300 nT/°C here, so a few nT, as the reading's own
  // noise moves them every frame (the spike itself: ≈ 18 000 nT).
  expect_screened_alone(r, Channel::tmp2, 8, 0.03);
}

TEST(FrameCheckChannels, ANegativeTmp1SpikeIsReplacedToo) {
  // −2 °C: small, but 8× the floor; through ΔGAIN and ΔOFFSET (≈ 150 nT/°C on sensor 1) still ≈ 300 nT.
  const ChannelRun r = run_with_spike(
      Channel::tmp1, [](RawFrame& f) { f.tmp1 -= 2; }, [](const RawFrame& f) { return f.tmp1; });
  expect_screened_alone(r, Channel::tmp1, 8, 0.03);
}

TEST(FrameCheckChannels, AVregSpikeIsReplacedAndNoAxisIsSuppressed) {
  // VREG 10 % low for one frame: every axis's m_i = S·(SET − RESET)/(2·VREG) 10 % high, thousands of nT;
  // judged with the bad VREG all six axes would be spikes (six false transmission errors).
  const ChannelRun r = run_with_spike(
      Channel::vreg, [](RawFrame& f) { f.vreg *= 0.9; }, [](const RawFrame& f) { return f.vreg; });
  // The median VREG differs from the frame's own by the supply's jitter (0.5 mV on 5 V, 10⁻⁴): a few
  // nT on a 40 µT axis, as a frame's own noise does.
  expect_screened_alone(r, Channel::vreg, 12, 0.003);
}

TEST(FrameCheckChannels, AnAccelerometerSpikeIsReplacedWhole) {
  // One damaged component: through the 300 s average of [tilt] smoothing_s, ≈ 0.15° of tilt for minutes.
  const ChannelRun r = run_with_spike(
      Channel::accelerometer, [](RawFrame& f) { f.acc[1] += 0.8; },
      [](const RawFrame& f) { return f.acc[1]; });
  expect_screened_alone(r, Channel::accelerometer, 1e-9, 0.003);  // p_i do not read the accelerometer
}

TEST(FrameCheckChannels, AnUnreadableTmpIsReplaced) {
  const ChannelRun r = run_with_spike(
      Channel::tmp1, [](RawFrame& f) { f.tmp1 = std::nan(""); }, [](const RawFrame& f) { return f.tmp1; });
  expect_screened_alone(r, Channel::tmp1, 8, 0.03);
}

// Counts the frames any channel is screened in, over `frames` simulated at 1 Hz, and the largest change
// of TMP1 over five minutes (what the cloud did).
struct ScreenCount {
  std::uint64_t screened = 0;
  double max_5min_change_c = 0;
  FrameCheckStats stats;
};
ScreenCount count_screened(const SimulatorConfig& sim, int frames) {
  const InstrumentConfig qm = test::paper_instrument();
  Simulator simulator(qm, sim);
  FrameChecker checker(qm);
  ScreenCount c;
  std::vector<double> tmp;
  for (int k = 0; k < frames; ++k) {
    const TimeNs t = sim.start + k * kNsPerSecond;
    const RawFrame f = simulator.next(t, synthetic_field(sim.field, t)).frame;
    if (checker.push(f).screened) ++c.screened;
    tmp.push_back(f.tmp1);
    if (k >= 300)
      c.max_5min_change_c = std::max(c.max_5min_change_c, std::abs(f.tmp1 - tmp[tmp.size() - 301]));
  }
  c.stats = checker.stats();
  return c;
}

TEST(FrameCheckChannels, APassingCloudIsNotScreened) {
  // Clouds (fusion/simulator: cloud_*), twice as fast as the default (a 300 s onset) and 2–6 °C deep,
  // one an hour through the day's 09–17 UTC, on a 10 °C daily cycle with Table 13's axis errors: a real
  // temperature step in the TMP readings, which the screen must take as it is.
  SimulatorConfig s = base();
  s.cloud_events_per_day = 8;
  s.cloud_depth_c = 4;
  s.cloud_onset_s = 300;
  s.cloud_recovery_s = 1800;
  s.start = parse_iso8601("2013-02-21T00:00:00Z").value();
  const ScreenCount c = count_screened(s, 86400);
  std::printf("clouds: TMP1 moved by up to %.2f °C in 5 min; %llu frames screened\n", c.max_5min_change_c,
              static_cast<unsigned long long>(c.screened));
  EXPECT_GT(c.max_5min_change_c, 1.5) << "the clouds did not make a step";
  EXPECT_EQ(c.screened, 0u);
  for (std::size_t k = 0; k < static_cast<std::size_t>(kChannelCount); ++k)
    EXPECT_EQ(c.stats.channel_spikes[k], 0u) << kChannelNames[k];
}

TEST(FrameCheckChannels, AnAbruptRealStepIsTakenAfterTheReseedFrames) {
  // A step no thermal mass allows (3 °C from one second to the next, then staying): like an axis's step,
  // the screen replaces it reseed_frames − 1 times, then takes the new level.
  FrameChecker c(test::paper_instrument());
  std::uint32_t seq = 0;
  for (int k = 0; k < 20; ++k, ++seq) {
    RawFrame f = plain(seq, (seq + 1) * kNsPerSecond);
    f.tmp1 = 10 + 0.01 * (k % 3);
    c.push(f);
  }
  int screened = 0;
  double last = 0;
  for (int k = 0; k < 10; ++k, ++seq) {
    RawFrame f = plain(seq, (seq + 1) * kNsPerSecond);
    f.tmp1 = 13 + 0.01 * (k % 3);
    const FrameVerdict v = c.push(f);
    if (v.screened & 1u) ++screened;
    v.repair(f);
    last = f.tmp1;
  }
  EXPECT_EQ(screened, 2);
  EXPECT_NEAR(last, 13, 0.05);
  EXPECT_EQ(c.stats().channel_spikes[static_cast<std::size_t>(Channel::tmp1)], 2u);
}

TEST(FrameCheckChannels, TheScreenIsDeterministic) {
  // Two runs of the same seeded day with transmission errors and clouds give the same counts.
  SimulatorConfig s = base();
  s.cloud_events_per_day = 4;
  s.cloud_onset_s = 300;
  const ScreenCount a = count_screened(s, 7200), b = count_screened(s, 7200);
  EXPECT_EQ(a.stats.channel_spikes, b.stats.channel_spikes);
  EXPECT_EQ(a.stats.axis, b.stats.axis);
}

// The first frames of a file have no history to be judged by: they are judged against the other axes of the
// same frame (a transmission error moves one axis's common mode). Before, they passed unchecked: `moura
// simulate` seed 3 gave sensor 2 a first frame 27 µT off (Z2's RESET replaced) that reached the output.
TEST(FrameCheck, AWarmUpFrameFarOffIsSuppressed) {
  {
    FrameChecker c(test::paper_instrument());
    RawFrame f = plain(0, kNsPerSecond);
    f.reset[5] = 11154;  // Z2's RESET replaced by garbage: SET − RESET and the common mode far off
    const FrameVerdict v = c.push(f);
    EXPECT_EQ(v.suppressed, 1u << 5);
    EXPECT_EQ(v.reason[5], AxisReason::symmetry);
    EXPECT_EQ(c.push(plain(1, 2 * kNsPerSecond)).suppressed, 0u);  // the next, clean, frame is taken
  }
  // The simulator's errors on the first two frames, over many seeds: found, and clean axes untouched.
  SimulatorConfig sim = base();
  sim.axis_error_rate = {0.1, 0.1, 0.1, 0.1, 0.1, 0.1};
  sim.bridge_offset_counts = {12.0, -8.0, 5.0, -15.0, 9.0, -3.0};
  // Far off: the common mode more than 500 counts from the bridge offset (the output ≥ 1.1 µT off). Smaller
  // ones (a flipped bit 7 or 8) can hide in the spread of the axes' offsets and of the other errors.
  int injected = 0, found = 0, far = 0, far_found = 0, clean = 0, false_suppressed = 0;
  for (std::uint64_t seed = 1; seed <= 300; ++seed) {
    sim.seed = seed;
    const InstrumentConfig qm = test::paper_instrument();
    Simulator simulator(qm, sim);
    FrameChecker checker(qm);
    for (int k = 0; k < 2; ++k) {
      const TimeNs t = sim.start + k * kNsPerSecond;
      const SimulatedFrame f = simulator.next(t, synthetic_field(sim.field, t));
      const FrameVerdict v = checker.push(f.frame);
      for (int i = 0; i < kAxisCount; ++i) {
        const bool bad = (f.corrupted >> i) & 1u, flagged = ((v.suppressed | v.saturated) >> i) & 1u;
        const auto ii = static_cast<std::size_t>(i);
        const bool is_far =
            std::popcount(f.corrupted) <= 2 &&  // with three of six axes off the frame has no majority
            std::abs(0.5 * (f.frame.set[ii] + f.frame.reset[ii]) - sim.bridge_offset_counts[ii]) > 500;
        if (bad) {
          ++injected, found += flagged;
          if (is_far) ++far, far_found += flagged;
        } else {
          ++clean, false_suppressed += flagged;
        }
      }
    }
  }
  std::printf(
      "warm-up frames: %d of %d injected errors found (%d of %d far off), %d of %d clean axes suppressed\n",
      found, injected, far_found, far, false_suppressed, clean);
  EXPECT_GT(far, 200);
  EXPECT_EQ(far_found, far);
  EXPECT_GE(found, 0.8 * injected);
  EXPECT_EQ(false_suppressed, 0);
}

TEST(RollingMedian, MedianAndMadOfTheWindow) {
  RollingMedian m(5);
  for (double v : {5.0, 1.0, 4.0, 2.0, 3.0})
    m.push(v);
  EXPECT_EQ(m.median(), 3.0);
  EXPECT_EQ(m.mad(), 1.0);
  m.push(100);  // 5 leaves
  EXPECT_EQ(m.median(), 3.0);
  m.push(100);  // 1 leaves: {4 2 3 100 100}
  EXPECT_EQ(m.median(), 4.0);
}

// The implementation RollingMedian::push replaced (insertion into the sorted copy, stopping at v's
// place), kept as the reference for the arrangement of values that compare equal (+0 and -0).
class InsertionMedian {
 public:
  explicit InsertionMedian(std::size_t capacity) : capacity_(capacity) {}
  void push(double v) {
    std::size_t pos;
    if (sorted_.size() == capacity_) {
      const double old = ring_[next_];
      auto k =
          static_cast<std::size_t>(std::lower_bound(sorted_.begin(), sorted_.end(), old) - sorted_.begin());
      while (k > 0 && sorted_[k - 1] > v) {
        sorted_[k] = sorted_[k - 1];
        --k;
      }
      while (k + 1 < sorted_.size() && sorted_[k + 1] < v) {
        sorted_[k] = sorted_[k + 1];
        ++k;
      }
      pos = k;
      ring_[next_] = v;
    } else {
      sorted_.push_back(v);
      ring_.push_back(v);
      pos = sorted_.size() - 1;
      while (pos > 0 && sorted_[pos - 1] > v) {
        sorted_[pos] = sorted_[pos - 1];
        --pos;
      }
    }
    sorted_[pos] = v;
    next_ = (next_ + 1) % capacity_;
  }
  void clear() {
    sorted_.clear();
    ring_.clear();
    next_ = 0;
  }
  double median() const {
    const std::size_t n = sorted_.size();
    return n % 2 ? sorted_[n / 2] : 0.5 * (sorted_[n / 2 - 1] + sorted_[n / 2]);
  }
  const std::vector<double>& ring() const { return ring_; }

 private:
  std::size_t capacity_, next_ = 0;
  std::vector<double> sorted_, ring_;
};

// The branch-free push against a naive median (sort the window's values) and, bit for bit (the sign of
// a zero included), against the insertion it replaced: seeded values with many ties and both zeros,
// every capacity, windows cleared now and then.
TEST(RollingMedian, EqualsANaiveMedianAndTheInsertionOnSeededInput) {
  std::mt19937_64 rng(20261222);
  for (int capacity = 1; capacity <= RollingMedian::kMaxCapacity; ++capacity) {
    RollingMedian m(capacity);
    InsertionMedian ref(static_cast<std::size_t>(capacity));
    std::uniform_int_distribution<int> small(-3, 3), kind(0, 9);
    std::normal_distribution<double> noise(0, 10);
    for (int step = 0; step < 3000; ++step) {
      if (kind(rng) == 0 && step % 97 == 0) {
        m.clear();
        ref.clear();
      }
      const int k = kind(rng);
      const double v = k < 2   ? 0.0 * small(rng)  // +0 and -0
                       : k < 6 ? static_cast<double>(small(rng))
                               : noise(rng);
      m.push(v);
      ref.push(v);
      ASSERT_EQ(m.size(), static_cast<int>(ref.ring().size()));
      std::vector<double> window = ref.ring();
      std::sort(window.begin(), window.end());
      const std::size_t n = window.size();
      const double naive = n % 2 ? window[n / 2] : 0.5 * (window[n / 2 - 1] + window[n / 2]);
      std::vector<double> dev(n);
      for (std::size_t i = 0; i < n; ++i)
        dev[i] = std::abs(window[i] - naive);
      std::sort(dev.begin(), dev.end());
      const double naive_mad = n % 2 ? dev[n / 2] : 0.5 * (dev[n / 2 - 1] + dev[n / 2]);
      ASSERT_EQ(m.median(), naive) << "capacity " << capacity << " step " << step;
      ASSERT_EQ(m.mad(), naive_mad) << "capacity " << capacity << " step " << step;
      ASSERT_EQ(std::bit_cast<std::uint64_t>(m.median()), std::bit_cast<std::uint64_t>(ref.median()))
          << "capacity " << capacity << " step " << step;
    }
  }
}

}  // namespace
}  // namespace moura
