// The learner's bidiagonal solves against dense Eigen solves of the same tridiagonal matrix.
#include <gtest/gtest.h>

#include <algorithm>

#include <Eigen/Dense>

#include "ubot/bidiagonal.hpp"

namespace {
struct Tridiagonal {
  Eigen::VectorXd diag, sub;  // of the factor L
  Eigen::MatrixXd dense_l;
};

Tridiagonal make(int n) {
  // an MA(1)-plus-white covariance like the learner's, factored by hand
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    r(i, i) = 2.0 + 0.1 * (i % 3);
    if (i + 1 < n) r(i, i + 1) = r(i + 1, i) = -0.9;
  }
  Eigen::MatrixXd l = r.llt().matrixL();
  Tridiagonal t{l.diagonal(), Eigen::VectorXd(std::max(n - 1, 0)), l};
  for (int i = 0; i + 1 < n; ++i) t.sub(i) = l(i + 1, i);
  return t;
}
}  // namespace

TEST(Bidiagonal, WhitenAndSolveMatchDense) {
  const int n = 40;
  const Tridiagonal t = make(n);
  ubot::RowMajorMatrix b = ubot::RowMajorMatrix::Random(n, 5);
  ubot::RowMajorMatrix w = b, s = b;
  ubot::bidiagonal_whiten(t.diag, t.sub, w);
  ubot::bidiagonal_solve(t.diag, t.sub, s);
  const Eigen::MatrixXd w_ref = t.dense_l.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd(b));
  const Eigen::MatrixXd s_ref = (t.dense_l * t.dense_l.transpose()).llt().solve(Eigen::MatrixXd(b));
  EXPECT_LT((Eigen::MatrixXd(w) - w_ref).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((Eigen::MatrixXd(s) - s_ref).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Bidiagonal, EmptyAndOneRow) {
  ubot::RowMajorMatrix empty(0, 3);
  ubot::bidiagonal_solve(Eigen::VectorXd(0), Eigen::VectorXd(0), empty);
  ubot::RowMajorMatrix one(1, 2);
  one << 4.0, -2.0;
  ubot::bidiagonal_solve(Eigen::VectorXd::Constant(1, 2.0), Eigen::VectorXd(0), one);
  EXPECT_DOUBLE_EQ(one(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(one(0, 1), -0.5);
}

TEST(Bidiagonal, MismatchedShapesThrow) {
  ubot::RowMajorMatrix b(3, 2);
  b.setOnes();
  EXPECT_THROW(ubot::bidiagonal_whiten(Eigen::VectorXd::Ones(4), Eigen::VectorXd::Zero(3), b), std::invalid_argument);
  EXPECT_THROW(ubot::bidiagonal_solve(Eigen::VectorXd::Ones(3), Eigen::VectorXd::Zero(1), b), std::invalid_argument);
}

TEST(Bidiagonal, WhitenedMomentsMatchWhitenedProducts) {
  const int n = 700;  // several blocks, and group changes inside them
  const Tridiagonal t = make(n);
  const ubot::RowMajorMatrix phi = ubot::RowMajorMatrix::Random(n, 9);
  const ubot::RowMajorMatrix y = ubot::RowMajorMatrix::Random(n, 2);
  Eigen::VectorXi group(n);
  for (int i = 0; i < n; ++i) group(i) = (i / 97) % 4 - 1;  // -1, 0, 1, 2 in runs
  const int m = 7;
  const ubot::WhitenedMoments r = ubot::whitened_moments(t.diag, t.sub, phi, m, y, group, 3);
  ubot::RowMajorMatrix z = phi.leftCols(m), w = y;
  ubot::bidiagonal_whiten(t.diag, t.sub, z);
  ubot::bidiagonal_whiten(t.diag, t.sub, w);
  for (int g = 0; g < 3; ++g) {
    Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(m, m), proj = Eigen::MatrixXd::Zero(m, 2);
    for (int i = 0; i < n; ++i) {
      if (group(i) != g) continue;
      gram += z.row(i).transpose() * z.row(i);
      proj += z.row(i).transpose() * w.row(i);
    }
    EXPECT_LT((r.gram[g] - gram).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + gram.cwiseAbs().maxCoeff())) << "group " << g;
    EXPECT_LT((r.proj[g] - proj).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + proj.cwiseAbs().maxCoeff())) << "group " << g;
  }
  const Eigen::VectorXd yry = w.cwiseAbs2().colwise().sum().transpose();
  EXPECT_LT((r.yry - yry).cwiseAbs().maxCoeff(), 1e-10 * yry.maxCoeff());
  EXPECT_THROW(ubot::whitened_moments(t.diag, t.sub, phi, 10, y, group, 3), std::invalid_argument);
  EXPECT_THROW(ubot::whitened_moments(t.diag, t.sub, phi, m, y, group, 2), std::invalid_argument);
}

TEST(Bidiagonal, BandWeightedMomentsMatchDenseProducts) {
  const int n = 1300, m = 5, groups = 2;
  const Tridiagonal t = make(n);
  const ubot::RowMajorMatrix phi = ubot::RowMajorMatrix::Random(n, 8);
  const ubot::RowMajorMatrix y = ubot::RowMajorMatrix::Random(n, 2);
  Eigen::VectorXi group(n);
  for (int i = 0; i < n; ++i) group(i) = (i / 301) % 3 - 1;
  // three bases, one of each kind the core sums differently: general (random), differenced
  // (tracking noise: 2/dt^2, -1/(dt dt') within chains) and diagonal (process noise: 1/dt);
  // the off-diagonal is zero where the group changes (chains never cross groups) and at a
  // few other chain ends
  const int terms = 3;
  Eigen::MatrixXd bd(n, terms), bo = Eigen::MatrixXd::Zero(n - 1, terms);
  const Eigen::VectorXd dt = (Eigen::VectorXd::Random(n).array() * 0.01 + 1.0 / 30).matrix();
  bd.col(0) = Eigen::VectorXd::Random(n).cwiseAbs();
  bo.col(0) = Eigen::VectorXd::Random(n - 1);
  bd.col(1) = (2.0 / dt.array().square()).matrix();
  bd.col(2) = dt.cwiseInverse();
  for (int i = 0; i + 1 < n; ++i) {
    if (group(i) != group(i + 1) || i % 211 == 0) {
      bo(i, 0) = 0.0;
      continue;
    }
    bo(i, 1) = -1.0 / (dt(i) * dt(i + 1));
  }
  const auto r = ubot::band_weighted_moments(t.diag, t.sub, phi, m, y, group, groups, bd, bo);
  ubot::RowMajorMatrix u(n, m + 2);
  u << phi.leftCols(m), y;
  ubot::bidiagonal_solve(t.diag, t.sub, u);
  for (int j = 0; j < terms; ++j) {
    for (int slot = 0; slot <= groups; ++slot) {
      const int g = slot == groups ? -1 : slot;
      Eigen::MatrixXd ref = Eigen::MatrixXd::Zero(m + 2, m + 2);
      for (int i = 0; i < n; ++i) {
        if (group(i) != g) continue;
        ref += bd(i, j) * u.row(i).transpose() * u.row(i);
        if (i + 1 < n) {
          const Eigen::MatrixXd x = bo(i, j) * u.row(i).transpose() * u.row(i + 1);
          ref += x + x.transpose();
        }
      }
      EXPECT_LT((r[j][slot] - ref).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + ref.cwiseAbs().maxCoeff()))
          << "term " << j << " slot " << slot;
    }
  }
}

