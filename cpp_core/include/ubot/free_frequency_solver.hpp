// The heading and the frequency together: the global minimum of eq. 14 over
// (alpha, f) in [-pi, pi) x [f_min, f_max] (the paper's future work):
//   J(a, f) = |v(a, f) - v_d|^2 + kappa (sx^2 + sy^2)(a, f),
// the second term the model's latent variance, (µm/s)^2, as in HeadingSolver.
#pragma once

#include <Eigen/Dense>

#include "ubot/mismatch_model.hpp"
#include "ubot/solver_common.hpp"

namespace ubot {

// (alpha, f) jointly: the paper's future work. The model must have f as an input.
class FreeFrequencySolver {
 public:
  // kappa > 0 needs the model's std (MismatchModel::has_std).
  FreeFrequencySolver(const MismatchModel& model, double f_min_hz, double f_max_hz, double kappa = 0.0,
                      int grid_alpha = 0, int grid_f = 0);
  SolveResult solve(double vdx, double vdy) const;
  double cost(double alpha, double f, double vdx, double vdy) const;
  double f_min_hz() const { return f_min_; }
  double f_max_hz() const { return f_max_; }
  double kappa() const { return kappa_; }

 private:
  const MismatchModel* model_;
  double f_min_, f_max_, kappa_;
  int ga_, gf_;
  Eigen::ArrayXd px_, py_;  // (ga x gf) velocity table, row-major by f then alpha
  Eigen::ArrayXd penalty_;  // kappa times the latent variance on the same grid (empty at kappa 0)
  // kappa times the variance, its gradient and Hessian in (alpha, f) by central differences
  double penalty(double a, double f, Eigen::Vector2d& g, Eigen::Matrix2d& h) const;
  double polish(double a0, double f0, double vdx, double vdy, double& a_out, double& f_out,
                Eigen::Vector2d& v_out) const;
};

}  // namespace ubot
