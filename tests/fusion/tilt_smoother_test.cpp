#include "fusion/tilt_smoother.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace moura {
namespace {

TEST(TiltSmoother, AveragesNoiseDownBySqrtOfTwiceTheTimeConstant) {
  TiltSmoother s(300);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 1e-3);
  double sum2 = 0;
  int n = 0;
  for (int k = 0; k < 20000; ++k) {
    const Vector3 out = s.push(k * kNsPerSecond, {0.2 + noise(rng), 0.8 + noise(rng), -0.4 + noise(rng)});
    if (k > 3000) {
      sum2 += (out[0] - 0.2) * (out[0] - 0.2);
      ++n;
    }
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 1e-3 / std::sqrt(600.0), 0.3e-3 / std::sqrt(600.0));
}

TEST(TiltSmoother, FirstFramesAreAPlainMeanAndAGapRestarts) {
  TiltSmoother s(300);
  EXPECT_EQ(s.push(0, {1, 0, 0})[0], 1);
  EXPECT_DOUBLE_EQ(s.push(kNsPerSecond, {3, 0, 0})[0], 2);  // (1 + 3) / 2, not 1 + 3/300
  EXPECT_EQ(s.push(1000 * kNsPerSecond, {7, 0, 0})[0], 7);  // longer than the time constant: afresh
  EXPECT_EQ(TiltSmoother(0).push(5, {4, 5, 6})[1], 5);      // 0: no smoothing
}

}  // namespace
}  // namespace moura
