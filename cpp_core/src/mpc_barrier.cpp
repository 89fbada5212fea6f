// The planner's cell margins and the barrier on its first command (mpc.hpp, barrier_rate):
// a discrete control-barrier condition on the model's next position, kept in the solve as a
// stiff residual and, where the solve breaks it, by a step to a grid command that keeps it.
#include <algorithm>
#include <cmath>
#include <vector>

#include "mpc_internal.hpp"
#include "ubot/mpc.hpp"

namespace ubot {

using detail::kTwoPi;

double MpcPlanner::margin_um(int k, const MpcObstacle& o) const { return margin_um(k, o, s_.n_sigma); }

double MpcPlanner::margin_um(int k, const MpcObstacle& o, double n_sigma) const {
  // p0 is already a prediction delay_frames ahead (the commands in flight): the spread grows
  // from the last measurement.  The model's velocity error counts over the frames no re-plan
  // can correct (those in flight and the next), not over the whole horizon: the loop is closed.
  const double tk = (k + s_.delay_frames) * s_.dt_s, sv = s_.velocity_sigma_um_s * (1 + s_.delay_frames) * s_.dt_s;
  const double sig = std::sqrt(s_.position_sigma_um * s_.position_sigma_um + 2.0 * s_.diffusion_um2_s * tk + sv * sv);
  return o.radius_um + s_.bot_radius_um + n_sigma * sig;
}

void MpcPlanner::set_barrier(const Eigen::Vector2d& p0) {
  // per cell, h1 >= (1 − rate)·h0 with h = d − m_b is d1 >= m_b + (1 − rate)·(d0 − m_b)
  barrier_margin_.clear();
  if (s_.barrier_rate <= 0) return;
  for (const auto& o : obstacles_) {
    const double mb = margin_um(1, o, s_.barrier_n_sigma), d0 = (p0 - Eigen::Vector2d(o.x_um, o.y_um)).norm();
    barrier_margin_.push_back(mb + (1.0 - s_.barrier_rate) * (d0 - mb));
  }
}

bool MpcPlanner::keep_barrier(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias) {
  if (barrier_margin_.empty() || barrier_margin_.size() != obstacles_.size()) return false;
  const Eigen::Vector2d b0 = bias.row(0).transpose();
  // the slack of the position after velocity v: ≥ 0 where every cell's condition holds
  auto slack = [&](const Eigen::Vector2d& v) {
    const Eigen::Vector2d p1 = p0 + s_.dt_s * (v + b0);
    double h = 1e300;
    for (size_t i = 0; i < obstacles_.size(); ++i)
      h = std::min(h, (p1 - Eigen::Vector2d(obstacles_[i].x_um, obstacles_[i].y_um)).norm() - barrier_margin_[i]);
    return h;
  };
  const Eigen::Vector2d v_plan = eval(u_(0), u_(1)).v;
  const double h_plan = slack(v_plan);
  if (h_plan >= 0) return false;
  // Commands that keep the barrier: first a grid over the rate limits' box about the last
  // command (the limits keep successive plans to one side of a cell), then, if none there
  // does, the inverse grid (a bot the limits hold on a branch that runs into the cell must
  // leave it).  Of the kCandidates nearest the plan's first velocity, the one whose plan (the
  // rest unchanged) costs least: the nearest alone can send the bot along the margin's
  // tangent, the long way round, while the plan turns.  If none keeps the barrier, the one
  // that keeps the most slack, if more than the plan's own.
  constexpr int kCandidates = 24, kBoxAlpha = 25, kBoxF = 5;
  struct Command {
    double dist, alpha, f;
  };
  std::vector<Command> keep;
  Command most{0, 0, 0};
  double best_h = h_plan;
  auto consider = [&](double a, double f, const Eigen::Vector2d& v) {
    const double h = slack(v);
    if (h >= 0) {
      keep.push_back({(v - v_plan).squaredNorm(), a, f});
    } else if (h > best_h) {
      best_h = h;
      most = {0, a, f};
    }
  };
  if (!free_start_) {
    for (int j = 0; j < kBoxF; ++j) {
      const double f = std::clamp(prev_f_ + df_limit_ * (2.0 * j / (kBoxF - 1) - 1.0), s_.f_min_hz, s_.f_max_hz);
      for (int i = 0; i < kBoxAlpha; ++i) {
        const double a = prev_alpha_ + dalpha_limit_ * (2.0 * i / (kBoxAlpha - 1) - 1.0);
        consider(a, f, eval(a, f).v);
      }
    }
  }
  if (keep.empty()) {
    for (Eigen::Index n = 0; n < inv_v_.rows(); ++n) {
      double a = inv_u_(n, 0);
      a -= kTwoPi * std::round((a - prev_alpha_) / kTwoPi);  // continuous with the last command
      consider(a, inv_u_(n, 1), inv_v_.row(n).transpose());
    }
  }
  if (keep.empty()) {
    if (best_h <= h_plan) return false;  // nothing keeps more slack than the plan
    u_(0) = most.alpha;
    u_(1) = most.f;
    return true;
  }
  const size_t m = std::min<size_t>(kCandidates, keep.size());
  std::partial_sort(keep.begin(), keep.begin() + m, keep.end(),
                    [](const Command& x, const Command& y) { return x.dist < y.dist; });
  Eigen::VectorXd trial = u_, best_u = u_;
  double best_J = 1e300;
  for (size_t i = 0; i < m; ++i) {
    trial(0) = keep[i].alpha;
    trial(1) = keep[i].f;
    const double J = cost(p0, ref, bias, trial);
    if (J < best_J) {
      best_J = J;
      best_u = trial;
    }
  }
  u_ = best_u;
  return true;
}

}  // namespace ubot
