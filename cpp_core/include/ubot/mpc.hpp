// Receding-horizon planner on the learned model (docs/planner.md).
//
// State: the bot's position p (µm, camera frame). Dynamics over H frames of dt_s:
//   p_{k+1} = p_k + dt · (v(α_k, f_k) + b_k),
// v the learned model's mean (MismatchModel::velocity_derivs; a fixed-f model is scaled
// by eq. 2, v(α, f) = (f/f0)·(v(α, f0) − D̂) + D̂), b_k a velocity bias the caller estimates.
// Cost, over the plan u = [α_0, f_0, …, α_{H−1}, f_{H−1}]:
//   Σ_k w_pos |p_k − r_k|² + w_terminal·w_pos |p_H − r_H|²   (k = 1..H, tracking)
// + Σ_k κ dt² |σ(α_k, f_k)|²                                (the model's latent variance)
// + Σ_k w_df (f_k − f_{k−1})² + w_dalpha (α_k − α_{k−1})²   (smoothness, from the last command)
// + Σ_k Σ_o w_obs · max(0, m_{k,o} − |p_k − c_o|)²          (obstacles, soft)
// with the margin m_{k,o} = R_o + bot radius + n_sigma · sqrt(σ_track² + 2 D t_k + (σ_v t_c)²),
// t_k = (k + delay_frames)·dt the time since the last measurement, σ_v the model's velocity
// error and t_c = (1 + delay_frames)·dt the time before a re-plan can correct it.
// Hard constraints, kept by projection after every step: f_min ≤ f_k ≤ f_max,
// |f_k − f_{k−1}| ≤ df_max, |α_k − α_{k−1}| ≤ dalpha_max.
// Method: Levenberg–Marquardt (Gauss–Newton) on the exact residual Jacobian, warm-started
// from the previous plan shifted by one frame, beside a plan from the model's global
// inverse (global_candidate), the cheaper kept; near a cell on the reference, the side to
// pass it on is chosen by a top-speed pursuit of each side's detour (detours).  The library holds no pybind11 code.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "ubot/mismatch_model.hpp"

namespace ubot {

struct MpcSettings {
  int horizon = 30;              // frames
  double dt_s = 1.0 / 30.0;      // frame interval
  double f_min_hz = 1.0, f_max_hz = 20.0;
  // Rate limits per frame: loose, because on a rig where several (α, f) give one velocity
  // the best command jumps between them (the bot follows a new field within a few ms).
  double df_max_hz = 5.0;        // per frame
  double dalpha_max_rad = 3.2;   // per frame (> π: any heading)
  // per frame while a cell is on the reference: successive plans must keep to one side of it,
  // which commands free to swing far each frame do not
  double dalpha_max_near_cell_rad = 0.6;
  double df_max_near_cell_hz = 0.5;
  double f_model_hz = 0.0;       // > 0: a fixed-f model learned at this f (scaled by eq. 2); 0: f is an input
  double w_pos = 1.0;            // per µm²
  double w_terminal = 10.0;      // the last step's tracking weighs (1 + w_terminal)·w_pos: the error left after the horizon
  double w_df = 2e-3;            // µm² per Hz²
  double w_dalpha = 2e-2;        // µm² per rad²
  double kappa = 0.0;            // eq. 14's κ: weight of σ² (µm²/s²) against velocity error²
  double w_obs = 3e3;            // per µm² of margin violated
  double bot_radius_um = 12.0;
  // margin: this many position std beyond the radii (at 2, a 2 µm bot riding the margin
  // crosses it by Brownian motion alone)
  double n_sigma = 3.0;
  double position_sigma_um = 0.1;  // position uncertainty now (tracking)
  double diffusion_um2_s = 0.02;   // Brownian growth of it along the horizon (a 24 µm bot's D)
  double velocity_sigma_um_s = 4.0;  // the model's velocity error std: the position std grows by it × time
  double delay_frames = 0.0;       // p0 is a prediction this far ahead of the measurement (commands in flight)
  int iterations = 6;              // LM iterations per warm-started frame (and per candidate; ×4 from cold)
  bool detours = true;             // choose the side of the nearest cell on the reference by a top-speed pursuit of each
  // Each frame also refine a plan seeded by the model's global inverse along the reference
  // (the nearest of a grid of (α, f) to each frame's needed velocity), keep the cheaper: on
  // a rig where several (α, f) give one velocity, the warm plan alone stays on its branch.
  // Not near a cell on the reference, where the route past it decides (detours).
  bool global_candidate = true;
  // A hard edge to the soft margin cost, on the first command: the clearance h of the model's
  // next position from each cell's barrier margin (the radii and barrier_n_sigma position
  // std) may shrink by at most this share per frame (a discrete control-barrier condition
  // h₁ ≥ (1 − rate)·h₀; inside the margin, h₀ < 0, it must grow).  It enters the solve as a
  // stiff residual on the first planned position (kBarrierWeight × w_obs); a first command
  // that still breaks it is replaced by an inverse-grid node that keeps it (keep_barrier).
  // A plan far behind its reference otherwise cuts through a margin whose cost its
  // tracking outweighs.  0: off.
  double barrier_rate = 0.7;
  double barrier_n_sigma = 2.0;  // the barrier's margin: the radii and this many std of the margin's σ (n_sigma's for the cost)
  // The model's mean as a cubic Hermite table on its exact values and derivatives (α
  // periodic, and f when it is an input): O(1) per evaluation whatever the model's size.
  bool table = true;
  int table_alpha = 1024, table_f = 24;
  void validate() const;           // throws std::invalid_argument naming the setting
};

struct MpcObstacle {
  double x_um = 0, y_um = 0, radius_um = 0;
};

// The model as the planner sees it: velocity and its Jacobian in (α, f); σ² and its gradient.
struct MpcEval {
  Eigen::Vector2d v;
  Eigen::Matrix2d dv;        // columns d/dα, d/df
  double var = 0;            // |σ|², (µm/s)²
  Eigen::Vector2d dvar;      // d/dα, d/df
};

struct MpcResult {
  double alpha_rad = 0, f_hz = 0, cost = 0;
  int iterations = 0;
};

class MpcPlanner {
 public:
  MpcPlanner(const MismatchModel& model, const MpcSettings& settings);

