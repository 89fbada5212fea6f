#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "test_support.hpp"
#include "ubot/heading_solver.hpp"

namespace {
ubot::MismatchModel model(int n, bool use_f, double ls = 0.6) {
  return ubot::parse_model(ubot_test::synthetic_model(n, use_f, 7, ls).dump());
}
}  // namespace

TEST(Derivatives, MeanDerivativesMatchFiniteDifferences) {
  for (bool use_f : {false, true}) {
    const auto m = model(80, use_f);
    for (double a : {-3.0, -1.1, 0.0, 0.7, 2.9}) {
      const double f = 9.0, h = 1e-5;
      const auto d = m.velocity_derivs(a, f);
      const Eigen::Vector2d fd_a = (m.velocity(a + h, f) - m.velocity(a - h, f)) / (2 * h);
      const Eigen::Vector2d fd_aa = (m.velocity(a + h, f) - 2 * m.velocity(a, f) + m.velocity(a - h, f)) / (h * h);
      EXPECT_LT((d.dv_da - fd_a).norm(), 1e-6 * (1 + fd_a.norm()));
      EXPECT_LT((d.d2v_da2 - fd_aa).norm(), 1e-3 * (1 + fd_aa.norm()));
      if (use_f) {
        const Eigen::Vector2d fd_f = (m.velocity(a, f + h) - m.velocity(a, f - h)) / (2 * h);
        const Eigen::Vector2d fd_ff = (m.velocity(a, f + h) - 2 * m.velocity(a, f) + m.velocity(a, f - h)) / (h * h);
        const auto dp = m.velocity_derivs(a, f + h), dm = m.velocity_derivs(a, f - h);
        const Eigen::Vector2d fd_af = (dp.dv_da - dm.dv_da) / (2 * h);
        EXPECT_LT((d.dv_df - fd_f).norm(), 1e-6 * (1 + fd_f.norm()));
        EXPECT_LT((d.d2v_df2 - fd_ff).norm(), 1e-3 * (1 + fd_ff.norm()));
        EXPECT_LT((d.d2v_dadf - fd_af).norm(), 1e-5 * (1 + fd_af.norm()));
      }
    }
  }
}

TEST(Derivatives, FixedFAxisMatchesGeneralAxis) {
  const auto m = model(60, true);
  const ubot::AxisAtFixedF ax(m.axes[1], m.features, 7.5);
  for (double a = -3.1; a < 3.1; a += 0.37) {
    double v, v1, v2;
    ax.eval(a, v, v1, v2);
    const auto d = m.axes[1].mean_derivs(a, m.features(a, 7.5), m.features.f_scale_hz);
    EXPECT_NEAR(v, d.value, 1e-12);
    EXPECT_NEAR(v1, d.d_alpha, 1e-11);
    EXPECT_NEAR(v2, d.d2_alpha, 1e-10);
    EXPECT_NEAR(ax.value(a), d.value, 1e-12);
  }
}

TEST(Derivatives, MergingDuplicateInputsKeepsTheSum) {
  auto d = ubot_test::synthetic_model(40, false);
  // the same 40 headings swept three times, weights split unevenly between the copies
  for (auto& ax : d["axes"]) {
    auto in = ax["inputs"], w = ax["dual_weights"];
    nlohmann::json in3 = nlohmann::json::array(), w3 = nlohmann::json::array();
    for (size_t i = 0; i < in.size(); ++i) {
      for (double part : {0.5, 0.3, 0.2}) {
        in3.push_back(in[i]);
        w3.push_back(part * w[i].get<double>());
      }
    }
    ax["inputs"] = in3;
    ax["dual_weights"] = w3;
  }
  const auto m = ubot::parse_model(d.dump());
  const ubot::AxisAtFixedF ax(m.axes[0], m.features, 10.0);
  EXPECT_EQ(ax.size(), 40);
  for (double a = -3.0; a < 3.0; a += 0.5) EXPECT_NEAR(ax.value(a), m.axes[0].mean(m.features(a, 10.0)), 1e-12);
}

