#include "ubot/fourier_series.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "solver_util.hpp"

namespace ubot {

using namespace detail;  // NOLINT: the solvers' small helpers (solver_util.hpp)

void FourierSeries::eval(double alpha, double& g, double& g1, double& g2) const {
  eval(std::cos(alpha), std::sin(alpha), g, g1, g2);
}

void FourierSeries::eval(double c1, double s1, double& g, double& g1, double& g2) const {
  double ck = c1, sk = s1;
  g = c0;
  g1 = 0.0;
  g2 = 0.0;
  const Eigen::Index n = a.size();
  for (Eigen::Index k = 1; k <= n; ++k) {
    const double ak = a(k - 1), bk = b(k - 1);
    const double t = ak * ck + bk * sk;
    g += t;
    g1 += static_cast<double>(k) * (bk * ck - ak * sk);
    g2 -= static_cast<double>(k * k) * t;
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
}

double FourierSeries::value(double alpha) const {
  const double c1 = std::cos(alpha), s1 = std::sin(alpha);
  double ck = c1, sk = s1, g = c0;
  for (Eigen::Index k = 0; k < a.size(); ++k) {
    g += a(k) * ck + b(k) * sk;
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
  return g;
}

}  // namespace ubot
