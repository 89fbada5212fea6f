// The multi-bot planner: a grid of commands, the minimum-time linear program, separability.
#include "ubot/multibot.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace ubot {

namespace {

// One simplex phase on the tableau [B⁻¹A | B⁻¹b] (m × (ncols + 1)): minimise cᵀx over
// the columns allowed to enter; returns false if unbounded.
bool simplex_phase(Eigen::MatrixXd& tab, std::vector<int>& basis, const Eigen::VectorXd& c,
                   const std::vector<char>& may_enter, double tol, int& pivots) {
  const Eigen::Index m = tab.rows(), ncols = tab.cols() - 1;
  int degenerate = 0;
  const int max_pivots = 50 * static_cast<int>(m + ncols) + 100;
  for (int it = 0; it < max_pivots; ++it) {
    Eigen::VectorXd cb(m);
    for (Eigen::Index i = 0; i < m; ++i) cb(i) = c(basis[i]);
    const Eigen::RowVectorXd reduced = c.transpose() - cb.transpose() * tab.leftCols(ncols);
    const bool bland = degenerate > 10;
    Eigen::Index enter = -1;
    double best = -tol;
    for (Eigen::Index j = 0; j < ncols; ++j) {
      if (!may_enter[j] || reduced(j) >= -tol) continue;
      if (bland) {
        enter = j;
        break;
      }
      if (reduced(j) < best) {
        best = reduced(j);
        enter = j;
      }
    }
    if (enter < 0) return true;  // optimal
    Eigen::Index leave = -1;
    double ratio = std::numeric_limits<double>::infinity();
    for (Eigen::Index i = 0; i < m; ++i) {
      const double a = tab(i, enter);
      if (a <= tol) continue;
      const double r = tab(i, ncols) / a;
      if (r < ratio - 1e-14 || (r <= ratio + 1e-14 && leave >= 0 && basis[i] < basis[leave])) {
        ratio = r;
        leave = i;
      }
    }
    if (leave < 0) return false;  // unbounded
    degenerate = ratio <= tol ? degenerate + 1 : 0;
    tab.row(leave) /= tab(leave, enter);
    for (Eigen::Index i = 0; i < m; ++i)
      if (i != leave && tab(i, enter) != 0.0) tab.row(i) -= tab(i, enter) * tab.row(leave);
    basis[leave] = static_cast<int>(enter);
    ++pivots;
  }
  return true;  // iteration cap: the current vertex (never reached in the tests)
}

Eigen::Vector2d model_velocity(const MismatchModel& m, double alpha, double f) {
  if (f <= 0.0) return m.drift_hat_um_s;
  if (m.f_is_input()) return m.velocity(alpha, f);
  // a fixed-f model is scaled by eq. 2 (as the MPC does): (f/f0)(v(α, f0) − D̂) + D̂
  const double f0 = m.f_fixed_hz();
  return (f / f0) * (m.velocity(alpha, f0) - m.drift_hat_um_s) + m.drift_hat_um_s;
}

}  // namespace

LpResult solve_min_sum_lp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double tol) {
  const Eigen::Index m = A.rows(), n = A.cols();
  if (b.size() != m) throw std::invalid_argument("solve_min_sum_lp: b has " + std::to_string(b.size()) +
                                                 " rows, A has " + std::to_string(m));
  if (!A.allFinite() || !b.allFinite()) throw std::invalid_argument("solve_min_sum_lp: A or b is not finite");
  LpResult res;
  res.x = Eigen::VectorXd::Zero(n);
  // tableau [A I | b] with rows flipped so that b ≥ 0; artificials n..n+m−1 start basic
  Eigen::MatrixXd tab = Eigen::MatrixXd::Zero(m, n + m + 1);
  std::vector<int> basis(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    const double s = b(i) < 0 ? -1.0 : 1.0;
    tab.row(i).head(n) = s * A.row(i);
    tab(i, n + i) = 1.0;
    tab(i, n + m) = s * b(i);
    basis[i] = static_cast<int>(n + i);
  }
  const double scale = 1.0 + b.cwiseAbs().maxCoeff();
  std::vector<char> enter(n + m, 1);
  Eigen::VectorXd c1 = Eigen::VectorXd::Zero(n + m);
  c1.tail(m).setOnes();
  simplex_phase(tab, basis, c1, enter, tol, res.pivots);
  double art = 0.0;
  for (Eigen::Index i = 0; i < m; ++i)
    if (basis[i] >= n) art += tab(i, n + m);
  res.feasible = art <= 1e-7 * scale;
  if (res.feasible) {
    // drive the artificials out of the basis (a row with no original entry is redundant)
    for (Eigen::Index i = 0; i < m; ++i) {
      if (basis[i] < n) continue;
      Eigen::Index j = 0;
      tab.row(i).head(n).cwiseAbs().maxCoeff(&j);
      if (std::abs(tab(i, j)) <= tol) continue;
      tab.row(i) /= tab(i, j);
      for (Eigen::Index k = 0; k < m; ++k)
        if (k != i && tab(k, j) != 0.0) tab.row(k) -= tab(k, j) * tab.row(i);
      basis[i] = static_cast<int>(j);
      ++res.pivots;
    }
    std::fill(enter.begin() + n, enter.end(), 0);
    Eigen::VectorXd c2 = Eigen::VectorXd::Zero(n + m);
    c2.head(n).setOnes();
    simplex_phase(tab, basis, c2, enter, tol, res.pivots);
  }
  for (Eigen::Index i = 0; i < m; ++i)
    if (basis[i] < n) res.x(basis[i]) = std::max(0.0, tab(i, n + m));
  res.objective = res.x.sum();
  res.infeasibility = (A * res.x - b).cwiseAbs().sum();
  return res;
}

