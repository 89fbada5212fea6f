#include "ubot/axis_at_fixed_f.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "solver_util.hpp"

namespace ubot {

using namespace detail;  // NOLINT: the solvers' small helpers (solver_util.hpp)

AxisAtFixedF::AxisAtFixedF(const GpAxis& gp, const FeatureMap& fm, double f_hz) {
  const Eigen::Index n = gp.size();
  const double il0 = 1.0 / (gp.length_scale(0) * gp.length_scale(0));
  const double il1 = 1.0 / (gp.length_scale(1) * gp.length_scale(1));
  const Eigen::ArrayXd u = gp.inputs.col(0).array() * il0;
  const Eigen::ArrayXd w = gp.inputs.col(1).array() * il1;
  Eigen::ArrayXd z = 0.5 * (gp.inputs.col(0).array().square() * il0 + gp.inputs.col(1).array().square() * il1);
  if (fm.use_f) {
    const double fs = (f_hz - fm.f_offset_hz) / fm.f_scale_hz;
    z += 0.5 * ((fs - gp.inputs.col(2).array()) / gp.length_scale(2)).square();
  }
  const Eigen::ArrayXd weight = gp.y_std * gp.constant * gp.dual_weights.array();
  // Merge support points whose terms coincide (a learning protocol that sweeps the same
  // headings several times repeats its inputs): their weights add, the sum is unchanged.
  std::vector<Eigen::Index> order(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) order[static_cast<size_t>(i)] = i;
  // Sort by rounded keys so that copies equal but for rounding end up adjacent (a plain
  // sort on u interleaves the mirrored headings a and -a, whose u coincide).
  auto key = [&](Eigen::Index i) {
    return std::make_tuple(std::llround(u(i) * 1e10), std::llround(w(i) * 1e10), std::llround(z(i) * 1e10));
  };
  std::sort(order.begin(), order.end(), [&](Eigen::Index a, Eigen::Index b) { return key(a) < key(b); });
  auto same = [&](Eigen::Index a, Eigen::Index b) {
    auto close = [](double x, double y) { return std::abs(x - y) <= 1e-13 * (1.0 + std::abs(x)); };
    return close(u(a), u(b)) && close(w(a), w(b)) && close(z(a), z(b));
  };
  std::vector<double> mu, mw, mz, mweight;
  for (size_t k = 0; k < order.size(); ++k) {
    const Eigen::Index i = order[k];
    if (!mu.empty() && same(order[k - 1], i)) {
      mweight.back() += weight(i);
      continue;
    }
    mu.push_back(u(i));
    mw.push_back(w(i));
    mz.push_back(z(i));
    mweight.push_back(weight(i));
  }
  const Eigen::Index m = static_cast<Eigen::Index>(mu.size());
  u_ = Eigen::Map<Eigen::ArrayXd>(mu.data(), m);
  w_ = Eigen::Map<Eigen::ArrayXd>(mw.data(), m);
  sgn_.resize(m);
  lz_.resize(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    const double wt = mweight[static_cast<size_t>(i)];
    sgn_(i) = wt > 0 ? 1.0 : (wt < 0 ? -1.0 : 0.0);
    lz_(i) = wt != 0.0 ? std::log(std::abs(wt)) - mz[static_cast<size_t>(i)] : -std::numeric_limits<double>::infinity();
  }
  u2_ = u_.square();
  w2_ = w_.square();
  uw_ = u_ * w_;
  p0_ = il0;
  p1_ = il1;
  y_mean_ = gp.y_mean;
}

double AxisAtFixedF::value(double alpha) const {
  if (is_series_) return series_.value(alpha);
  const double c = std::cos(alpha), s = std::sin(alpha);
  const double a = 0.5 * (c * c * p0_ + s * s * p1_);
  return y_mean_ + (sgn_ * (c * u_ + s * w_ + (lz_ - a)).exp()).sum();
}

void AxisAtFixedF::eval(double alpha, double& m, double& m1, double& m2) const {
  // k_i W_i = sgn_i exp(g_i), g_i = c u_i + s w_i + lz_i - A(a), A = (c^2 p0 + s^2 p1) / 2.
  // g' = -s u + c w - A',  g'' = -c u - s w - A'';  m' = sum kW g',  m'' = sum kW (g'' + g'^2).
  // Expanded in the sums S0, Su, Sw, Suu, Sww, Suw, one exp per support point.
  if (is_series_) {
    series_.eval(alpha, m, m1, m2);
    return;
  }
  const double c = std::cos(alpha), s = std::sin(alpha);
  const double a = 0.5 * (c * c * p0_ + s * s * p1_);
  const double a1 = s * c * (p1_ - p0_);
  const double a2 = (c * c - s * s) * (p1_ - p0_);
  thread_local Eigen::ArrayXd t;
  t = sgn_ * (c * u_ + s * w_ + (lz_ - a)).exp();
  const double s0 = t.sum();
  const double su = (t * u_).sum();
  const double sw = (t * w_).sum();
  const double suu = (t * u2_).sum();
  const double sww = (t * w2_).sum();
  const double suw = (t * uw_).sum();
  m = y_mean_ + s0;
  m1 = -s * su + c * sw - a1 * s0;
  const double sgg = s * s * suu + c * c * sww + a1 * a1 * s0 - 2 * s * c * suw + 2 * s * a1 * su - 2 * c * a1 * sw;
  m2 = (-c * su - s * sw - a2 * s0) + sgg;
}

}  // namespace ubot
