// The receding-horizon planner of mpc.hpp, its plan: the settings' checks, the cost and
// its exact Jacobian, the projection onto the limits, Levenberg–Marquardt and the step.
// The model as the planner sees it is in mpc_model.cpp, the cold start and the inverse
// grid in mpc_cold_start.cpp, the barrier in mpc_barrier.cpp, the route past a cell in
// mpc_route.cpp.
#include "ubot/mpc.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
#include <stdexcept>
#include <string>

#include "mpc_internal.hpp"

namespace ubot {

using detail::kTwoPi;

namespace {
void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("MpcSettings: ") + what);
}
}  // namespace

void MpcSettings::validate() const {
  require(horizon >= 1 && horizon <= 1000, "horizon must be in [1, 1000] frames");
  require(std::isfinite(dt_s) && dt_s > 0, "dt_s must be > 0");
  require(std::isfinite(f_min_hz) && std::isfinite(f_max_hz) && f_min_hz > 0 && f_max_hz >= f_min_hz,
          "need 0 < f_min_hz <= f_max_hz");
  require(std::isfinite(df_max_hz) && df_max_hz > 0, "df_max_hz must be > 0");
  require(std::isfinite(dalpha_max_rad) && dalpha_max_rad > 0, "dalpha_max_rad must be > 0");
  require(std::isfinite(dalpha_max_near_cell_rad) && dalpha_max_near_cell_rad > 0, "dalpha_max_near_cell_rad must be > 0");
  require(std::isfinite(df_max_near_cell_hz) && df_max_near_cell_hz > 0, "df_max_near_cell_hz must be > 0");
  require(std::isfinite(f_model_hz) && f_model_hz >= 0, "f_model_hz must be >= 0");
  require(std::isfinite(w_pos) && w_pos > 0, "w_pos must be > 0");
  require(std::isfinite(w_terminal) && w_terminal >= 0, "w_terminal must be >= 0");
  require(std::isfinite(w_df) && w_df >= 0 && std::isfinite(w_dalpha) && w_dalpha >= 0, "w_df, w_dalpha must be >= 0");
  require(std::isfinite(kappa) && kappa >= 0, "kappa must be >= 0");
  require(std::isfinite(w_obs) && w_obs >= 0, "w_obs must be >= 0");
  require(std::isfinite(bot_radius_um) && bot_radius_um >= 0, "bot_radius_um must be >= 0");
  require(std::isfinite(n_sigma) && n_sigma >= 0, "n_sigma must be >= 0");
  require(std::isfinite(position_sigma_um) && position_sigma_um >= 0, "position_sigma_um must be >= 0");
  require(std::isfinite(diffusion_um2_s) && diffusion_um2_s >= 0, "diffusion_um2_s must be >= 0");
  require(std::isfinite(velocity_sigma_um_s) && velocity_sigma_um_s >= 0, "velocity_sigma_um_s must be >= 0");
  require(std::isfinite(delay_frames) && delay_frames >= 0 && delay_frames <= 100, "delay_frames must be in [0, 100]");
  require(std::isfinite(barrier_n_sigma) && barrier_n_sigma >= 0, "barrier_n_sigma must be >= 0");
  require(std::isfinite(barrier_rate) && barrier_rate >= 0 && barrier_rate <= 1, "barrier_rate must be in [0, 1]");
  require(iterations >= 1 && iterations <= 100, "iterations must be in [1, 100]");
  require(table_alpha >= 16 && table_alpha <= 1 << 16, "table_alpha must be in [16, 65536]");
  require(table_f >= 2 && table_f <= 4096, "table_f must be in [2, 4096]");
}

MpcPlanner::MpcPlanner(const MismatchModel& model, const MpcSettings& settings) : model_(model), s_(settings) {
  s_.validate();
  dalpha_limit_ = s_.dalpha_max_rad;
  df_limit_ = s_.df_max_hz;
  drift_ = model_.velocity(0.0, 0.0);  // field off: the drift alone
  const double f_ref = s_.f_model_hz > 0 ? s_.f_model_hz : 0.5 * (s_.f_min_hz + s_.f_max_hz);
  double sum = 0;
  for (int i = 0; i < 16; ++i) sum += (model_.velocity(detail::mpc_grid_alpha(i, 16), f_ref) - drift_).norm();
  a0_est_ = std::max(sum / 16 / f_ref, 1e-6);
  if (s_.kappa > 0) build_variance();
  if (s_.table) build_table();
  if (s_.global_candidate || s_.barrier_rate > 0) build_inverse();
  reset(0.0, f_ref);
}

