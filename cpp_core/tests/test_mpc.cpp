// The planner: derivatives against finite differences, the solve against brute force,
// the constraints kept, obstacles avoided.
#include <gtest/gtest.h>

#include <cmath>

#include "test_support.hpp"
#include "ubot/mpc.hpp"

namespace {
ubot::MismatchModel model(bool use_f) {
  auto m = ubot::parse_model(ubot_test::synthetic_model(60, use_f, 11, 0.7).dump());
  m.prepare_std();
  return m;
}

ubot::MpcSettings settings(bool use_f, int horizon) {
  ubot::MpcSettings s;
  // the settings these tests were written for: tight rate limits, a 2-sigma margin on
  // tracking and Brownian noise only, 3 iterations
  s.df_max_hz = 1.0;
  s.dalpha_max_rad = 0.6;
  s.n_sigma = 2.0;
  s.velocity_sigma_um_s = 0.0;
  s.iterations = 3;
  s.horizon = horizon;
  s.f_model_hz = use_f ? 0.0 : 10.0;
  s.f_min_hz = 4.0;
  s.f_max_hz = 14.0;
  s.kappa = 0.5;
  s.w_obs = 50.0;
  s.bot_radius_um = 2.0;
  s.diffusion_um2_s = 0.2;
  return s;
}

Eigen::MatrixX2d circle_ref(int H, double dt) {
  Eigen::MatrixX2d r(H, 2);
  for (int k = 0; k < H; ++k) {
    const double t = (k + 1) * dt;
    r.row(k) << 20 * std::sin(t), 20 * (1 - std::cos(t));
  }
  return r;
}
}  // namespace

TEST(Mpc, ModelDerivativesMatchFiniteDifferences) {
  for (int variant = 0; variant < 4; ++variant) {
    const bool use_f = variant & 1;
    auto s = settings(use_f, 5);
    s.table = variant & 2;
    const ubot::MpcPlanner p(model(use_f), s);
    for (double a : {-2.9, -0.4, 0.3, 1.7}) {
      for (double f : {5.3, 9.1, 12.6}) {
        const double h = 1e-6;
        const auto e = p.eval(a, f);
        const Eigen::Vector2d fa = (p.eval(a + h, f).v - p.eval(a - h, f).v) / (2 * h);
        const Eigen::Vector2d ff = (p.eval(a, f + h).v - p.eval(a, f - h).v) / (2 * h);
        EXPECT_LT((e.dv.col(0) - fa).norm(), 1e-6 * (1 + fa.norm()));
        EXPECT_LT((e.dv.col(1) - ff).norm(), 1e-6 * (1 + ff.norm()));
        const double va = (p.eval(a + h, f).var - p.eval(a - h, f).var) / (2 * h);
        const double vf = (p.eval(a, f + h).var - p.eval(a, f - h).var) / (2 * h);
        EXPECT_NEAR(e.dvar(0), va, 1e-5 * (1 + std::abs(va)));
        EXPECT_NEAR(e.dvar(1), vf, 1e-5 * (1 + std::abs(vf)));
      }
    }
  }
}

TEST(Mpc, VelocityTableFollowsTheModel) {
  for (bool use_f : {false, true}) {
    auto s = settings(use_f, 5);
    const ubot::MpcPlanner fast(model(use_f), s);
    s.table = false;
    const ubot::MpcPlanner exact(model(use_f), s);
    const double tol = use_f ? 1e-4 : 1e-7;
    for (double a = -3.1; a < 3.1; a += 0.173) {
      for (double f : {4.0, 6.37, 9.9, 14.0}) {
        const auto e = exact.eval(a, f), t = fast.eval(a, f);
        EXPECT_LT((t.v - e.v).norm(), tol * (1 + e.v.norm())) << a << " " << f;
        EXPECT_LT((t.dv - e.dv).norm(), 10 * tol * (1 + e.dv.norm())) << a << " " << f;
      }
    }
  }
}

TEST(Mpc, VarianceTableFollowsTheModel) {
  const auto m = model(false);
  const ubot::MpcPlanner p(m, settings(false, 5));
  for (double a = -3.0; a < 3.0; a += 0.31) EXPECT_NEAR(p.eval(a, 7.0).var, m.std_latent(a, 10.0).squaredNorm(), 2e-3 * (1 + m.std_latent(a, 10.0).squaredNorm()));
}

