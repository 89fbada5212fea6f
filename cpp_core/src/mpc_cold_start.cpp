// The planner's cold start along the reference (mpc.hpp): eq. 7, or the model's global
// inverse grid, the seed of the second candidate plan each frame (global_candidate) and
// the grid the barrier's step chooses from (mpc_barrier.cpp).
#include <cmath>

#include "mpc_internal.hpp"
#include "ubot/mpc.hpp"

namespace ubot {

using detail::kTwoPi;
using detail::mpc_grid_alpha;
using detail::mpc_grid_f;

void MpcPlanner::build_inverse() {
  // 2.8° of heading × 24 frequencies: a seed only (the refine polishes it), searched H
  // times per frame
  constexpr int kInvAlpha = 128, kInvF = 24;
  const int nf = s_.f_max_hz > s_.f_min_hz ? kInvF : 1;
  inv_v_.resize(kInvAlpha * nf, 2);
  inv_u_.resize(kInvAlpha * nf, 2);
  for (int j = 0; j < nf; ++j) {
    const double f = mpc_grid_f(s_, j, nf);
    for (int i = 0; i < kInvAlpha; ++i) {
      const double a = mpc_grid_alpha(i, kInvAlpha);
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

}  // namespace ubot