void MultiBotSettings::validate() const {
  auto bad = [](const std::string& what) { throw std::invalid_argument("MultiBotSettings: " + what); };
  if (!(dt_s > 0 && std::isfinite(dt_s))) bad("dt_s must be > 0");
  if (f_candidates_hz.empty()) bad("f_candidates_hz is empty: give the frequencies a plan may use");
  for (double f : f_candidates_hz)
    if (!(f > 0 && std::isfinite(f))) bad("f_candidates_hz: every frequency must be > 0, got " + std::to_string(f));
  if (headings < 4 || headings > 4096) bad("headings must be in [4, 4096]");
  if (!(hold_frames >= 0 && std::isfinite(hold_frames))) bad("hold_frames must be >= 0");
  if (!(n_sigma >= 0 && std::isfinite(n_sigma))) bad("n_sigma must be >= 0");
  if (!(separable_tol_um_s >= 0 && std::isfinite(separable_tol_um_s))) bad("separable_tol_um_s must be >= 0");
}

MultiBotPlanner::MultiBotPlanner(std::vector<MismatchModel> models, const MultiBotSettings& settings)
    : models_(std::move(models)), s_(settings) {
  s_.validate();
  if (models_.size() < 2) throw std::invalid_argument("MultiBotPlanner: need at least two models");
  const int nf = static_cast<int>(s_.f_candidates_hz.size());
  const int ncmd = nf * s_.headings + (s_.allow_off ? 1 : 0);
  const int rows = 2 * n_bots();
  alpha_.resize(ncmd);
  f_.resize(ncmd);
  V_.resize(rows, ncmd);
  S_.setZero(rows, ncmd);
  int j = 0;
  for (int q = 0; q < nf; ++q)
    for (int h = 0; h < s_.headings; ++h, ++j) {
      alpha_(j) = -M_PI + 2.0 * M_PI * h / s_.headings;
      f_(j) = s_.f_candidates_hz[q];
    }
  if (s_.allow_off) {
    alpha_(j) = 0.0;
    f_(j) = 0.0;
  }
  for (int i = 0; i < n_bots(); ++i) {
    const MismatchModel& m = models_[i];
    const bool std_ok = m.has_std();
    for (int k = 0; k < ncmd; ++k) {
      V_.block<2, 1>(2 * i, k) = model_velocity(m, alpha_(k), f_(k));
      if (std_ok && f_(k) > 0) {
        const double fq = m.f_is_input() ? f_(k) : m.f_fixed_hz();
        const double scale = m.f_is_input() ? 1.0 : f_(k) / fq;
        S_.block<2, 1>(2 * i, k) = scale * m.std_latent(alpha_(k), fq);
      }
    }
  }
  if (!V_.allFinite()) throw std::invalid_argument("MultiBotPlanner: a model gives a velocity that is not finite");
}

