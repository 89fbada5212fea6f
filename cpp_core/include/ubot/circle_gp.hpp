// One axis of the learner's structured GP at a fixed frequency (ubot.learn.structured's
// axis_lml with one frequency group): the log marginal likelihood and its gradient in
// (log sigma^2, log ell) from the whitened moments, in O(m^3). The optimiser calls it a few
// hundred times per fit; in numpy each call cost ~0.6 ms of overhead for ~20 us of work.
#pragma once

#include <Eigen/Dense>

namespace ubot {

// e^-kappa I_j(kappa) for j = 0 .. n_max, by Miller's backward recurrence, normalised so
// that e^-kappa (I_0 + 2 sum_j I_j) = 1 (the circle kernel's spectral weights). kappa > 0.
Eigen::VectorXd scaled_bessel(int n_max, double kappa);

struct CircleAxisFit {
  bool positive_definite = true;  // false: A was not positive definite (nothing else is set)
  double lml = 0.0;
  Eigen::Vector2d grad = Eigen::Vector2d::Zero();  // d lml / d (log sigma^2, log ell)
  Eigen::VectorXd sqrt_lam;  // (m): sqrt of the prior variance of each feature weight
  Eigen::MatrixXd chol;      // (m, m): L of A = I + D G D = L L^T, D = diag(sqrt_lam), upper part zero
  Eigen::VectorXd mean_u;    // (m): A^-1 c, c = D p
};

// gram: G = Phi^T R^-1 Phi (at least m x m; its leading m x m block is used), proj:
// p = Phi^T R^-1 y (at least m), yry = y^T R^-1 y, logdet_r = log|R|, n rows; amplitude
// sigma^2 > 0, length scale ell > 0, n_harmonics K (m = 2K + 1 features).
CircleAxisFit circle_axis_lml(const Eigen::Ref<const Eigen::MatrixXd>& gram, const Eigen::Ref<const Eigen::VectorXd>& proj,
                              double yry, double logdet_r, double n_rows, double amplitude, double length_scale,
                              int n_harmonics, bool with_gradient);

}  // namespace ubot