TEST(Bidiagonal, MixedRowsMatchFormedRows) {
  const int n = 900, n_src = 1000, m = 6;
  const Tridiagonal t = make(n);
  const ubot::RowMajorMatrix source = ubot::RowMajorMatrix::Random(n_src, 8);
  const ubot::RowMajorMatrix y = ubot::RowMajorMatrix::Random(n, 2);
  Eigen::Matrix<int64_t, Eigen::Dynamic, 1> ia(n), ib(n);
  Eigen::VectorXd ca(n), cb(n);
  Eigen::VectorXi group(n);
  ubot::RowMajorMatrix formed(n, 8);
  for (int i = 0; i < n; ++i) {
    ia(i) = i + 3;
    ib(i) = i + 2;
    ca(i) = i % 7 == 0 ? 0.0 : 0.6;  // field-off rows, and rows with one source only
    cb(i) = i % 5 == 0 ? 0.0 : 0.4;
    group(i) = (i / 250) % 2;
    formed.row(i) = ca(i) * source.row(ia(i)) + cb(i) * source.row(ib(i));
  }
  const auto a = ubot::whitened_moments(t.diag, t.sub, formed, m, y, group, 2);
  const auto b = ubot::whitened_moments(t.diag, t.sub, ubot::MixedRows{source, ia, ib, ca, cb}, m, y, group, 2);
  for (int g = 0; g < 2; ++g) {
    EXPECT_LT((a.gram[g] - b.gram[g]).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + a.gram[g].cwiseAbs().maxCoeff()));
    EXPECT_LT((a.proj[g] - b.proj[g]).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + a.proj[g].cwiseAbs().maxCoeff()));
  }
  ia(5) = n_src;  // out of the source: an error, not a read past it
  EXPECT_THROW(ubot::whitened_moments(t.diag, t.sub, ubot::MixedRows{source, ia, ib, ca, cb}, m, y, group, 2),
               std::invalid_argument);
}