void MpcPlanner::reset(double alpha_rad, double f_hz) {
  warm_ = false;
  route_obstacle_ = -1;
  detour_taken_ = false;
  free_start_ = !(f_hz > 0);  // coils off: the first command is not rate-limited from it
  prev_alpha_ = alpha_rad;
  prev_f_ = f_hz;
  u_.resize(2 * s_.horizon);
}

Eigen::MatrixX2d MpcPlanner::predict(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& bias,
                                     const Eigen::VectorXd& u) const {
  const int H = s_.horizon;
  if (bias.rows() != 1 && bias.rows() != H) throw std::invalid_argument("MpcPlanner: bias must have 1 or horizon rows");
  Eigen::MatrixX2d p(H + 1, 2);
  p.row(0) = p0.transpose();
  for (int k = 0; k < H; ++k) p.row(k + 1) = p.row(k) + s_.dt_s * (eval(u(2 * k), u(2 * k + 1)).v + bias_at(bias, k)).transpose();
  return p;
}

double MpcPlanner::cost(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                        const Eigen::VectorXd& u) const {
  Eigen::VectorXd g;
  Eigen::MatrixXd gn;
  return linearise(p0, ref, bias, u, g, gn);  // empty grad and gn: the value only
}

double MpcPlanner::linearise(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                             const Eigen::VectorXd& u, Eigen::VectorXd& grad, Eigen::MatrixXd& gn) const {
  const int H = s_.horizon, n = 2 * H;
  if (bias.rows() != 1 && bias.rows() != H) throw std::invalid_argument("MpcPlanner: bias must have 1 or horizon rows");
  if (ref.rows() != H || u.size() != n) throw std::invalid_argument("MpcPlanner: ref needs horizon rows and u 2 x horizon values");
  const bool want = grad.size() == n || gn.rows() == n;  // cost() passes empty ones: value only
  if (want) {
    grad.setZero(n);
    gn.setZero(n, n);
  }
  const double dt = s_.dt_s;
  // Jacobian of p_k w.r.t. u: dp_k/du_j = dt · dv_j for j < k; kept as the running sum.
  std::vector<Eigen::Matrix2d> B(H);
  Eigen::Vector2d p = p0;
  double J = 0;
  const double kv = s_.kappa * dt * dt;
  double a_prev = prev_alpha_, f_prev = prev_f_;
  for (int k = 0; k < H; ++k) {
    const double a = u(2 * k), f = u(2 * k + 1);
    const MpcEval e = eval(a, f);
    B[k] = dt * e.dv;
    p += dt * (e.v + bias_at(bias, k));
    // smoothness and variance: residuals on u_k (and u_{k−1}) only
    const bool tied = k > 0 || !free_start_;  // smoothness from the last command (none after coils off)
    const double da = tied ? a - a_prev : 0.0, df = tied ? f - f_prev : 0.0;
    J += s_.w_dalpha * da * da + s_.w_df * df * df + kv * e.var;
    if (want) {
      grad(2 * k) += 2 * s_.w_dalpha * da + kv * e.dvar(0);
      grad(2 * k + 1) += 2 * s_.w_df * df + kv * e.dvar(1);
      if (tied) {
        gn(2 * k, 2 * k) += s_.w_dalpha;
        gn(2 * k + 1, 2 * k + 1) += s_.w_df;
      }
      if (k > 0) {
        grad(2 * k - 2) -= 2 * s_.w_dalpha * da;
        grad(2 * k - 1) -= 2 * s_.w_df * df;
        gn(2 * k - 2, 2 * k - 2) += s_.w_dalpha;
        gn(2 * k - 1, 2 * k - 1) += s_.w_df;
        gn(2 * k, 2 * k - 2) -= s_.w_dalpha;
        gn(2 * k - 2, 2 * k) -= s_.w_dalpha;
        gn(2 * k + 1, 2 * k - 1) -= s_.w_df;
        gn(2 * k - 1, 2 * k + 1) -= s_.w_df;
      }
      if (kv > 0) {  // σ² ≈ a sum of squared residuals: its Gauss–Newton term from dσ = dσ²/(2σ)
        const double sig = std::sqrt(std::max(e.var, 1e-300));
        const Eigen::Vector2d ds = e.dvar / (2 * sig);
        gn.block<2, 2>(2 * k, 2 * k) += kv * ds * ds.transpose();
      }
    }
    a_prev = a;
    f_prev = f;
    // residuals on p_{k+1}: tracking and obstacles, each r = w·g(p), dr/du_j = w·∇g·B_j (j ≤ k)
    const int step = k + 1;
    const Eigen::Vector2d e_pos = p - ref.row(k).transpose();
    // the last step also stands for what follows the horizon: an error left there persists
    const double wp = step == H ? s_.w_pos * (1.0 + s_.w_terminal) : s_.w_pos;
    J += wp * e_pos.squaredNorm();
    // the barrier on the first step (barrier_rate): its margin per cell, set from p0 by step()
    const bool barrier = step == 1 && barrier_margin_.size() == obstacles_.size();
    const double w_bar = kBarrierWeight * s_.w_obs;
    if (!want) {
      for (size_t i = 0; i < obstacles_.size(); ++i) {
        const auto& o = obstacles_[i];
        const double d = (p - Eigen::Vector2d(o.x_um, o.y_um)).norm(), viol = margin_um(step, o) - d;
        if (viol > 0) J += s_.w_obs * viol * viol;
        const double vb = barrier ? barrier_margin_[i] - d : 0.0;
        if (vb > 0) J += w_bar * vb * vb;
      }
      continue;
    }
    // Gather G (m×2): the residual gradients w.r.t. p, and rv (m): the residuals.
    Eigen::Matrix<double, Eigen::Dynamic, 2> G(2 + 2 * obstacles_.size(), 2);
    Eigen::VectorXd rv(2 + 2 * obstacles_.size());
    int m = 0;
    const double sw = std::sqrt(wp);
    G.row(m) << sw, 0;
    rv(m++) = sw * e_pos(0);
    G.row(m) << 0, sw;
    rv(m++) = sw * e_pos(1);
    for (size_t i = 0; i < obstacles_.size(); ++i) {
      const auto& o = obstacles_[i];
      const Eigen::Vector2d dc = p - Eigen::Vector2d(o.x_um, o.y_um);
      const double d = dc.norm(), viol = margin_um(step, o) - d;
      const double vb = barrier ? barrier_margin_[i] - d : 0.0;
      if (viol <= 0 && vb <= 0) continue;
      const Eigen::Vector2d dir = d > 1e-12 ? Eigen::Vector2d(dc / d) : Eigen::Vector2d(1.0, 0.0);
      // one residual √w·(margin − d) per margin crossed: the soft one and the barrier's
      for (const auto& [w, v] : {std::pair<double, double>{s_.w_obs, viol}, {w_bar, vb}}) {
        if (v <= 0) continue;
        J += w * v * v;
        const double sq = std::sqrt(w);
        G.row(m) = -sq * dir.transpose();
        rv(m++) = sq * v;
      }
    }
    // A = G · [B_0 … B_k] (m × 2(k+1)); grad += 2 Aᵀ r; gn += Aᵀ A
    const int c = 2 * step;
    Eigen::MatrixXd A(m, c);
    for (int j = 0; j <= k; ++j) A.middleCols(2 * j, 2) = G.topRows(m) * B[j];
    grad.head(c) += 2 * A.transpose() * rv.head(m);
    gn.topLeftCorner(c, c).selfadjointView<Eigen::Lower>().rankUpdate(A.transpose());
  }
  if (want) gn.triangularView<Eigen::StrictlyUpper>() = gn.transpose().triangularView<Eigen::StrictlyUpper>();
  return J;
}

