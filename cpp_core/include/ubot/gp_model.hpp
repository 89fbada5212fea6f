// GP posterior of one velocity-error axis, as exported by ubot.learn (schema in
// docs/model_format.md). Kernel: constant * RBF(anisotropic length scales) + white noise,
// on features built from the command (cos a, sin a[, f / f_scale]).
#pragma once

#include <Eigen/Dense>

namespace ubot {

struct GpAxis {
  Eigen::MatrixXd inputs;        // (N, d) training features
  Eigen::VectorXd dual_weights;  // (N) sklearn's alpha_: (K + jitter I)^-1 y_normalised
  Eigen::VectorXd length_scale;  // (d) RBF length scales, in feature units
  double constant = 1.0;         // kernel amplitude (variance of the normalised target)
  double noise_level = 0.0;      // WhiteKernel variance, normalised target units
  double y_mean = 0.0;           // target normalisation: y = y_mean + y_std * y_normalised
  double y_std = 1.0;
};

// Posterior mean at each row of `features` (M, d), in target units (µm/s).
Eigen::VectorXd gp_mean(const GpAxis& gp, const Eigen::MatrixXd& features);

}  // namespace ubot
