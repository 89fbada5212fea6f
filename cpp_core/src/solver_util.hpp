// Small helpers of the solvers (private to src/).
#pragma once

#include <cmath>

#include "ubot/numbers.hpp"

namespace ubot {
namespace detail {

using ubot::kPi;
using ubot::kTwoPi;
constexpr double kStepTolRad = 1e-7;  // Newton converges quadratically: the accepted step's error is ~1e-14

inline double wrap(double a) {
  double w = std::fmod(a + kPi, kTwoPi);
  if (w < 0) w += kTwoPi;
  return w - kPi;
}

inline int next_pow2(int n) {
  int p = 1;
  while (p < n) p <<= 1;
  return p;
}

}  // namespace detail
}  // namespace ubot