TEST(Mpc, FixedFModelIsScaledByEq2) {
  const auto m = model(false);
  auto s = settings(false, 5);
  s.table = false;  // the exact model (the table is checked against it above)
  const ubot::MpcPlanner p(m, s);
  const Eigen::Vector2d d = m.velocity(0.0, 0.0);
  for (double a : {-1.0, 0.5, 2.0}) {
    EXPECT_LT((p.eval(a, 10.0).v - m.velocity(a, 10.0)).norm(), 1e-12);
    EXPECT_LT((p.eval(a, 5.0).v - (0.5 * (m.velocity(a, 10.0) - d) + d)).norm(), 1e-12);
  }
}

TEST(Mpc, GradientMatchesFiniteDifferencesWithObstaclesAndTheBarrierActive) {
  for (bool use_f : {false, true}) {
    const int H = 8;
    ubot::MpcPlanner p(model(use_f), settings(use_f, H));
    const auto ref = circle_ref(H, 1.0 / 30);
    const Eigen::Vector2d p0(0.3, -0.2);
    const Eigen::RowVector2d bias(0.4, -0.1);
    Eigen::VectorXd u(2 * H);
    for (int k = 0; k < H; ++k) u.segment<2>(2 * k) << 0.1 * k - 0.3, 6.1 + 0.4 * k;
    const auto path = p.predict(p0, bias, u);
    for (int variant = 0; variant < 4; ++variant) {
      const double f_last = variant & 1 ? 0.0 : 7.0;  // from a last command, and from coils off (first frame untied)
      const bool barrier = variant & 2;
      // two obstacles whose margins the predicted path crosses; with the barrier, a third that
      // the first planned position closes on faster than it allows
      std::vector<ubot::MpcObstacle> cells = {{path(3, 0) + 1.0, path(3, 1) + 0.5, 0.5},
                                              {path(6, 0) - 0.8, path(6, 1), 1.0}};
      if (barrier) cells.push_back({path(1, 0) + 2.6, path(1, 1) + 0.3, 0.3});
      p.set_obstacles(cells);
      p.reset(-0.2, f_last);
      if (barrier) {
        const double plain = p.cost(p0, ref, bias, u);
        p.set_barrier(p0);
        EXPECT_GT(p.cost(p0, ref, bias, u), plain + 1e-6);  // the barrier's term is active
      }
      Eigen::VectorXd g(2 * H);
      Eigen::MatrixXd gn(2 * H, 2 * H);
      p.linearise(p0, ref, bias, u, g, gn);
      for (int i = 0; i < 2 * H; ++i) {
        const double h = 1e-6;
        Eigen::VectorXd up = u, um = u;
        up(i) += h;
        um(i) -= h;
        const double fd = (p.cost(p0, ref, bias, up) - p.cost(p0, ref, bias, um)) / (2 * h);
        EXPECT_NEAR(g(i), fd, 1e-4 * (1 + std::abs(fd))) << "use_f " << use_f << " variant " << variant << " i " << i;
      }
      EXPECT_LT((gn - gn.transpose()).norm(), 1e-9);
      EXPECT_GT(gn.ldlt().vectorD().minCoeff(), -1e-9);  // positive semi-definite
    }
  }
}

// H = 2 at one frequency: the plan is two headings; a 400² grid is the brute force.
TEST(Mpc, MatchesBruteForceOnASmallProblem) {
  for (double turn : {0.0, 1.5, -2.5}) {
    auto s = settings(false, 2);
    s.f_min_hz = s.f_max_hz = 10.0;
    s.dalpha_max_rad = 10.0;
    s.iterations = 20;
    ubot::MpcPlanner p(model(false), s);
    Eigen::MatrixX2d ref(2, 2);
    ref << 1.1 * std::cos(turn), 1.1 * std::sin(turn), 2.0 * std::cos(turn + 0.6), 2.0 * std::sin(turn + 0.6);
    const Eigen::Vector2d p0(0, 0);
    const Eigen::RowVector2d bias(0, 0);
    p.reset(turn, 10.0);
    p.step(p0, ref, bias);
    ubot::MpcPlanner judge(model(false), s);  // the cost as it was before the step (from the same last command)
    judge.reset(turn, 10.0);
    const double j_mpc = judge.cost(p0, ref, bias, p.plan() + Eigen::VectorXd::Constant(4, 0.0));
    double j_best = 1e300;
    const int n = 400;
    Eigen::VectorXd u(4);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        u << -M_PI + 2 * M_PI * i / n + turn, 10.0, -M_PI + 2 * M_PI * j / n + turn, 10.0;
        // α enters the smoothness term unwrapped: compare with the nearest turn of each
        u(0) -= 2 * M_PI * std::round((u(0) - turn) / (2 * M_PI));
        u(2) -= 2 * M_PI * std::round((u(2) - u(0)) / (2 * M_PI));
        j_best = std::min(j_best, judge.cost(p0, ref, bias, u));
      }
    }
    EXPECT_LE(j_mpc, j_best + 1e-6 * (1 + j_best)) << "turn " << turn;
  }
}