// The solve against brute force: never above the best of a dense grid.
TEST(HeadingSolver, MatchesBruteForceOnBothPaths) {
  for (double ls : {0.25, 0.6, 1.5}) {
    const auto m = model(120, false, ls);
    for (auto path : {ubot::HeadingSolver::Path::kExact, ubot::HeadingSolver::Path::kFast}) {
      const ubot::HeadingSolver exact(m, 10.0, 0.0, ubot::HeadingSolver::Path::kExact);
      const ubot::HeadingSolver s(m, 10.0, 0.0, path);
      std::mt19937 rng(3);
      std::uniform_real_distribution<double> u(0, 1);
      const int grid = 20000;
      std::vector<Eigen::Vector2d> table(grid);
      for (int k = 0; k < grid; ++k) table[k] = m.velocity(-M_PI + 2 * M_PI * k / grid, 10.0);
      for (int i = 0; i < 300; ++i) {
        const double r = 1.5 * 32.0 * u(rng), th = -M_PI + 2 * M_PI * u(rng);
        const double vx = r * std::cos(th), vy = r * std::sin(th);
        const auto res = s.solve(vx, vy);
        ASSERT_EQ(res.status, ubot::SolveStatus::kOk);
        double best = std::numeric_limits<double>::infinity();
        for (const auto& v : table) best = std::min(best, (v - Eigen::Vector2d(vx, vy)).squaredNorm());
        const double j = exact.cost(res.alpha_rad, vx, vy);
        EXPECT_LE(j, best * (1 + 1e-9) + 1e-9) << "ls " << ls << " v_d " << vx << "," << vy;
        EXPECT_GE(res.alpha_rad, -M_PI);
        EXPECT_LT(res.alpha_rad, M_PI);
      }
      EXPECT_LT(s.fast_mean_error(), 1e-8);
    }
  }
}

TEST(HeadingSolver, NonFiniteInputGivesErrorStatusNotNaNHeading) {
  const auto m = model(30, false);
  const ubot::HeadingSolver s(m, 10.0);
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    const auto r = s.solve(bad, 1.0);
    EXPECT_EQ(r.status, ubot::SolveStatus::kNonFiniteInput);
    EXPECT_FALSE(std::isnan(r.alpha_rad));
  }
  EXPECT_THROW(ubot::HeadingSolver(m, std::nan("")), std::invalid_argument);
  EXPECT_THROW(ubot::HeadingSolver(m, 0.0), std::invalid_argument);
  EXPECT_EQ(m.velocity(0.4, 0.0), m.drift_hat_um_s);  // field off: drift only
}

TEST(HeadingSolver, UncertaintyPenaltyNeedsStdAndIsHonoured) {
  auto m = model(40, false);
  EXPECT_THROW(ubot::HeadingSolver(m, 10.0, 1.0), std::invalid_argument);
  m.prepare_std();
  for (auto path : {ubot::HeadingSolver::Path::kExact, ubot::HeadingSolver::Path::kFast}) {
    const ubot::HeadingSolver s(m, 10.0, 3.0, path);
    const ubot::HeadingSolver exact(m, 10.0, 3.0, ubot::HeadingSolver::Path::kExact);
    const auto r = s.solve(20.0, -10.0);
    double best = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 4000; ++k) best = std::min(best, exact.cost(-M_PI + 2 * M_PI * k / 4000, 20.0, -10.0));
    EXPECT_LE(exact.cost(r.alpha_rad, 20.0, -10.0), best * (1 + 1e-7));
  }
}