  const MpcSettings& settings() const { return s_; }
  void set_obstacles(std::vector<MpcObstacle> obstacles) {
    obstacles_ = std::move(obstacles);
    barrier_margin_.clear();
  }
  const std::vector<MpcObstacle>& obstacles() const { return obstacles_; }
  // Forget the plan: the next step starts cold, from (alpha, f) as the last command; f <= 0
  // (coils off) leaves the first command free of the rate limits and the smoothness cost.
  void reset(double alpha_rad, double f_hz);

  // One frame: position now p0 (µm), reference r_1..r_H (H×2 µm), velocity bias (µm/s; one
  // row for all frames, or one per frame).
  // Returns the first command of the optimised plan (α not wrapped: the plan's own).
  MpcResult step(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias);

  // The pieces, public for the tests and the bindings.
  MpcEval eval(double alpha_rad, double f_hz) const;
  double cost(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
              const Eigen::VectorXd& u) const;
  // Exact gradient of cost() (2·Jᵀr) and the Gauss–Newton matrix JᵀJ.
  double linearise(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                   const Eigen::VectorXd& u, Eigen::VectorXd& grad, Eigen::MatrixXd& gn) const;
  Eigen::MatrixX2d predict(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& bias, const Eigen::VectorXd& u) const;
  void project(Eigen::VectorXd& u) const;  // onto the bounds and rate limits, from the last command
  // The barrier's condition on the first planned position, per cell, from p0: cost() and
  // linearise() include it until the next step() ends (step() sets it itself).
  void set_barrier(const Eigen::Vector2d& p0);
  const Eigen::VectorXd& plan() const { return u_; }
  double last_alpha_rad() const { return prev_alpha_; }
  double last_f_hz() const { return prev_f_; }
  // The route past the nearest cell on the reference: its index (−1: none), the turn chosen
  // about it; and whether the last step restarted the plan on the chosen route.
  int route_obstacle() const { return route_obstacle_; }
  int route_side() const { return route_turn_; }  // +1: past the cell counter-clockwise, −1: clockwise
  bool detour_taken() const { return detour_taken_; }
  // Whether the last step's plan came from the global-inverse candidate.
  bool global_taken() const { return global_taken_; }
  // Whether the barrier's grid step (keep_barrier) replaced the last step's first command.
  bool barrier_taken() const { return barrier_taken_; }