TEST(Mpc, KeepsBoundsAndRateLimits) {
  auto s = settings(true, 30);
  s.df_max_hz = 0.5;
  s.dalpha_max_rad = 0.2;
  ubot::MpcPlanner p(model(true), s);
  p.reset(0.0, 4.0);
  double a_prev = 0.0, f_prev = 4.0;
  Eigen::Vector2d pos(0, 0);
  for (int frame = 0; frame < 60; ++frame) {
    Eigen::MatrixX2d ref(30, 2);
    for (int k = 0; k < 30; ++k) ref.row(k) << -3.0 * (frame + k + 1), 2.0 * (frame + k + 1);  // fast, backwards
    const auto r = p.step(pos, ref, Eigen::RowVector2d::Zero());
    EXPECT_GE(r.f_hz, s.f_min_hz - 1e-12);
    EXPECT_LE(r.f_hz, s.f_max_hz + 1e-12);
    EXPECT_LE(std::abs(r.f_hz - f_prev), s.df_max_hz + 1e-12);
    const double da = std::remainder(r.alpha_rad - a_prev, 2 * M_PI);
    EXPECT_LE(std::abs(da), s.dalpha_max_rad + 1e-12);
    const auto plan = p.plan();
    for (int k = 1; k < 30; ++k) {
      EXPECT_LE(std::abs(plan(2 * k + 1) - plan(2 * k - 1)), s.df_max_hz + 1e-12);
      EXPECT_LE(std::abs(plan(2 * k) - plan(2 * k - 2)), s.dalpha_max_rad + 1e-12);
    }
    a_prev = r.alpha_rad;
    f_prev = r.f_hz;
    pos += s.dt_s * p.eval(r.alpha_rad, r.f_hz).v;
  }
}

// A cell on the reference: the closed loop on the model itself goes around it.
TEST(Mpc, GoesAroundAnObstacleOnThePath) {
  auto s = settings(false, 30);
  s.kappa = 0.0;
  s.w_obs = 1e3;
  ubot::MpcPlanner p(model(false), s);
  const ubot::MpcObstacle cell{15.0, 0.3, 4.0};
  p.set_obstacles({cell});
  p.reset(0.0, 10.0);
  Eigen::Vector2d pos(0, 0);
  double clearance = 1e9, end_err = 0;
  const double speed = 20.0;  // µm/s along x
  for (int frame = 0; frame < 75; ++frame) {
    Eigen::MatrixX2d ref(30, 2);
    for (int k = 0; k < 30; ++k) ref.row(k) << speed * s.dt_s * (frame + k + 1), 0.0;
    const auto r = p.step(pos, ref, Eigen::RowVector2d::Zero());
    pos += s.dt_s * p.eval(r.alpha_rad, r.f_hz).v;
    clearance = std::min(clearance, (pos - Eigen::Vector2d(cell.x_um, cell.y_um)).norm() - cell.radius_um - s.bot_radius_um);
    end_err = (pos - Eigen::Vector2d(speed * s.dt_s * (frame + 1), 0.0)).norm();
  }
  EXPECT_GT(clearance, 0.0);
  EXPECT_LT(end_err, 3.0);  // back on the path after the cell
}

// The reference turns back: the warm plan, heading the old way, sits where the velocity
// error's gradient in α vanishes; the global-inverse candidate turns the bot round.
TEST(Mpc, GlobalCandidateTurnsWhereTheWarmPlanIsStuck) {
  auto s = settings(true, 30);
  s.kappa = 0.0;
  s.dalpha_max_rad = s.dalpha_max_near_cell_rad = 10.0;
  s.df_max_hz = 10.0;
  double cost[2], alpha[2];
  bool taken[2];
  for (int global = 0; global < 2; ++global) {
    s.global_candidate = global == 1;
    ubot::MpcPlanner p(model(true), s);
    p.reset(0.0, 10.0);
    const double speed = (p.eval(0.0, 10.0).v - p.eval(0.0, 0.0).v).norm();
    const Eigen::Vector2d pos(0, 0);
    Eigen::MatrixX2d ref(30, 2);
    for (int k = 0; k < 30; ++k) ref.row(k) << speed * s.dt_s * (k + 1), 0.0;
    p.step(pos, ref, Eigen::RowVector2d::Zero());
    for (int k = 0; k < 30; ++k) ref.row(k) << -speed * s.dt_s * (k + 1), 0.0;
    const auto r = p.step(pos, ref, Eigen::RowVector2d::Zero());
    cost[global] = r.cost;
    alpha[global] = r.alpha_rad;
    taken[global] = p.global_taken();
  }
  EXPECT_FALSE(taken[0]);
  EXPECT_TRUE(taken[1]);
  EXPECT_LT(cost[1], 0.5 * cost[0]) << cost[0] << " " << cost[1];
  EXPECT_LT(std::abs(std::remainder(alpha[1] - M_PI, 2 * M_PI)), 0.5) << alpha[1];
}

