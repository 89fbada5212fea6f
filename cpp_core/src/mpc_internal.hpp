// What the planner's files share (private to src/): the grid of frequencies its tables
// and its inverse are laid on.
#pragma once

#include "solver_util.hpp"
#include "ubot/mpc.hpp"

namespace ubot {
namespace detail {

// Node j of n over [f_min_hz, f_max_hz]; one node (n == 1) sits at f_min_hz.
inline double mpc_grid_f(const MpcSettings& s, int j, int n) {
  return n == 1 ? s.f_min_hz : s.f_min_hz + (s.f_max_hz - s.f_min_hz) * j / (n - 1);
}

// A heading grid's node i of n over [−π, π).
inline double mpc_grid_alpha(int i, int n) { return kTwoPi * i / n - kPi; }

}  // namespace detail
}  // namespace ubot
