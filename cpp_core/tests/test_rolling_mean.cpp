// The rolling mean's physics in the core (python/ubot/rolling.py is the reference; the
// Python parity tests compare the two on fitted rigs).
#include <gtest/gtest.h>

#include <cmath>

#include "ubot/prior_mean.hpp"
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

TEST(PriorMean, StepoutParamsAreTheRigsNumbers) {
  // untilted, equal gains, no camera turn: the circular rig of a = e^p0, f_so = e^p1 (the
  // camera mirrors y: a rotation by 0 after the mirror is [[0, 1], [1, 0]])
  ubot::PriorMean::StepoutParams p;
  p << std::log(3.3), std::log(20.0), 0.0, 0.0, 0.0, 0.0, 0.0;
  const ubot::RollingMean r = ubot::RollingMean::from_stepout_params(p, M_PI / 2);
  EXPECT_NEAR(r.a_um, 3.3, 1e-12);
  EXPECT_NEAR(r.f_stepout_hz, 20.0, 1e-12);
  EXPECT_TRUE(r.slide_from_coil.isApprox(Eigen::Matrix3d::Identity(), 1e-15));
  EXPECT_NEAR(r.camera_from_slide(0, 1), 1.0, 1e-15);
  EXPECT_NEAR(r.camera_from_slide(1, 0), 1.0, 1e-15);
  // a tilt is a rotation: orthonormal, about an axis in the slide's plane
  p(4) = 0.3;
  p(5) = -0.2;
  const Eigen::Matrix3d t = ubot::RollingMean::from_stepout_params(p, M_PI / 2).slide_from_coil;
  EXPECT_TRUE((t * t.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-14));
  EXPECT_NEAR(t.determinant(), 1.0, 1e-14);
  EXPECT_NEAR((t * Eigen::Vector3d(0.3, -0.2, 0.0) - Eigen::Vector3d(0.3, -0.2, 0.0)).norm(), 0.0, 1e-15);
}

TEST(PriorMean, StepoutVarianceIsItsParametersUncertaintyAlongTheVelocity) {
  ubot::PriorMean::StepoutParams p;
  p << std::log(3.3), std::log(20.0), -0.2, 0.1, 0.05, 0.0, 0.1;
  Eigen::MatrixXd factor = Eigen::MatrixXd::Zero(7, 1);
  factor(0, 0) = 0.01;  // log a known to 1 %: the speed's std is 1 % of it
  ubot::PriorMean m;
  m.set_stepout(p, M_PI / 2, 10.0, factor);
  for (double a : {-2.0, 0.3, 1.9}) {
    const Eigen::Vector2d v = m.physics.velocity(a, 10.0);
    const Eigen::Vector2d var = m.variance(a, 10.0);
    // central differences of step h: e^{±h} gives a relative error h²/6 in the std
    EXPECT_NEAR(var(0), std::pow(0.01 * v(0), 2), 1e-8 * var(0));
    EXPECT_NEAR(var(1), std::pow(0.01 * v(1), 2), 1e-8 * var(1));
    EXPECT_EQ(m.variance(a, 0.0).norm(), 0.0);  // the field off
  }
  const Eigen::Vector2d e = m.error(0.3, 10.0, 3.0);
  EXPECT_NEAR((e - (m.physics.velocity(0.3, 10.0) - 30.0 * Eigen::Vector2d(std::cos(0.3), std::sin(0.3)))).norm(), 0.0,
              1e-12);
}
