// The grey-box prior mean of a structured model (python/ubot/learn/prior_mean.py,
// docs/model_format.md): the part of the learned error mu that the rolling sphere's
// physics explains, which the GP's axes are learned around.  Evaluated from the fitted
// rig's physical numbers, exactly, at any (alpha, f); a version 2 file's step-out series
// is kept on the axes instead (SpectralAxis::prior_mean).
#pragma once

#include <Eigen/Dense>
#include <array>

#include "ubot/rolling_mean.hpp"

namespace ubot {

struct PriorMean {
  enum class Kind { kNone, kRolling, kStepout };
  static constexpr int kStepoutParams = 7;  // python/ubot/learn/stepout.py's seven parameters
  using StepoutParams = Eigen::Matrix<double, kStepoutParams, 1>;

  Kind kind = Kind::kNone;
  RollingMean physics;  // both kinds: the rig's numbers
  double f_hz = 0.0;    // kStepout: the sweep's frequency
  StepoutParams params = StepoutParams::Zero();  // kStepout: the fitted parameters
  Eigen::MatrixXd params_cov_factor;  // kStepout: 7 x r, L with L L^T their covariance (r may be 0)

  bool on() const { return kind != Kind::kNone; }
  // Set a step-out mean from its parameters (the rig's numbers and the uncertainty's steps).
  void set_stepout(const StepoutParams& p, double gamma_rad, double f, const Eigen::MatrixXd& cov_factor);
  // Its share of mu at (alpha, f) (µm/s): the rolling velocity less a0_hat f [cos, sin]; 0 at f <= 0.
  Eigen::Vector2d error(double alpha_rad, double f_hz, double a0_hat_um) const;
  // Per axis, its variance (µm²/s²): |dv/dp(alpha, f) L|² by central differences; 0 for kRolling.
  Eigen::Vector2d variance(double alpha_rad, double f_hz) const;

 private:
  // the rig at params ± h e_j, j = 0..6 (h: UNCERTAINTY_STEP of stepout.py)
  std::array<RollingMean, 2 * kStepoutParams> steps_;
};

}  // namespace ubot
