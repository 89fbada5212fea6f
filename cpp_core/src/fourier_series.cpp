#include "ubot/fourier_series.hpp"

#include <algorithm>
#include <complex>
#include <vector>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include <unsupported/Eigen/FFT>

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

void FourierSeries::eval_grid(int g, Eigen::ArrayXd& v, Eigen::ArrayXd& v1, Eigen::ArrayXd& v2) const {
  const Eigen::Index n = a.size();
  if (g <= 2 * n || (g & (g - 1)) != 0) throw std::invalid_argument("FourierSeries::eval_grid: g must be a power of two > 2K");
  // At alpha_i = -pi + 2 pi i / g, e^{ik alpha_i} = (-1)^k w^{ki}: the series is the real part of
  // an inverse DFT of C_k (-1)^k, C_k = a_k - i b_k; the derivatives multiply C_k by ik and -k^2.
  std::vector<std::complex<double>> x0(g), x1(g), x2(g), t(g);
  x0[0] = c0;
  for (Eigen::Index k = 1; k <= n; ++k) {
    const std::complex<double> ck = std::complex<double>(a(k - 1), -b(k - 1)) * ((k % 2) ? -1.0 : 1.0);
    const double kd = static_cast<double>(k);
    x0[k] = ck;
    x1[k] = std::complex<double>(0.0, kd) * ck;
    x2[k] = -kd * kd * ck;
  }
  Eigen::FFT<double> fft;
  fft.SetFlag(Eigen::FFT<double>::Unscaled);
  v.resize(g);
  v1.resize(g);
  v2.resize(g);
  for (auto [x, out] : {std::make_pair(&x0, &v), std::make_pair(&x1, &v1), std::make_pair(&x2, &v2)}) {
    fft.inv(t, *x);
    for (int i = 0; i < g; ++i) (*out)(i) = t[i].real();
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
