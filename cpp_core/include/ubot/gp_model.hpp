// GP posterior of one velocity-error axis, as exported by ubot.learn (schema in
// docs/model_format.md). Kernel: constant * RBF(anisotropic length scales) + white noise,
// on features phi = (cos a, sin a[, (f - f_offset) / f_scale]).
#pragma once

#include <Eigen/Dense>

namespace ubot {

// Value and first/second derivatives of the posterior mean along the heading alpha
// (and the first derivative along f), all in µm/s per rad^k or per Hz.
struct MeanDerivs {
  double value = 0.0;
  double d_alpha = 0.0;
  double d2_alpha = 0.0;
  double d_f = 0.0;
  double d2_f = 0.0;
  double d_alpha_f = 0.0;
};

class GpAxis {
 public:
  Eigen::MatrixXd inputs;        // (N, d) training features
  Eigen::VectorXd dual_weights;  // (N) sklearn's alpha_: (K + (noise + jitter) I)^-1 y_normalised
  Eigen::VectorXd length_scale;  // (d) RBF length scales, in feature units
  double constant = 1.0;         // kernel amplitude (variance of the normalised target)
  double noise_level = 0.0;      // WhiteKernel variance, normalised target units
  double jitter = 1e-10;         // sklearn's alpha regulariser on the diagonal
  double y_mean = 0.0;           // target normalisation: y = y_mean + y_std * y_normalised
  double y_std = 1.0;

  // Scales the inputs once; with `with_std` also factorises the training covariance
  // (O(N^3)), which only the standard deviation needs.
  void prepare(bool with_std);
  bool has_std() const { return chol_ready_; }
  Eigen::Index size() const { return inputs.rows(); }
  Eigen::Index dims() const { return inputs.cols(); }

  // Posterior mean (µm/s) at one feature vector.
  double mean(const Eigen::Ref<const Eigen::VectorXd>& phi) const;
  // Mean and its derivatives along alpha (and f) for phi(alpha, f); `f_scale` in Hz.
  MeanDerivs mean_derivs(double alpha, const Eigen::Ref<const Eigen::VectorXd>& phi, double f_scale) const;
  // Latent posterior variance (µm²/s², without the white noise) at one feature vector.
  double latent_variance(const Eigen::Ref<const Eigen::VectorXd>& phi) const;
  // Observation noise variance (µm²/s²): what scikit-learn adds to the latent variance.
  double noise_variance() const { return noise_level * y_std * y_std; }

  // Posterior mean at each row of `features` (M, d), µm/s.
  Eigen::VectorXd mean_batch(const Eigen::MatrixXd& features) const;
  // Latent variance at each row of `features` (M, d), µm²/s²: one blocked triangular
  // solve for all rows instead of M vector solves.
  Eigen::VectorXd latent_variance_batch(const Eigen::MatrixXd& features) const;

 private:
  Eigen::MatrixXd scaled_inputs_;  // inputs / length_scale, (N, d) column-major
  Eigen::VectorXd weights_;        // y_std * constant * dual_weights
  Eigen::VectorXd inv_ls2_;        // 1 / length_scale^2
  Eigen::MatrixXd chol_lower_;  // L of L L^T = K + (noise + jitter) I (kept as a plain matrix:
                                // a copied, never-computed Eigen::LLT reads an uninitialised flag)
  bool prepared_ = false;
  bool chol_ready_ = false;
  void kernel_column(const Eigen::Ref<const Eigen::VectorXd>& phi, Eigen::ArrayXd& k) const;
};

}  // namespace ubot
