// The heading problem of eq. 14: the global minimum over alpha in [-pi, pi) of
//   J(a) = |a0_hat f [cos a, sin a] + D_hat + mu(a, f) - v_d|^2 + kappa (sx^2 + sy^2)(a),
// with f fixed (the paper), and over (alpha, f) in [-pi, pi) x [f_min, f_max] (f free).
//
// Bracket: J is evaluated on a table of headings much finer than the GP's length scale
// (built once per solver); every grid local minimum that could hold the global one (its
// grid value is within the largest dip J can make between grid points) is polished by a
// safeguarded Newton iteration on the exact GP (exact path) or on a Fourier series of it
// (fast path, its error against the exact sum measured when the solver is built).
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "ubot/axis_at_fixed_f.hpp"
#include "ubot/fourier_series.hpp"
#include "ubot/free_frequency_solver.hpp"
#include "ubot/mismatch_model.hpp"
#include "ubot/solver_common.hpp"

namespace ubot {

class HeadingSolver {
 public:
  enum class Path { kExact, kFast };
  // `grid` = 0 picks a grid from the length scales; `model` must outlive the solver.
  HeadingSolver(const MismatchModel& model, double f_hz, double kappa = 0.0, Path path = Path::kExact, int grid = 0);

  SolveResult solve(double vdx, double vdy) const;
  // J at one heading by this solver's path (exact: the GP sums; fast: the series).
  double cost(double alpha, double vdx, double vdy) const;
  // Max |series - exact| over check headings between the fit samples, µm/s (and µm²/s²
  // for the variance), measured when the solver was built; infinity on the exact path of
  // a model with a grey-box prior mean (its series is built on the fast path only).
  double fast_mean_error() const { return fast_mean_error_; }
  double fast_var_error() const { return fast_var_error_; }
  int fourier_terms() const { return static_cast<int>(px_.a.size()); }
  int grid_size() const { return static_cast<int>(grid_alpha_.size()); }
  int exact_terms() const { return axes_.empty() ? 0 : static_cast<int>(axes_[0].size()); }
  double f_hz() const { return f_hz_; }

 private:
  const MismatchModel* model_;
  double f_hz_, kappa_;
  Path path_;
  std::vector<AxisAtFixedF> axes_;       // exact mean at this f, x and y
  FourierSeries px_, py_, var_;          // fast path: P(a) = v(a) without v_d, and sx^2 + sy^2
  Eigen::ArrayXd grid_alpha_, grid_px_, grid_py_, grid_pen_;
  double step_ = 0.0;
  double max_dp_ = 0.0, max_d2p_ = 0.0, max_dpen2_ = 0.0;  // bounds of |P'|, |P''|, |pen''|
  double fast_mean_error_ = 0.0, fast_var_error_ = 0.0;
  bool exact_prior_ = false;  // the model's grey-box prior mean, evaluated exactly (exact path)
  static constexpr int kPriorSamples = 4096;    // the fast path's series of it: samples

  Eigen::Vector2d prior(double alpha) const;  // its share of mu at this f (0 without one)

  // P, P', P'' (velocity without v_d) and pen, pen', pen'' at alpha by this path.
  void eval(Path path, double alpha, Eigen::Vector2d& p, Eigen::Vector2d& p1, Eigen::Vector2d& p2, double& pen,
            double& pen1, double& pen2) const;
  double exact_penalty(double alpha) const;
  double polish(Path path, double lo, double hi, double x0, double vdx, double vdy, double& x_best,
                Eigen::Vector2d& v_at) const;
};

}  // namespace ubot
