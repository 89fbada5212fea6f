// The rolling mean's physics in the core (python/ubot/rolling.py is the reference; the
// Python parity tests compare the two on fitted rigs).
#include <gtest/gtest.h>

#include <cmath>

#include "ubot/rolling_mean.hpp"

namespace {

ubot::RollingMean circular(double a_um, double f_so_hz) {
  ubot::RollingMean r;
  r.on = true;
  r.a_um = a_um;
  r.f_stepout_hz = f_so_hz;
  r.gamma_rad = M_PI / 2;  // the field rotates in the vertical plane through the heading
  return r;
}

}  // namespace

TEST(RollingMean, CircularFieldRollsAtAfBelowStepOutAndAdlerAbove) {
  const ubot::RollingMean r = circular(3.3, 20.0);
  for (double a : {-2.5, -0.4, 0.0, 1.0, 3.0}) {
    const Eigen::Vector2d v = r.velocity(a, 10.0);
    EXPECT_NEAR(v.norm(), 3.3 * 10.0, 1e-9);
    const Eigen::Vector2d above = r.velocity(a, 25.0);
    EXPECT_NEAR(above.norm(), 3.3 * (25.0 - std::sqrt(25.0 * 25.0 - 20.0 * 20.0)), 1e-9);
    // the same direction below and above the step-out: only the rotation rate drops
    EXPECT_NEAR(v.normalized().dot(above.normalized()), 1.0, 1e-12);
  }
  EXPECT_EQ(r.velocity(0.7, 0.0).norm(), 0.0);  // the field off: no rolling
}

TEST(RollingMean, AWeakPairStepsTheBotOutInItsDirectionsOnly) {
  ubot::RollingMean r = circular(3.3, 20.0);
  r.coil_gain = Eigen::Vector3d(1.0, 0.4, 1.0);  // a weak y pair: a thin ellipse for headings that use it
  double slow = 1e9, fast = 0.0;
  for (int i = 0; i < 64; ++i) {
    const double s = r.velocity(-M_PI + 2 * M_PI * i / 64, 12.0).norm();
    slow = std::min(slow, s);
    fast = std::max(fast, s);
  }
  EXPECT_NEAR(fast, 3.3 * 12.0, 1e-6);  // some headings keep in step ...
  EXPECT_LT(slow, 0.5 * fast);          // ... others step out
}
