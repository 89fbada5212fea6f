// One GP axis of a model evaluated along the heading at a fixed frequency: the exact
// posterior mean and its first two heading derivatives in one pass over the support points.
#pragma once

#include <Eigen/Dense>

#include "ubot/fourier_series.hpp"
#include "ubot/gp_model.hpp"
#include "ubot/mismatch_model.hpp"

namespace ubot {

// One GP axis with f fixed, in the form exp(-A(a)) * sum_i w_i exp(cos a u_i + sin a w_i - z_i):
// the exact posterior mean and its first two alpha derivatives in one pass over N
// (version 1); or, for the structured GP (version 2), its exact Fourier series.
class AxisAtFixedF {
 public:
  AxisAtFixedF() = default;
  AxisAtFixedF(const GpAxis& gp, const FeatureMap& fm, double f_hz);
  explicit AxisAtFixedF(const FourierSeries& series) : series_(series), is_series_(true) {}
  void eval(double alpha, double& m, double& m1, double& m2) const;
  double value(double alpha) const;
  // support points after merging duplicates (v1), or the series' terms (v2)
  Eigen::Index size() const { return is_series_ ? 2 * series_.a.size() + 1 : u_.size(); }

 private:
  FourierSeries series_;
  bool is_series_ = false;
  Eigen::ArrayXd u_, w_, u2_, w2_, uw_, lz_;  // lz_ = log(|weight|) - z, with the weight's sign in sgn_
  Eigen::ArrayXd sgn_;
  double p0_ = 0, p1_ = 0, y_mean_ = 0;  // A(a) = (cos^2 a / l0^2 + sin^2 a / l1^2) / 2
};

}  // namespace ubot