// A cell on the reference: the α rate limit is the near-cell one while it is there.
TEST(Mpc, NearACellTheHeadingRateLimitIsTheNearCellOne) {
  auto s = settings(false, 30);
  s.kappa = 0.0;
  s.dalpha_max_rad = 3.0;
  s.dalpha_max_near_cell_rad = 0.2;
  s.barrier_rate = 0.0;  // the bot starts inside the margin, where the barrier may break the limits to leave it
  ubot::MpcPlanner p(model(false), s);
  p.set_obstacles({ubot::MpcObstacle{3.0, 0.0, 1.0}});
  p.reset(0.0, 10.0);
  Eigen::MatrixX2d ref(30, 2);
  for (int k = 0; k < 30; ++k) ref.row(k) << -0.5 * (k + 1), 0.0;  // backwards, through the cell's margin
  p.step(Eigen::Vector2d(0, 0), ref, Eigen::RowVector2d::Zero());
  const auto plan = p.plan();
  EXPECT_LE(std::abs(plan(0)), 0.2 + 1e-12);
  for (int k = 1; k < 30; ++k) EXPECT_LE(std::abs(plan(2 * k) - plan(2 * k - 2)), 0.2 + 1e-12);
  p.set_obstacles({});
  p.reset(0.0, 10.0);
  p.step(Eigen::Vector2d(0, 0), ref, Eigen::RowVector2d::Zero());
  EXPECT_GT(std::abs(p.plan()(0)), 0.2 + 1e-6);  // without the cell it turns faster
}

TEST(Mpc, TheBarrierKeepsTheBotOutOfAMarginItsTrackingOutweighs) {
  // A reference far ahead, beyond a cell on the line to it: with a weak margin cost the plan
  // cuts through the margin; with the barrier (in the solve, and on the grid where the solve
  // still breaks it) the clearance the model predicts never shrinks by more than
  // barrier_rate per frame, so the bot stays out.
  double worst[2];
  for (int on = 0; on < 2; ++on) {
    auto s = settings(false, 30);
    s.kappa = 0.0;
    s.w_obs = 5.0;
    if (!on) s.barrier_rate = 0.0;  // else the default
    ubot::MpcPlanner p(model(false), s);
    const ubot::MpcObstacle cell{12.0, 0.0, 2.0};
    p.set_obstacles({cell});
    p.reset(0.0, 10.0);
    // the barrier's margin and the clearance from it (one frame ahead, as the planner has it)
    const double sig = std::sqrt(s.position_sigma_um * s.position_sigma_um + 2.0 * s.diffusion_um2_s * s.dt_s);
    const double margin = cell.radius_um + s.bot_radius_um + s.barrier_n_sigma * sig;
    auto clearance = [&](const Eigen::Vector2d& q) { return (q - Eigen::Vector2d(cell.x_um, cell.y_um)).norm() - margin; };
    Eigen::Vector2d q(0.0, 0.3);
    worst[on] = clearance(q);
    for (int frame = 0; frame < 90; ++frame) {
      Eigen::MatrixX2d ref(30, 2);
      for (int k = 0; k < 30; ++k) ref.row(k) << 40.0 + 0.5 * (frame + k + 1), 0.0;
      const auto r = p.step(q, ref, Eigen::RowVector2d::Zero());
      const Eigen::Vector2d next = q + s.dt_s * p.eval(r.alpha_rad, r.f_hz).v;
      if (on) {
        EXPECT_GE(clearance(next), (1.0 - s.barrier_rate) * clearance(q) - 1e-9) << "frame " << frame;
      }
      q = next;
      worst[on] = std::min(worst[on], clearance(q));
    }
  }
  EXPECT_LT(worst[0], -0.5);  // the soft cost alone lets the plan cut through
  EXPECT_GT(worst[1], 0.0);
}

TEST(Mpc, RefusesBadSettingsByName) {
  auto s = settings(false, 30);
  s.f_min_hz = -1;
  try {
    ubot::MpcPlanner p(model(false), s);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("f_min_hz"), std::string::npos);
  }
  s = settings(false, 30);
  s.barrier_rate = 1.5;
  try {
    ubot::MpcPlanner p(model(false), s);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("barrier_rate"), std::string::npos);
  }
}
