// A truncated Fourier series of a periodic function of the heading, and its fit by sampling.
#pragma once

#include <Eigen/Dense>

namespace ubot {

// A trigonometric series g(a) = c0 + sum_k (a_k cos ka + b_k sin ka).
struct FourierSeries {
  double c0 = 0.0;
  Eigen::VectorXd a, b;  // k = 1..K
  // Value and derivatives along a.
  void eval(double alpha, double& g, double& g1, double& g2) const;
  void eval(double cos_alpha, double sin_alpha, double& g, double& g1, double& g2) const;
  double value(double alpha) const;
  // Value and derivatives at the g equispaced headings -pi + 2*pi*i/g (g a power of two,
  // g > 2K): three FFTs, O(g log g), where g calls of eval cost O(g K).
  void eval_grid(int g, Eigen::ArrayXd& v, Eigen::ArrayXd& v1, Eigen::ArrayXd& v2) const;
};

// Fit a truncated Fourier series to a periodic function on [-pi, pi) by sampling, doubling
// the samples until the error at the midpoints between samples is below `tol` (or 4096
// samples); `max_err` is that midpoint error.
template <class F>
FourierSeries fit_fourier(F&& g, double tol, double& max_err);
// All m/2 - 1 harmonics through `samples` samples (no truncation: a function with a corner,
// whose series converges slowly); `max_err` the error at the midpoints.
template <class F>
FourierSeries sample_fourier(F&& g, int samples, double& max_err);

}  // namespace ubot

#include "ubot/fourier_series_fit.hpp"
