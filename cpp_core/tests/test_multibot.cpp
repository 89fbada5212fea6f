// The multi-bot planner: the LP against brute force over every basis, the plan reaching the
// goals on the models' own dynamics, and separability (equal or proportional bots refused).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "test_support.hpp"
#include "ubot/multibot.hpp"

namespace {

// min Σx, Ax = b, x ≥ 0 by enumerating every m-column basis (the optimum is at a vertex)
double brute_force_min_sum(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const int m = static_cast<int>(A.rows()), n = static_cast<int>(A.cols());
  double best = std::numeric_limits<double>::infinity();
  std::vector<int> idx(m);
  for (int i = 0; i < m; ++i) idx[i] = i;
  while (true) {
    Eigen::MatrixXd B(m, m);
    for (int i = 0; i < m; ++i) B.col(i) = A.col(idx[i]);
    Eigen::FullPivLU<Eigen::MatrixXd> lu(B);
    if (lu.isInvertible()) {
      const Eigen::VectorXd x = lu.solve(b);
      if ((x.array() >= -1e-10).all() && (B * x - b).norm() < 1e-8) best = std::min(best, x.sum());
    }
    int k = m - 1;
    while (k >= 0 && idx[k] == n - m + k) --k;
    if (k < 0) break;
    ++idx[k];
    for (int i = k + 1; i < m; ++i) idx[i] = idx[i - 1] + 1;
  }
  return best;
}

ubot::MismatchModel model_from(nlohmann::json j) {
  auto m = ubot::parse_model(j.dump());
  m.prepare_std();
  return m;
}

// bot 2 = bot 1 scaled by rho about the drift: v2 = rho (v1 - D) + D (a bigger bot, same step-out)
nlohmann::json scaled(nlohmann::json j, double rho) {
  j["a0_hat_um"] = rho * j["a0_hat_um"].get<double>();
  for (auto& ax : j["axes"]) {
    ax["y_mean"] = rho * ax["y_mean"].get<double>();
    ax["y_std"] = rho * ax["y_std"].get<double>();
  }
  return j;
}

ubot::MultiBotSettings settings() {
  ubot::MultiBotSettings s;
  s.f_candidates_hz = {5.0, 9.0, 13.0};
  s.headings = 48;
  return s;
}

}  // namespace

TEST(MultiBotLp, MatchesBruteForceOverEveryBasis) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  for (int trial = 0; trial < 40; ++trial) {
    const int m = 4, n = 11;
    Eigen::MatrixXd A(m, n);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = g(rng);
    Eigen::VectorXd x0(n);
    for (int j = 0; j < n; ++j) x0(j) = trial % 2 ? u(rng) : (j < 3 ? u(rng) : 0.0);
    const Eigen::VectorXd b = A * x0;  // feasible by construction
    const ubot::LpResult r = ubot::solve_min_sum_lp(A, b);
    ASSERT_TRUE(r.feasible) << trial;
    EXPECT_LT((A * r.x - b).norm(), 1e-8) << trial;
    EXPECT_TRUE((r.x.array() >= 0).all());
    EXPECT_NEAR(r.objective, brute_force_min_sum(A, b), 1e-8 * (1 + r.objective)) << trial;
    EXPECT_LE(r.objective, x0.sum() + 1e-9);
  }
}

TEST(MultiBotLp, InfeasibleGivesTheLeastResidualAndSaysSo) {
  // every column in the plane x3 = x4 = 0: b with x3 != 0 is out of reach
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(4, 6);
  A.topRows(2) << 1, 0, -1, 0, 1, 2, 0, 1, 0, -1, 1, -1;
  Eigen::VectorXd b(4);
  b << 2, 3, 5, 0;
  const ubot::LpResult r = ubot::solve_min_sum_lp(A, b);
  EXPECT_FALSE(r.feasible);
  EXPECT_NEAR(r.infeasibility, 5.0, 1e-9);  // the first two rows reached, the third cannot be
  EXPECT_LT((A * r.x - b).head(2).norm(), 1e-9);
}