void MpcPlanner::project(Eigen::VectorXd& u) const {
  double a_prev = prev_alpha_, f_prev = prev_f_;
  for (int k = 0; k < s_.horizon; ++k) {
    double& a = u(2 * k);
    double& f = u(2 * k + 1);
    if (k == 0 && free_start_) {  // no last command: bounds only
      f = std::clamp(f, s_.f_min_hz, s_.f_max_hz);
      a_prev = a;
      f_prev = f;
      continue;
    }
    a = std::clamp(a, a_prev - dalpha_limit_, a_prev + dalpha_limit_);
    const double lo = std::max(s_.f_min_hz, f_prev - df_limit_), hi = std::min(s_.f_max_hz, f_prev + df_limit_);
    if (lo <= hi) {
      f = std::clamp(f, lo, hi);
    } else {
      f = f_prev > s_.f_max_hz ? lo : hi;  // out of bounds now: move toward them at the rate limit
    }
    a_prev = a;
    f_prev = f;
  }
}

double MpcPlanner::refine(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                          Eigen::VectorXd& u, int iters, int& done) const {
  const int n = 2 * s_.horizon;
  Eigen::VectorXd grad(n), trial(n);
  Eigen::MatrixXd gn(n, n);
  double J = linearise(p0, ref, bias, u, grad, gn);
  double lambda = 1e-3;
  done = 0;
  for (int it = 0; it < iters; ++it, ++done) {
    const double scale = gn.diagonal().maxCoeff();
    bool improved = false;
    for (int tries = 0; tries < 6 && !improved; ++tries) {
      Eigen::MatrixXd M = gn;
      M.diagonal().array() += lambda * (scale + 1e-12) + 1e-12;
      trial = u - M.llt().solve(0.5 * grad);
      project(trial);
      const double Jt = cost(p0, ref, bias, trial);
      if (Jt < J) {
        u = trial;
        improved = true;
        lambda = std::max(lambda * 0.3, 1e-7);
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
    const double J_old = J;
    J = linearise(p0, ref, bias, u, grad, gn);
    if (J_old - J < 1e-9 * (1 + J)) break;
  }
  return J;
}

MpcResult MpcPlanner::step(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias) {
  const int H = s_.horizon;
  if (ref.rows() != H) throw std::invalid_argument("MpcPlanner.step: ref must have horizon rows");
  if (bias.rows() != 1 && bias.rows() != H) throw std::invalid_argument("MpcPlanner.step: bias must have 1 or horizon rows");
  if (!p0.allFinite() || !ref.allFinite() || !bias.allFinite())
    throw std::invalid_argument("MpcPlanner.step: position, reference or bias is not finite");
  int iters = s_.iterations;
  set_barrier(p0);
  const int nearest = nearest_cell_on(ref);
  const bool near_cell = nearest >= 0;
  dalpha_limit_ = near_cell ? std::min(s_.dalpha_max_rad, s_.dalpha_max_near_cell_rad) : s_.dalpha_max_rad;
  df_limit_ = near_cell ? std::min(s_.df_max_hz, s_.df_max_near_cell_hz) : s_.df_max_hz;
  if (!warm_) {
    cold_start(p0, ref, bias, u_);
    iters *= 4;
  } else {  // shift the last plan by one frame
    for (int k = 0; k + 1 < H; ++k) u_.segment<2>(2 * k) = u_.segment<2>(2 * k + 2);
    project(u_);
  }
  int done = 0;
  double J = refine(p0, ref, bias, u_, iters, done);
  global_taken_ = false;
  if (s_.global_candidate && !near_cell) {
    Eigen::VectorXd cand;
    cold_start(p0, ref, bias, cand, true);
    int more = 0;
    const double Jc = refine(p0, ref, bias, cand, iters, more);
    done += more;
    if (Jc < J) {
      u_ = cand;
      J = Jc;
      global_taken_ = true;
    }
  }
  J = choose_route(p0, ref, bias, J, done, s_.detours ? nearest : -1);
  if (!barrier_margin_.empty()) {  // (empty: the solve's cost is cost()'s already)
    barrier_taken_ = keep_barrier(p0, ref, bias);
    barrier_margin_.clear();  // cost() and linearise() outside a step: without the barrier
    J = cost(p0, ref, bias, u_);  // of the plan returned, as cost() has it
  } else {
    barrier_taken_ = false;
  }
  warm_ = true;
  free_start_ = false;
  MpcResult r;
  r.alpha_rad = u_(0);
  r.f_hz = u_(1);
  r.cost = J;
  r.iterations = done;
  prev_alpha_ = r.alpha_rad;
  prev_f_ = r.f_hz;
  const double turns = std::round(prev_alpha_ / kTwoPi);  // keep the plan's headings near [−π, π]
  if (turns != 0) {
    for (int k = 0; k < H; ++k) u_(2 * k) -= kTwoPi * turns;
    prev_alpha_ -= kTwoPi * turns;
  }
  r.alpha_rad = prev_alpha_;
  return r;
}

}  // namespace ubot