// The planner's second candidate each frame (mpc.hpp, global_candidate): a plan seeded by
// the model's global inverse along the reference, refined beside the warm plan.
#include <cmath>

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

void MpcPlanner::global_start(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                              Eigen::VectorXd& u) const {
  u.resize(2 * s_.horizon);
  Eigen::Vector2d prev = p0;
  double a_prev = prev_alpha_;
  for (int k = 0; k < s_.horizon; ++k) {
    // the model's velocity (with the drift) that takes the bot to r_k in one frame
    const Eigen::Vector2d w = (ref.row(k).transpose() - prev) / s_.dt_s - bias.row(bias.rows() == 1 ? 0 : k).transpose();
    prev = ref.row(k).transpose();
    Eigen::Index best = 0;
    (inv_v_.rowwise() - w.transpose()).rowwise().squaredNorm().minCoeff(&best);
    double a = inv_u_(best, 0);
    a -= kTwoPi * std::round((a - a_prev) / kTwoPi);  // continuous with the last command
    a_prev = a;
    u(2 * k) = a;
    u(2 * k + 1) = inv_u_(best, 1);
  }
  project(u);
}

}  // namespace ubot
