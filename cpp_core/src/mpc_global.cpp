// The planner's starts and its barrier (mpc.hpp): the cold start along the reference (eq. 7,
// or the model's global inverse grid: the seed of the second candidate plan each frame,
// global_candidate), and the barrier on the first command (barrier_rate), whose grid step
// chooses from the same grid.
#include <algorithm>
#include <cmath>
#include <vector>

#include "ubot/mpc.hpp"

namespace ubot {

namespace {
constexpr double kTwoPi = 6.283185307179586;
}  // namespace

void MpcPlanner::build_inverse() {
  // 2.8° of heading × 24 frequencies: a seed only (the refine polishes it), searched H
  // times per frame
  constexpr int kInvAlpha = 128, kInvF = 24;
  const int nf = s_.f_max_hz > s_.f_min_hz ? kInvF : 1;
  inv_v_.resize(kInvAlpha * nf, 2);
  inv_u_.resize(kInvAlpha * nf, 2);
  for (int j = 0; j < nf; ++j) {
    const double f = nf == 1 ? s_.f_min_hz : s_.f_min_hz + (s_.f_max_hz - s_.f_min_hz) * j / (nf - 1);
    for (int i = 0; i < kInvAlpha; ++i) {
      const double a = kTwoPi * i / kInvAlpha - M_PI;
      const int n = j * kInvAlpha + i;
      inv_v_.row(n) = eval(a, f).v.transpose();
      inv_u_(n, 0) = a;
      inv_u_(n, 1) = f;
    }
  }
}

Eigen::Index MpcPlanner::inverse_node(const Eigen::Vector2d& v) const {
  Eigen::Index best = 0;
  (inv_v_.rowwise() - v.transpose()).rowwise().squaredNorm().minCoeff(&best);
  return best;
}

void MpcPlanner::cold_start(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                            Eigen::VectorXd& u, bool grid) const {
  u.resize(2 * s_.horizon);
  Eigen::Vector2d prev = p0;
  double a_prev = prev_alpha_;
  for (int k = 0; k < s_.horizon; ++k) {
    const Eigen::Vector2d need = (ref.row(k).transpose() - prev) / s_.dt_s;  // reaches r_k in one frame
    prev = ref.row(k).transpose();
    double a, f;
    if (grid) {  // the model's velocity (with the drift) nearest to it
      const Eigen::Index n = inverse_node(need - bias_at(bias, k));
      a = inv_u_(n, 0);
      f = inv_u_(n, 1);
    } else {  // eq. 7: the heading and speed of the rolling velocity it needs
      const Eigen::Vector2d w = need - drift_ - bias_at(bias, k);
      a = w.norm() > 1e-9 ? std::atan2(w(1), w(0)) : prev_alpha_;
      f = w.norm() / a0_est_;
    }
    a -= kTwoPi * std::round((a - a_prev) / kTwoPi);  // continuous with the last command (α is not wrapped)
    a_prev = a;
    u(2 * k) = a;
    u(2 * k + 1) = f;
  }
  project(u);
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
