// The model's global inverse grid (mpc.hpp, global_candidate): the seed of the planner's
// second candidate plan each frame (cold_start with grid), refined beside the warm plan.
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

Eigen::Index MpcPlanner::inverse_node(const Eigen::Vector2d& v) const {
  Eigen::Index best = 0;
  (inv_v_.rowwise() - v.transpose()).rowwise().squaredNorm().minCoeff(&best);
  return best;
}

}  // namespace ubot
