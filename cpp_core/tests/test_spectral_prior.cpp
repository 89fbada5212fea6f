// The step-out prior mean of a fixed-f structured axis: added to the mean, its derivatives
// and the Fourier series the heading solver uses, its parameter uncertainty to the variance;
// shapes that do not fit are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>

#include "ubot/spectral_axis.hpp"

namespace {
ubot::SpectralAxis axis_with_prior() {
  ubot::SpectralAxis ax;
  ax.amplitude = 0.5;
  ax.length_scale_rad = 1.0;
  ax.sqrt_weights = Eigen::Vector3d(0.6, 0.4, 0.4);
  ax.f_points = Eigen::VectorXd::Zero(1);
  ax.f_projector = Eigen::MatrixXd::Ones(1, 1);
  ax.mean_weights = Eigen::Vector3d(0.3, -0.2, 0.5);
  ax.posterior_cov = 0.1 * Eigen::MatrixXd::Identity(3, 3);
  ax.y_mean = 0.25;
  ax.prior_mean.resize(7);
  ax.prior_mean << 1.0, 0.5, -0.3, 0.2, 0.1, -0.4, 0.05;  // K_p = 3 > K = 1
  ax.prior_cov_factor = Eigen::MatrixXd::Constant(7, 2, 0.01);
  ax.validate();
  return ax;
}

double prior_at(const Eigen::VectorXd& c, double a) {
  double g = c(0);
  for (int k = 1; 2 * k < c.size(); ++k) g += c(2 * k - 1) * std::cos(k * a) + c(2 * k) * std::sin(k * a);
  return g;
}
}  // namespace

TEST(SpectralPrior, MeanDerivativesAndSeriesIncludeThePrior) {
  const ubot::SpectralAxis ax = axis_with_prior();
  ubot::SpectralAxis plain = ax;
  plain.prior_mean.resize(0);
  plain.prior_cov_factor.resize(0, 0);
  const ubot::FourierSeries s = ax.series_at(0.0);
  ASSERT_EQ(s.a.size(), 3);
  for (double a : {-3.0, -1.2, 0.0, 0.7, 2.9}) {
    EXPECT_NEAR(ax.mean(a, 0.0), plain.mean(a, 0.0) + prior_at(ax.prior_mean, a), 1e-13);
    EXPECT_NEAR(s.value(a), ax.mean(a, 0.0), 1e-13);
    const ubot::MeanDerivs d = ax.mean_derivs(a, 0.0, 1.0);
    const double h = 1e-5;
    EXPECT_NEAR(d.d_alpha, (ax.mean(a + h, 0.0) - ax.mean(a - h, 0.0)) / (2 * h), 1e-8);
    EXPECT_NEAR(d.d2_alpha, (ax.mean(a + h, 0.0) - 2 * ax.mean(a, 0.0) + ax.mean(a - h, 0.0)) / (h * h), 1e-4);
    Eigen::VectorXd phi(7);
    phi << 1.0, std::cos(a), std::sin(a), std::cos(2 * a), std::sin(2 * a), std::cos(3 * a), std::sin(3 * a);
    EXPECT_NEAR(ax.latent_variance(a, 0.0), plain.latent_variance(a, 0.0) + (ax.prior_cov_factor.transpose() * phi).squaredNorm(),
                1e-14);
  }
}

TEST(SpectralPrior, ShapesThatDoNotFitAreRefused) {
  ubot::SpectralAxis even = axis_with_prior();
  even.prior_mean.conservativeResize(6);
  even.prior_cov_factor.resize(0, 0);
  EXPECT_THROW(even.validate(), std::invalid_argument);
  ubot::SpectralAxis rows = axis_with_prior();
  rows.prior_cov_factor = Eigen::MatrixXd::Zero(5, 2);
  EXPECT_THROW(rows.validate(), std::invalid_argument);
  ubot::SpectralAxis free_f = axis_with_prior();
  free_f.length_scale_f = 0.5;
  EXPECT_THROW(free_f.validate(), std::invalid_argument);
}