TEST(FreeFrequencySolver, BeatsEveryGridPointAndRespectsBounds) {
  const auto m = model(100, true);
  const ubot::FreeFrequencySolver s(m, 4.0, 14.0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 40; ++i) {
    const double r = 60.0 * u(rng), th = -M_PI + 2 * M_PI * u(rng);
    const double vx = r * std::cos(th), vy = r * std::sin(th);
    const auto res = s.solve(vx, vy);
    ASSERT_EQ(res.status, ubot::SolveStatus::kOk);
    EXPECT_GE(res.f_hz, 4.0);
    EXPECT_LE(res.f_hz, 14.0);
    double best = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 720; ++a) {
      for (int f = 0; f <= 50; ++f) best = std::min(best, s.cost(-M_PI + 2 * M_PI * a / 720, 4.0 + 10.0 * f / 50, vx, vy));
    }
    EXPECT_LE(s.cost(res.alpha_rad, res.f_hz, vx, vy), best + 1e-9 * (1 + best));
  }
  const auto fixed = model(20, false);
  EXPECT_THROW(ubot::FreeFrequencySolver(fixed, 4.0, 14.0), std::invalid_argument);
}

TEST(FreeFrequencySolver, KappaMinimisesTheFullCostAndTradesErrorForCertainty) {
  auto m = model(100, true);
  EXPECT_THROW(ubot::FreeFrequencySolver(m, 4.0, 14.0, 5.0), std::invalid_argument);  // no std yet
  m.prepare_std();
  EXPECT_THROW(ubot::FreeFrequencySolver(m, 4.0, 14.0, -1.0), std::invalid_argument);
  const ubot::FreeFrequencySolver plain(m, 4.0, 14.0), cautious(m, 4.0, 14.0, 50.0);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  int less_uncertain = 0;
  for (int i = 0; i < 10; ++i) {
    const double r = 60.0 * u(rng), th = -M_PI + 2 * M_PI * u(rng);
    const double vx = r * std::cos(th), vy = r * std::sin(th);
    const auto a = plain.solve(vx, vy), b = cautious.solve(vx, vy);
    ASSERT_EQ(b.status, ubot::SolveStatus::kOk);
    EXPECT_GE(b.f_hz, 4.0);
    EXPECT_LE(b.f_hz, 14.0);
    double best = std::numeric_limits<double>::infinity();
    for (int ia = 0; ia < 360; ++ia) {
      for (int f = 0; f <= 25; ++f) best = std::min(best, cautious.cost(-M_PI + 2 * M_PI * ia / 360, 4.0 + 10.0 * f / 25, vx, vy));
    }
    EXPECT_LE(cautious.cost(b.alpha_rad, b.f_hz, vx, vy), best + 1e-9 * (1 + best));
    // the optimum of the penalised cost: never more variance, never less velocity error
    const double va = m.latent_variance_sum(a.alpha_rad, a.f_hz), vb = m.latent_variance_sum(b.alpha_rad, b.f_hz);
    EXPECT_LE(vb, va * (1 + 1e-6) + 1e-12);
    EXPECT_GE(plain.cost(b.alpha_rad, b.f_hz, vx, vy), plain.cost(a.alpha_rad, a.f_hz, vx, vy) * (1 - 1e-6) - 1e-9);
    less_uncertain += vb < va * (1 - 1e-3);
  }
  EXPECT_GT(less_uncertain, 0);  // kappa moved some solutions
}

TEST(FourierSeries, GridByFftEqualsPointByPoint) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n01;
  ubot::FourierSeries s;
  s.c0 = 1.5;
  s.a.resize(128);
  s.b.resize(128);
  for (int k = 0; k < 128; ++k) {
    s.a(k) = n01(rng) / (1.0 + k);
    s.b(k) = n01(rng) / (1.0 + k);
  }
  Eigen::ArrayXd v, v1, v2;
  const int g = 1024;
  s.eval_grid(g, v, v1, v2);
  ASSERT_EQ(v.size(), g);
  for (int i = 0; i < g; ++i) {
    double w, w1, w2;
    s.eval(-M_PI + 2.0 * M_PI * i / g, w, w1, w2);
    EXPECT_NEAR(v(i), w, 1e-12);
    EXPECT_NEAR(v1(i), w1, 1e-10);
    EXPECT_NEAR(v2(i), w2, 1e-8);
  }
  EXPECT_THROW(s.eval_grid(256, v, v1, v2), std::invalid_argument);  // 256 <= 2K: aliased
  EXPECT_THROW(s.eval_grid(1000, v, v1, v2), std::invalid_argument);
}
