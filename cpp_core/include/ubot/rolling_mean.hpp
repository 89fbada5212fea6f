// The mean rolling velocity of python/ubot/rolling.py at a fitted rig's numbers: the physics
// of both grey-box prior means (prior_mean.hpp; python/ubot/learn/rolling_mean.py, stepout.py).
#pragma once

#include <Eigen/Dense>

namespace ubot {

struct RollingMean {
  bool on = false;
  double a_um = 0.0;         // translation per turn of a synchronous dipole (µm)
  double f_stepout_hz = 0.0;  // step-out frequency in a circular unit field (Hz)
  double gamma_rad = 0.0;     // the attitude it was fitted at
  Eigen::Vector3d coil_gain = Eigen::Vector3d::Ones();
  Eigen::Matrix3d slide_from_coil = Eigen::Matrix3d::Identity();
  Eigen::Matrix2d camera_from_slide = Eigen::Matrix2d::Identity();

  // Mean rolling velocity (µm/s, camera frame) at heading alpha and field frequency f.
  Eigen::Vector2d velocity(double alpha_rad, double f_hz) const;
  // The rig of the learner's seven step-out parameters (python/ubot/learn/stepout.py; prior_mean.cpp).
  static RollingMean from_stepout_params(const Eigen::Matrix<double, 7, 1>& params, double gamma_rad);
};

}  // namespace ubot
