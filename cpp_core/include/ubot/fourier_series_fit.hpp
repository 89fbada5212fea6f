// The template body of fit_fourier (fourier_series.hpp).
#pragma once

#include <algorithm>
#include <cmath>

#include "ubot/numbers.hpp"

namespace ubot {

namespace detail {
// The series of K = m/2 - 1 harmonics through m samples y of [-pi, pi) (x_i = -pi + 2 pi i/m),
// cos jx and sin jx by the rotation recurrence (m K products, no trigonometric calls).
inline FourierSeries fourier_of_samples(const Eigen::ArrayXd& x, const Eigen::ArrayXd& y) {
  const Eigen::Index m = y.size(), k = m / 2 - 1;
  FourierSeries s;
  s.c0 = y.mean();
  s.a = Eigen::VectorXd::Zero(k);
  s.b = Eigen::VectorXd::Zero(k);
  for (Eigen::Index i = 0; i < m; ++i) {
    const double c1 = std::cos(x(i)), s1 = std::sin(x(i)), w = 2.0 / m * y(i);
    double c = 1.0, sn = 0.0;
    for (Eigen::Index j = 0; j < k; ++j) {
      const double cn = c * c1 - sn * s1;
      sn = sn * c1 + c * s1;
      c = cn;
      s.a(j) += w * c;
      s.b(j) += w * sn;
    }
  }
  return s;
}

// Max |s - g| at the midpoints between the m samples.
template <class F>
double midpoint_error(const FourierSeries& s, F&& g, Eigen::Index m) {
  double err = 0.0;
  for (Eigen::Index i = 0; i < m; ++i) {
    const double xm = -kPi + kTwoPi * i / m + kPi / m;
    err = std::max(err, std::abs(s.value(xm) - g(xm)));
  }
  return err;
}

inline Eigen::ArrayXd sample_headings(int m) {
  Eigen::ArrayXd x(m);
  for (int i = 0; i < m; ++i) x(i) = -kPi + kTwoPi * i / m;
  return x;
}
}  // namespace detail

template <class F>
FourierSeries fit_fourier(F&& g, double tol, double& max_err) {
  for (int m = 32;; m *= 2) {
    const Eigen::ArrayXd x = detail::sample_headings(m);
    Eigen::ArrayXd y(m);
    for (int i = 0; i < m; ++i) y(i) = g(x(i));
    FourierSeries s = detail::fourier_of_samples(x, y);
    const Eigen::Index k = s.a.size();
    // Drop the tail that adds less than tol/4 in all.
    double dropped = 0.0;
    Eigen::Index keep = k;
    while (keep > 1) {
      const double t = std::abs(s.a(keep - 1)) + std::abs(s.b(keep - 1));
      if (dropped + t > 0.25 * tol) break;
      dropped += t;
      --keep;
    }
    s.a.conservativeResize(keep);
    s.b.conservativeResize(keep);
    max_err = detail::midpoint_error(s, g, m);
    if (max_err <= tol || m >= 4096) return s;
  }
}

template <class F>
FourierSeries sample_fourier(F&& g, int samples, double& max_err) {
  const Eigen::ArrayXd x = detail::sample_headings(samples);
  Eigen::ArrayXd y(samples);
  for (int i = 0; i < samples; ++i) y(i) = g(x(i));
  FourierSeries s = detail::fourier_of_samples(x, y);
  max_err = detail::midpoint_error(s, g, samples);
  return s;
}

}  // namespace ubot
