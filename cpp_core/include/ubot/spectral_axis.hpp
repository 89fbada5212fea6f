// One velocity-error axis of the structured GP (model file version 2, docs/model_format.md):
// the circular RBF as a Bessel series of K harmonics times an RBF in the scaled frequency,
// in feature space.  With a(alpha) = sqrt_weights .* [1, cos a, sin a, ..., cos Ka, sin Ka]
// and b(f) = f_projector^T k_f(F, f) (1 when f is fixed), the query feature is
// t = a (x) b (index h*r + s) and
//   mean = y_mean + t . mean_weights                         O(M)
//   latent variance = amplitude - t.t + t^T posterior_cov t    O(M^2)
// plus, on a fixed-f model, an optional step-out prior mean c . [1, cos a, sin a, ...] (raw
// Fourier coefficients, python/ubot/learn/stepout.py), added to the mean, and the variance of
// its fitted parameters, |[1, cos a, sin a, ...] prior_cov_factor|^2, added to the variance.
#pragma once

#include <Eigen/Dense>

#include "ubot/fourier_series.hpp"
#include "ubot/gp_model.hpp"

namespace ubot {

class SpectralAxis {
 public:
  double amplitude = 1.0;        // sigma^2, (µm/s)^2
  double length_scale_rad = 1.0;  // on the unit circle
  double length_scale_f = 0.0;    // on the scaled frequency; 0: f fixed
  Eigen::VectorXd sqrt_weights;   // (2K+1)
  Eigen::VectorXd f_points;       // (n_f) scaled training frequencies
  Eigen::MatrixXd f_projector;    // (n_f, r)
  Eigen::VectorXd mean_weights;   // (M = (2K+1) r)
  Eigen::MatrixXd posterior_cov;  // (M, M)
  double y_mean = 0.0;
  double observation_var = 0.0;   // one measured velocity row's noise variance, (µm/s)^2
  Eigen::VectorXd prior_mean;     // (2K_p+1) raw Fourier coefficients (µm/s), or empty
  Eigen::MatrixXd prior_cov_factor;  // (2K_p+1, r_p), or empty

  bool uses_f() const { return length_scale_f > 0.0; }
  int harmonics() const { return static_cast<int>((sqrt_weights.size() - 1) / 2); }
  int prior_harmonics() const { return prior_mean.size() > 0 ? static_cast<int>((prior_mean.size() - 1) / 2) : 0; }
  Eigen::Index rank_f() const { return f_projector.cols(); }
  Eigen::Index size() const { return mean_weights.size(); }
  // Checks the shapes; throws std::invalid_argument naming the problem.
  void validate() const;

  // f-features b(f) (r) and db/df_scaled.
  void f_features(double f_scaled, Eigen::VectorXd& b, Eigen::VectorXd* db = nullptr) const;
  // The mean at a fixed (scaled) f as a Fourier series in alpha: exact.
  FourierSeries series_at(double f_scaled) const;
  double mean(double alpha, double f_scaled) const;
  // Mean and its derivatives along alpha and f (Hz; f_scale_hz converts).
  MeanDerivs mean_derivs(double alpha, double f_scaled, double f_scale_hz) const;
  double latent_variance(double alpha, double f_scaled) const;  // (µm/s)^2
};

}  // namespace ubot
