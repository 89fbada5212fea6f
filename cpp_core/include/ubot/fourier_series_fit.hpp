// The template body of fit_fourier (fourier_series.hpp).
#pragma once

#include <algorithm>
#include <cmath>

#include "ubot/numbers.hpp"

namespace ubot {

template <class F>
FourierSeries fit_fourier(F&& g, double tol, double& max_err) {
  FourierSeries s;
  for (int m = 32;; m *= 2) {
    Eigen::ArrayXd x(m), y(m);
    for (int i = 0; i < m; ++i) {
      x(i) = -kPi + kTwoPi * i / m;
      y(i) = g(x(i));
    }
    const int k = m / 2 - 1;
    s.c0 = y.mean();
    s.a.resize(k);
    s.b.resize(k);
    for (int j = 1; j <= k; ++j) {
      s.a(j - 1) = 2.0 / m * (y * (j * x).cos()).sum();
      s.b(j - 1) = 2.0 / m * (y * (j * x).sin()).sum();
    }
    // Drop the tail that adds less than tol/4 in all.
    double dropped = 0.0;
    int keep = k;
    while (keep > 1) {
      const double t = std::abs(s.a(keep - 1)) + std::abs(s.b(keep - 1));
      if (dropped + t > 0.25 * tol) break;
      dropped += t;
      --keep;
    }
    s.a.conservativeResize(keep);
    s.b.conservativeResize(keep);
    max_err = 0.0;
    for (int i = 0; i < m; ++i) {
      const double xm = x(i) + kPi / m;
      max_err = std::max(max_err, std::abs(s.value(xm) - g(xm)));
    }
    if (max_err <= tol || m >= 4096) return s;
  }
}

}  // namespace ubot