 private:
  // A plan along the reference: each frame's command for the velocity that reaches the next
  // reference point, by eq. 7 or (grid) the nearest node of the model's inverse grid.
  void cold_start(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                  Eigen::VectorXd& u, bool grid = false) const;
  void build_inverse();
  Eigen::Index inverse_node(const Eigen::Vector2d& v) const;  // the inverse grid's node nearest to velocity v
  // The barrier's grid step on u_'s first command (barrier_rate); true: it was replaced.
  bool keep_barrier(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias);
  // The reference pushed out of obstacle o's margin on one side (+1 left of its chord, −1
  // right); false when the reference keeps clear of o.
  bool detour_reference(const Eigen::MatrixX2d& ref, const MpcObstacle& o, int side, Eigen::MatrixX2d& guide) const;
  // Levenberg–Marquardt from u (in place), at most iters steps; returns the cost.
  // The route past cell `nearest`, the one the reference crosses (nearest_cell_on; −1:
  // none; mpc_route.cpp): may restart the plan u_ on the chosen side; returns the plan's cost.
  double choose_route(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                      double J, int& done, int nearest);
  // The cell whose margin the reference comes nearest (within 1 µm of it or inside) over
  // the horizon; −1: none.
  int nearest_cell_on(const Eigen::MatrixX2d& ref) const;
  // Tracking cost of a point pursuing guide (H×2) at the bot's top speed from p0.
  double pursuit_cost(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& guide) const;
  double refine(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                Eigen::VectorXd& u, int iters, int& done) const;
  // the bias of planned frame k: one row for all frames, or one per frame
  static Eigen::Vector2d bias_at(const Eigen::MatrixX2d& bias, int k) { return bias.row(bias.rows() == 1 ? 0 : k).transpose(); }
  double margin_um(int k, const MpcObstacle& o) const;  // with n_sigma
  double margin_um(int k, const MpcObstacle& o, double n_sigma) const;

  MismatchModel model_;
  MpcSettings s_;
  std::vector<MpcObstacle> obstacles_;
  // v table: per node (α_i, f_j) the columns v, dv/dα, dv/df, d²v/dαdf (2 rows each)
  std::vector<Eigen::Matrix<double, 2, 4>> vtab_;
  int tab_na_ = 0, tab_nf_ = 0;
  void build_table();
  void build_variance();  // var_tab_ (kappa > 0)
  MpcEval eval_model(double alpha_rad, double f_hz) const;  // v and dv only
  MpcEval eval_table(double alpha_rad, double f_hz) const;
  Eigen::Vector2d drift_;   // D̂ = v(·, f = 0)
  double a0_est_ = 1.0;     // µm per turn, for the cold start
  // σ² table over α (fixed-f) or α × f (f input), periodic cubic in α, linear in f
  int n_alpha_ = 0, n_f_ = 0;
  Eigen::MatrixXd var_tab_;  // n_alpha × n_f
  Eigen::VectorXd u_;
  bool warm_ = false, free_start_ = false;
  bool detour_taken_ = false, global_taken_ = false, barrier_taken_ = false;
  double dalpha_limit_ = 0.6, df_limit_ = 1.0;  // this step's rate limits (the settings', or the near-cell ones)
  Eigen::MatrixX2d inv_v_;  // the inverse grid: the model's velocity at each node ...
  Eigen::MatrixX2d inv_u_;  // ... (α, f)
  int route_obstacle_ = -1, route_side_ = 0;  // the cell whose side is chosen (−1: none), and the detour (0: +1, 1: −1 of its chord)
  int route_turn_ = 1;  // the chosen route's turn about the cell: +1 counter-clockwise, −1 clockwise
  double prev_alpha_ = 0, prev_f_ = 0;
  // this step's barrier margin per cell, for the first planned position (empty: none)
  std::vector<double> barrier_margin_;
  static constexpr double kBarrierWeight = 30.0;  // the barrier's weight in the solve, × w_obs
};

}  // namespace ubot