TEST(MultiBotPlanner, GridVelocitiesAreTheModels) {
  auto j = ubot_test::synthetic_model(40, true, 11, 0.7);
  const auto m1 = model_from(j), m2 = model_from(ubot_test::synthetic_model(40, true, 5, 0.7));
  ubot::MultiBotPlanner p({m1, m2}, settings());
  ASSERT_EQ(p.n_commands(), 3 * 48 + 1);
  for (int k : {0, 17, 60, 143}) {
    EXPECT_LT((p.velocities().block<2, 1>(0, k) - m1.velocity(p.alpha_grid()(k), p.f_grid()(k))).norm(), 1e-12);
    EXPECT_LT((p.velocities().block<2, 1>(2, k) - m2.velocity(p.alpha_grid()(k), p.f_grid()(k))).norm(), 1e-12);
    EXPECT_GT(p.stds().col(k).norm(), 0.0);
  }
  const int off = p.n_commands() - 1;
  EXPECT_EQ(p.f_grid()(off), 0.0);
  EXPECT_LT((p.velocities().block<2, 1>(0, off) - m1.drift_hat_um_s).norm(), 1e-12);
}

TEST(MultiBotPlanner, ClosedLoopOnTheModelsReachesBothGoals) {
  // two bots whose models differ (their own GPs, a0 1.3x): the plant is the models themselves
  const auto m1 = model_from(ubot_test::synthetic_model(40, true, 11, 0.7));
  const auto m2 = model_from(scaled(ubot_test::synthetic_model(40, true, 5, 0.7), 1.3));
  ubot::MultiBotSettings s = settings();
  ubot::MultiBotPlanner p({m1, m2}, s);
  Eigen::MatrixX2d P(2, 2), G(2, 2);
  P << 0, 0, 100, 0;
  G << 80, -120, -60, 90;
  const auto lp = p.plan(P, G);
  ASSERT_TRUE(lp.feasible);
  // the plan's durations move both bots exactly to their goals
  const Eigen::VectorXd moved = p.velocities() * lp.x;
  EXPECT_LT((moved - Eigen::Vector4d(80, -120, -160, 90)).norm(), 1e-6);
  double t = 0.0;
  int frames = 0;
  for (; frames < 30 * 600; ++frames) {
    if ((P - G).rowwise().norm().maxCoeff() < 2.0) break;
    const auto st = p.step(P, G);
    ASSERT_GE(st.column, 0);
    P.row(0) += s.dt_s * p.velocities().block<2, 1>(0, st.column).transpose();
    P.row(1) += s.dt_s * p.velocities().block<2, 1>(2, st.column).transpose();
    t += s.dt_s;
  }
  EXPECT_LT((P - G).rowwise().norm().maxCoeff(), 2.0);
  EXPECT_LT(t, 1.2 * lp.objective + 1.0);  // about the plan's own minimum time
}

TEST(MultiBotPlanner, SeparabilityRefusesEqualAndProportionalBots) {
  const auto j = ubot_test::synthetic_model(40, true, 11, 0.7);
  const auto m1 = model_from(j);
  {
    ubot::MultiBotPlanner p({m1, m1}, settings());
    const auto s = p.separability(0, 1);
    EXPECT_FALSE(s.separable);
    EXPECT_NEAR(s.ratio, 1.0, 1e-9);
    EXPECT_LT(s.residual_um_s, 1e-9 + s.std_um_s * 2);
    Eigen::MatrixX2d P(2, 2), G(2, 2);
    P << 0, 0, 100, 0;
    G << 50, 0, 100, 50;  // bot 1 must move, bot 2 the other way: impossible for equal bots
    EXPECT_FALSE(p.plan(P, G).feasible);
  }
  {
    ubot::MultiBotPlanner p({m1, model_from(scaled(j, 1.3))}, settings());
    const auto s = p.separability(0, 1);
    EXPECT_FALSE(s.separable);
    EXPECT_NEAR(s.ratio, 1.3, 1e-9);
    EXPECT_LT(s.residual_um_s, 1e-8 + 2 * s.std_um_s);
  }
  {
    ubot::MultiBotPlanner p({m1, model_from(ubot_test::synthetic_model(40, true, 5, 0.7))}, settings());
    EXPECT_TRUE(p.separability(0, 1).separable);
  }
  EXPECT_THROW(ubot::MultiBotPlanner({m1}, settings()), std::invalid_argument);
  ubot::MultiBotSettings bad = settings();
  bad.f_candidates_hz = {};
  EXPECT_THROW(ubot::MultiBotPlanner({m1, m1}, bad), std::invalid_argument);
}
