// The fixed-f axis likelihood against a dense GP of the same kernel, and its gradient
// against central differences.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>

#include "ubot/circle_gp.hpp"

namespace {
struct Problem {
  Eigen::VectorXd alpha, y;
  Eigen::MatrixXd gram;
  Eigen::VectorXd proj;
  double yry = 0.0;
};

// white noise of variance s2 (R = s2 I), features [1, cos a, sin a, ...] up to K harmonics
Problem make(int n, int k, double s2) {
  Problem p;
  p.alpha = Eigen::VectorXd::LinSpaced(n, 0.0, 6.0) + 0.05 * Eigen::VectorXd::Random(n);
  p.y = (2.0 * p.alpha.array().cos() + 0.7 * (3.0 * p.alpha.array()).sin()).matrix() + 0.3 * Eigen::VectorXd::Random(n);
  Eigen::MatrixXd phi(n, 2 * k + 1);
  for (int i = 0; i < n; ++i) {
    phi(i, 0) = 1.0;
    for (int h = 1; h <= k; ++h) {
      phi(i, 2 * h - 1) = std::cos(h * p.alpha(i));
      phi(i, 2 * h) = std::sin(h * p.alpha(i));
    }
  }
  p.gram = phi.transpose() * phi / s2;
  p.proj = phi.transpose() * p.y / s2;
  p.yry = p.y.squaredNorm() / s2;
  return p;
}

double dense_lml(const Problem& p, double amp, double ell, double s2) {
  const Eigen::Index n = p.alpha.size();
  Eigen::MatrixXd k(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) k(i, j) = amp * std::exp((std::cos(p.alpha(i) - p.alpha(j)) - 1.0) / (ell * ell));
  k.diagonal().array() += s2;
  Eigen::LLT<Eigen::MatrixXd> llt(k);
  const double logdet = 2.0 * Eigen::MatrixXd(llt.matrixL()).diagonal().array().log().sum();
  return -0.5 * p.y.dot(llt.solve(p.y)) - 0.5 * logdet - 0.5 * n * std::log(2.0 * M_PI);
}
}  // namespace

TEST(CircleGp, ScaledBesselIsNormalisedAndKnown) {
  const Eigen::VectorXd i = ubot::scaled_bessel(40, 1.0);
  EXPECT_NEAR(i(0), 0.46575960759364043, 1e-15);  // e^-1 I_0(1)
  EXPECT_NEAR(i(1), 0.20791041534970844, 1e-15);  // e^-1 I_1(1)
  for (double kappa : {0.0025, 1.0, 156.25}) {
    const Eigen::VectorXd v = ubot::scaled_bessel(400, kappa);
    EXPECT_NEAR(v(0) + 2.0 * v.tail(400).sum(), 1.0, 1e-14) << kappa;
  }
  EXPECT_THROW(ubot::scaled_bessel(5, 0.0), std::invalid_argument);
}

TEST(CircleGp, LikelihoodIsTheDenseGps) {
  const double s2 = 0.09;
  const Problem p = make(60, 60, s2);
  const double logdet_r = 60 * std::log(s2);
  for (double ell : {0.3, 0.8, 3.0}) {
    const ubot::CircleAxisFit r = ubot::circle_axis_lml(p.gram, p.proj, p.yry, logdet_r, 60, 1.7, ell, 60, false);
    ASSERT_TRUE(r.positive_definite);
    const double want = dense_lml(p, 1.7, ell, s2);
    EXPECT_NEAR(r.lml, want, 1e-9 * std::abs(want)) << ell;
  }
}

TEST(CircleGp, GradientIsTheLikelihoodsSlope) {
  const Problem p = make(80, 40, 0.2);
  const double la = std::log(0.9), le = std::log(0.6), h = 1e-5;
  const auto at = [&](double a, double e) {
    return ubot::circle_axis_lml(p.gram, p.proj, p.yry, 0.0, 80, std::exp(a), std::exp(e), 40, false).lml;
  };
  const ubot::CircleAxisFit r = ubot::circle_axis_lml(p.gram, p.proj, p.yry, 0.0, 80, 0.9, 0.6, 40, true);
  const double d0 = (at(la + h, le) - at(la - h, le)) / (2 * h), d1 = (at(la, le + h) - at(la, le - h)) / (2 * h);
  EXPECT_NEAR(r.grad(0), d0, 1e-6 * (1.0 + std::abs(d0)));
  EXPECT_NEAR(r.grad(1), d1, 1e-6 * (1.0 + std::abs(d1)));
}

TEST(CircleGp, PosteriorPartsAreConsistent) {
  const Problem p = make(50, 20, 0.1);
  const ubot::CircleAxisFit r = ubot::circle_axis_lml(p.gram, p.proj, p.yry, 0.0, 50, 2.0, 0.7, 10, true);
  const Eigen::Index m = 21;
  ASSERT_EQ(r.chol.rows(), m);
  Eigen::MatrixXd a = r.sqrt_lam.asDiagonal() * p.gram.topLeftCorner(m, m) * r.sqrt_lam.asDiagonal();
  a.diagonal().array() += 1.0;
  EXPECT_LT((r.chol * r.chol.transpose() - a).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(r.chol.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().cwiseAbs().maxCoeff(), 0.0);
  EXPECT_LT((a * r.mean_u - r.sqrt_lam.cwiseProduct(p.proj.head(m))).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(CircleGp, BadInputsAreRefusedAndIndefiniteIsReported) {
  const Problem p = make(20, 5, 0.1);
  EXPECT_THROW(ubot::circle_axis_lml(p.gram, p.proj, p.yry, 0.0, 20, 1.0, 0.5, 6, true), std::invalid_argument);
  EXPECT_THROW(ubot::circle_axis_lml(p.gram, p.proj, p.yry, 0.0, 20, -1.0, 0.5, 5, true), std::invalid_argument);
  Eigen::MatrixXd bad = -p.gram;  // not a Gram matrix: A = I + D G D is indefinite
  EXPECT_FALSE(ubot::circle_axis_lml(bad, p.proj, p.yry, 0.0, 20, 100.0, 0.5, 5, true).positive_definite);
}