LpResult MultiBotPlanner::plan(const Eigen::MatrixX2d& positions_um, const Eigen::MatrixX2d& goals_um) const {
  if (positions_um.rows() != n_bots() || goals_um.rows() != n_bots())
    throw std::invalid_argument("MultiBotPlanner: need " + std::to_string(n_bots()) + " positions and goals, got " +
                                std::to_string(positions_um.rows()) + " and " + std::to_string(goals_um.rows()));
  Eigen::VectorXd d(2 * n_bots());
  for (int i = 0; i < n_bots(); ++i) d.segment<2>(2 * i) = (goals_um.row(i) - positions_um.row(i)).transpose();
  return solve_min_sum_lp(V_, d);
}

MultiBotStep MultiBotPlanner::step(const Eigen::MatrixX2d& positions_um, const Eigen::MatrixX2d& goals_um) {
  const LpResult lp = plan(positions_um, goals_um);
  MultiBotStep out;
  out.feasible = lp.feasible;
  out.pivots = lp.pivots;
  out.time_to_goal_s = lp.objective;
  out.residual_um = lp.feasible ? 0.0 : lp.infeasibility;
  out.commands = static_cast<int>((lp.x.array() > 0).count());
  int col = -1;
  if (last_ >= 0 && lp.x(last_) >= s_.hold_frames * s_.dt_s) {
    col = last_;
  } else if (lp.x.size() && lp.x.maxCoeff() > 0) {
    Eigen::Index k;
    lp.x.maxCoeff(&k);
    col = static_cast<int>(k);
  }
  last_ = col;
  out.column = col;
  if (col >= 0) {
    out.alpha_rad = alpha_(col);
    out.f_hz = f_(col);
    out.hold_s = lp.x(col);
  }
  return out;
}

Separability MultiBotPlanner::separability(int i, int j) const {
  if (i < 0 || j < 0 || i >= n_bots() || j >= n_bots() || i == j)
    throw std::invalid_argument("separability: need two different bots in [0, " + std::to_string(n_bots()) + ")");
  // columns with the field on: v_j = ρ v_i + c, least squares in (ρ, c_x, c_y)
  std::vector<int> cols;
  for (int k = 0; k < n_commands(); ++k)
    if (f_(k) > 0) cols.push_back(k);
  const int n = static_cast<int>(cols.size());
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(2 * n, 3);
  Eigen::VectorXd y(2 * n);
  for (int r = 0; r < n; ++r) {
    const int k = cols[r];
    for (int ax = 0; ax < 2; ++ax) {
      X(2 * r + ax, 0) = V_(2 * i + ax, k);
      X(2 * r + ax, 1 + ax) = 1.0;
      y(2 * r + ax) = V_(2 * j + ax, k);
    }
  }
  const Eigen::Vector3d beta = X.colPivHouseholderQr().solve(y);
  Separability out;
  out.ratio = beta(0);
  out.offset_um_s = beta.tail<2>();
  // Every column's residual, its std and their excess, once: the loop below reads each
  // column's twice more, as a neighbour.
  Eigen::VectorXd res_norm(n), sd(n), excess(n);
  for (int r = 0; r < n; ++r) {
    const int k = cols[r];
    res_norm(r) = (V_.block<2, 1>(2 * j, k) - out.ratio * V_.block<2, 1>(2 * i, k) - out.offset_um_s).norm();
    sd(r) = std::sqrt(S_.block<2, 1>(2 * j, k).squaredNorm() + out.ratio * out.ratio * S_.block<2, 1>(2 * i, k).squaredNorm());
    excess(r) = res_norm(r) - s_.n_sigma * sd(r);
  }
  // A difference counts only where it holds at the neighbouring headings too: a bot rolls at
  // a heading smeared by the lag over the commands it was sent, so a feature narrower than
  // the grid step (a model's step-out cusp at one heading) is not a lever the planner has.
  // The columns with the field on are whole rows of headings, one per frequency, in order.
  const int h_count = s_.headings;
  out.max_excess_um_s = -std::numeric_limits<double>::infinity();
  for (int r = 0; r < n; ++r) {
    const int row = r / h_count, h = r % h_count;
    const double held = std::min({excess(r), excess(row * h_count + (h + h_count - 1) % h_count),
                                  excess(row * h_count + (h + 1) % h_count)});
    if (held > out.max_excess_um_s) {
      out.max_excess_um_s = held;
      out.residual_um_s = res_norm(r);
      out.std_um_s = sd(r);
      out.alpha_rad = alpha_(cols[r]);
      out.f_hz = f_(cols[r]);
    }
  }
  out.separable = out.max_excess_um_s > s_.separable_tol_um_s;
  return out;
}

}  // namespace ubot
