// Several bots under one field: the minimum-time plan to their goals (docs/multibot.md).
//
// Every bot i feels the same command c = (α, f) and moves at its learned mean velocity
// v_i(c) (MismatchModel::velocity: â0·f·[cos α, sin α] + D̂ + μ(α, f); coils off: D̂).
// The velocities do not depend on where the bots are, so a schedule that holds command
// c_j for T_j seconds moves the stack of positions P = [p_1; …; p_N] by Σ_j T_j V(c_j),
// V(c) = [v_1(c); …; v_N(c)] ∈ R^{2N}, whatever the order.  On a grid of commands
// (headings × candidate frequencies, and coils off) the fastest schedule from P to the
// goals G is then the linear program
//     minimise Σ_j T_j   subject to   Σ_j T_j V_j = G − P,   T ≥ 0,
// exactly (order-free, chattering included).  A basic optimum holds at most 2N commands.
// Each frame the plan is solved again from the tracked positions (feedback), and the
// command applied is the one the last frame applied while the new plan still gives it at
// least `hold_frames` frames, else the plan's longest one.  When G − P lies outside the
// cone of the V_j (bots the models cannot tell apart), phase I's least-L1 schedule is used
// and `feasible` is false.
//
// Separability of a pair (i, j): fit v_j ≈ ρ v_i + c over the grid (ρ a scalar, c a
// constant vector: equal bots, or bots that differ only in a0, fit exactly with the drift
// in c).  The pair can be separated only where the residual exceeds the models' own
// uncertainty, n_sigma · sqrt(σ_j² + ρ² σ_i²) (std_latent, both axes).
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "ubot/mismatch_model.hpp"

namespace ubot {

// min 1ᵀx  s.t.  A x = b, x ≥ 0  (A: m × n, small m), by a dense two-phase simplex
// (Dantzig's rule, Bland's after degenerate pivots).  Infeasible: the phase-I optimum,
// i.e. the x ≥ 0 with the least Σ|A x − b|, with feasible = false.
struct LpResult {
  Eigen::VectorXd x;
  double objective = 0.0;      // Σ x
  double infeasibility = 0.0;  // Σ |A x − b| at the result
  bool feasible = false;
  int pivots = 0;
};
LpResult solve_min_sum_lp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double tol = 1e-9);

struct MultiBotSettings {
  double dt_s = 1.0 / 30.0;
  std::vector<double> f_candidates_hz;  // frequencies a plan may use (Hz > 0)
  int headings = 120;                   // heading grid per frequency, over [−π, π)
  bool allow_off = true;                // coils off (every bot drifts at its D̂) is a command too
  double hold_frames = 0.5;             // keep the last command while the plan gives it this long
  double n_sigma = 2.0;                 // separability: residual beyond this many std
  double separable_tol_um_s = 0.5;      // ... and beyond this absolute margin
  void validate() const;                // throws std::invalid_argument naming the setting
};

struct MultiBotStep {
  double alpha_rad = 0.0, f_hz = 0.0;
  int column = -1;                // the grid command applied (−1: none, all at their goals)
  double time_to_goal_s = 0.0;    // the plan's Σ T (s)
  double hold_s = 0.0;            // how long the plan holds the applied command
  double residual_um = 0.0;       // Σ|Σ T V − (G − P)| (0 when feasible)
  bool feasible = false;
  int commands = 0;               // commands with T > 0 in the plan
  int pivots = 0;
};

struct Separability {
  double ratio = 0.0;               // ρ of v_j ≈ ρ v_i + c
  Eigen::Vector2d offset_um_s = Eigen::Vector2d::Zero();  // c
  double max_excess_um_s = 0.0;     // max over the grid of |residual| − n_sigma·std, as held by both neighbours
  double residual_um_s = 0.0;       // |residual| there
  double std_um_s = 0.0;            // sqrt(σ_j² + ρ² σ_i²) there
  double alpha_rad = 0.0, f_hz = 0.0;  // where
  bool separable = false;
};

class MultiBotPlanner {
 public:
  MultiBotPlanner(std::vector<MismatchModel> models, const MultiBotSettings& settings);

  const MultiBotSettings& settings() const { return s_; }
  int n_bots() const { return static_cast<int>(models_.size()); }
  int n_commands() const { return static_cast<int>(alpha_.size()); }
  // The grid: command j is (alpha(j), f(j)); its velocities V_j (column j, 2N rows, µm/s).
  const Eigen::VectorXd& alpha_grid() const { return alpha_; }
  const Eigen::VectorXd& f_grid() const { return f_; }
  const Eigen::MatrixXd& velocities() const { return V_; }
  // Model stds (2N × n_commands): per bot and axis, std_latent (0 where the model has none).
  const Eigen::MatrixXd& stds() const { return S_; }

  // The plan from positions P (N × 2 µm) to goals G (N × 2 µm): durations T (s) per command.
  LpResult plan(const Eigen::MatrixX2d& positions_um, const Eigen::MatrixX2d& goals_um) const;
  // One frame: plan, then the command to apply (see the header comment).
  MultiBotStep step(const Eigen::MatrixX2d& positions_um, const Eigen::MatrixX2d& goals_um);
  void reset() { last_ = -1; }
  Separability separability(int i, int j) const;

 private:
  std::vector<MismatchModel> models_;
  MultiBotSettings s_;
  Eigen::VectorXd alpha_, f_;
  Eigen::MatrixXd V_, S_;
  int last_ = -1;
};

}  // namespace ubot
