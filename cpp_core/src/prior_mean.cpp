#include "ubot/prior_mean.hpp"

#include <cmath>

namespace ubot {

namespace {
constexpr double kUncertaintyStep = 1e-4;  // python/ubot/learn/stepout.py UNCERTAINTY_STEP
}

RollingMean RollingMean::from_stepout_params(const Eigen::Matrix<double, 7, 1>& p, double gamma) {
  // python/ubot/learn/stepout.py rig_numbers, for one point
  RollingMean r;
  r.on = true;
  r.a_um = std::exp(p(0));
  r.f_stepout_hz = std::exp(p(1));
  r.gamma_rad = gamma;
  r.coil_gain = Eigen::Vector3d(1.0, std::exp(p(2)), std::exp(p(3)));
  const double ang = std::hypot(p(4), p(5));
  const double x = p(4) / std::max(ang, 1e-300), y = p(5) / std::max(ang, 1e-300);  // the tilt's axis (0 at ang = 0)
  const double s = std::sin(ang), c1 = 1.0 - std::cos(ang);
  r.slide_from_coil << 1.0 - c1 * y * y, c1 * x * y, s * y,  //
      c1 * x * y, 1.0 - c1 * x * x, -s * x,                   //
      -s * y, s * x, 1.0 - c1;
  const double c = std::cos(p(6)), sp = std::sin(p(6));
  r.camera_from_slide << -sp, c, c, sp;  // rotation by phi after the mirror (y up)
  return r;
}

void PriorMean::set_stepout(const StepoutParams& p, double gamma_rad, double f, const Eigen::MatrixXd& cov_factor) {
  kind = Kind::kStepout;
  params = p;
  f_hz = f;
  params_cov_factor = cov_factor;
  physics = RollingMean::from_stepout_params(p, gamma_rad);
  for (int j = 0; j < kStepoutParams; ++j) {
    StepoutParams up = p, dn = p;
    up(j) += kUncertaintyStep;
    dn(j) -= kUncertaintyStep;
    steps_[j] = RollingMean::from_stepout_params(up, gamma_rad);
    steps_[kStepoutParams + j] = RollingMean::from_stepout_params(dn, gamma_rad);
  }
}

Eigen::Vector2d PriorMean::error(double alpha, double f, double a0_hat_um) const {
  if (!on() || !(f > 0)) return Eigen::Vector2d::Zero();
  return physics.velocity(alpha, f) - a0_hat_um * f * Eigen::Vector2d(std::cos(alpha), std::sin(alpha));
}

Eigen::Vector2d PriorMean::variance(double alpha, double f) const {
  if (kind != Kind::kStepout || !(f > 0) || params_cov_factor.cols() == 0) return Eigen::Vector2d::Zero();
  Eigen::Matrix<double, 2, kStepoutParams> d;
  for (int j = 0; j < kStepoutParams; ++j) {
    d.col(j) = (steps_[j].velocity(alpha, f) - steps_[kStepoutParams + j].velocity(alpha, f)) / (2 * kUncertaintyStep);
  }
  return (d * params_cov_factor).rowwise().squaredNorm();
}

}  // namespace ubot
