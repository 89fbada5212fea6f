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
#include <string>
#include <vector>

#include "ubot/mismatch_model.hpp"

namespace ubot {

enum class SolveStatus { kOk = 0, kNonFiniteInput = 1, kOutOfRange = 2 };
const char* solve_status_name(SolveStatus s);

struct SolveResult {
  SolveStatus status = SolveStatus::kOk;
  double alpha_rad = 0.0;
  double f_hz = 0.0;
  double cost = 0.0;                               // J at the solution, µm²/s²
  Eigen::Vector2d v_pred = Eigen::Vector2d::Zero();  // learned-model velocity there, µm/s
  int polished = 0;                                // brackets polished
};

// A trigonometric series g(a) = c0 + sum_k (a_k cos ka + b_k sin ka).
struct FourierSeries {
  double c0 = 0.0;
  Eigen::VectorXd a, b;  // k = 1..K
  // Value and derivatives along a.
  void eval(double alpha, double& g, double& g1, double& g2) const;
  void eval(double cos_alpha, double sin_alpha, double& g, double& g1, double& g2) const;
  double value(double alpha) const;
};

// One GP axis with f fixed, in the form exp(-A(a)) * sum_i w_i exp(cos a u_i + sin a w_i - z_i):
// the exact posterior mean and its first two alpha derivatives in one pass over N.
class AxisAtFixedF {
 public:
  AxisAtFixedF() = default;
  AxisAtFixedF(const GpAxis& gp, const FeatureMap& fm, double f_hz);
  void eval(double alpha, double& m, double& m1, double& m2) const;
  double value(double alpha) const;
  Eigen::Index size() const { return u_.size(); }  // support points after merging duplicates

 private:
  Eigen::ArrayXd u_, w_, u2_, w2_, uw_, lz_;  // lz_ = log(|weight|) - z, with the weight's sign in sgn_
  Eigen::ArrayXd sgn_;
  double p0_ = 0, p1_ = 0, y_mean_ = 0;  // A(a) = (cos^2 a / l0^2 + sin^2 a / l1^2) / 2
};

class HeadingSolver {
 public:
  enum class Path { kExact, kFast };
  // `grid` = 0 picks a grid from the length scales; `model` must outlive the solver.
  HeadingSolver(const MismatchModel& model, double f_hz, double kappa = 0.0, Path path = Path::kExact, int grid = 0);

  SolveResult solve(double vdx, double vdy) const;
  // J at one heading by this solver's path (exact: the GP sums; fast: the series).
  double cost(double alpha, double vdx, double vdy) const;
  // Max |series - exact| over check headings between the fit samples, µm/s (and µm²/s²
  // for the variance), measured when the solver was built.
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

  // P, P', P'' (velocity without v_d) and pen, pen', pen'' at alpha by this path.
  void eval(Path path, double alpha, Eigen::Vector2d& p, Eigen::Vector2d& p1, Eigen::Vector2d& p2, double& pen,
            double& pen1, double& pen2) const;
  double exact_penalty(double alpha) const;
  double polish(Path path, double lo, double hi, double x0, double vdx, double vdy, double& x_best,
                Eigen::Vector2d& v_at) const;
};

// (alpha, f) jointly: the paper's future work. The model must have f as an input.
class FreeFrequencySolver {
 public:
  FreeFrequencySolver(const MismatchModel& model, double f_min_hz, double f_max_hz, int grid_alpha = 0,
                      int grid_f = 0);
  SolveResult solve(double vdx, double vdy) const;
  double cost(double alpha, double f, double vdx, double vdy) const;
  double f_min_hz() const { return f_min_; }
  double f_max_hz() const { return f_max_; }

 private:
  const MismatchModel* model_;
  double f_min_, f_max_;
  int ga_, gf_;
  Eigen::ArrayXd px_, py_;  // (ga x gf) velocity table, row-major by f then alpha
  double polish(double a0, double f0, double vdx, double vdy, double& a_out, double& f_out,
                Eigen::Vector2d& v_out) const;
};

// Grid size for a model's alpha length scale (rad): >= 10 points per length scale.
int default_grid_size(const MismatchModel& model);

}  // namespace ubot
