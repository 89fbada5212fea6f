#include "ubot/rolling_mean.hpp"

#include <algorithm>
#include <cmath>

namespace ubot {

namespace {
constexpr double kTiny = 1e-300;  // a divisor's floor where the numerator is 0 too
}

Eigen::Vector2d RollingMean::velocity(double alpha, double f) const {
  // eq. 1's field plane (unit amplitude) as the coils make it: B = cos(2πft) u + sin(2πft) w
  const double ca = std::cos(alpha), sa = std::sin(alpha), cg = std::cos(gamma_rad), sg = std::sin(gamma_rad);
  const Eigen::Matrix3d m = slide_from_coil * coil_gain.asDiagonal();
  const Eigen::Vector3d u = m * Eigen::Vector3d(cg * ca, -cg * sa, sg);
  const Eigen::Vector3d w = m * Eigen::Vector3d(sa, ca, 0.0);
  const Eigen::Vector3d n = u.cross(w);
  const double uu = u.squaredNorm(), ww = w.squaredNorm(), uw = u.dot(w);
  // the ellipse's b_min² / b_max, written so that a circular field gives exactly 0 gap
  const double half_tr = 0.5 * (uu + ww), disc = std::hypot(0.5 * (uu - ww), uw);
  const double ratio = std::max(half_tr - disc, 0.0) / std::max(std::sqrt(half_tr + disc), kTiny);
  const double f_so = f_stepout_hz * ratio, fa = std::abs(f);
  // Adler: synchronous below f_so, f − sqrt(f² − f_so²) above
  const double f_rot = fa - std::sqrt(std::max(fa * fa - f_so * f_so, 0.0));
  const double speed = a_um * (f > 0 ? 1.0 : (f < 0 ? -1.0 : 0.0)) * f_rot / std::max(n.norm(), kTiny);
  // no-slip rolling about the field plane's normal n on the floor: v = speed (n × z)
  return camera_from_slide * Eigen::Vector2d(speed * n(1), -speed * n(0));
}

}  // namespace ubot
