// The route past a cell on the reference (docs/planner.md, "The route past a cell").
#include <algorithm>
#include <cmath>

#include "ubot/mpc.hpp"

namespace ubot {

namespace {
constexpr double kDetourExtraUm = 1.0;  // a detour guide keeps this far outside the margin
constexpr double kSwitchRatio = 0.8;    // the route changes side only for a 20 % cheaper pursuit
}  // namespace

bool MpcPlanner::detour_reference(const Eigen::MatrixX2d& ref, const MpcObstacle& o, int side,
                                  Eigen::MatrixX2d& guide) const {
  // The reference pushed out of the obstacle's margin (plus a little) on one side of its
  // chord through the obstacle: a route in one homotopy class, to start the solve from.
  const int H = s_.horizon;
  const Eigen::Vector2d c(o.x_um, o.y_um);
  int first = -1, last = -1;
  for (int k = 0; k < H; ++k) {
    if ((ref.row(k).transpose() - c).norm() < margin_um(k + 1, o) + kDetourExtraUm) {
      if (first < 0) first = k;
      last = k;
    }
  }
  if (first < 0) return false;
  Eigen::Vector2d chord = ref.row(last).transpose() - ref.row(first).transpose();
  if (chord.norm() < 1e-6) chord = c - ref.row(std::max(first - 1, 0)).transpose();
  if (chord.norm() < 1e-6) chord = Eigen::Vector2d(1.0, 0.0);
  const Eigen::Vector2d n = side * Eigen::Vector2d(-chord(1), chord(0)).normalized();
  guide = ref;
  for (int k = first; k <= last; ++k) {
    const Eigen::Vector2d w = ref.row(k).transpose() - c;
    const double M = margin_um(k + 1, o) + kDetourExtraUm, b = w.dot(n), q = w.squaredNorm() - M * M;
    if (q >= 0) continue;                       // this point is clear already
    const double t = -b + std::sqrt(b * b - q);  // the root on the side n points to (t > 0)
    guide.row(k) = (ref.row(k).transpose() + t * n).transpose();
  }
  return true;
}

double MpcPlanner::pursuit_cost(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref,
                                const Eigen::MatrixX2d& guide) const {
  // A point that heads for the guide at the bot's top speed: how closely it keeps to the
  // reference (the tracking terms of the cost).  No optimisation: O(H).
  const double step_max = (a0_est_ * s_.f_max_hz + drift_.norm()) * s_.dt_s;
  Eigen::Vector2d p = p0;
  double c = 0;
  for (int k = 0; k < s_.horizon; ++k) {
    const Eigen::Vector2d to = guide.row(k).transpose() - p;
    const double n = to.norm();
    p += n > step_max ? Eigen::Vector2d(to * (step_max / n)) : to;
    const double w = k + 1 == s_.horizon ? 1.0 + s_.w_terminal : 1.0;
    c += w * (p - ref.row(k).transpose()).squaredNorm();
  }
  return c;
}

int MpcPlanner::nearest_cell_on(const Eigen::MatrixX2d& ref) const {
  int nearest = -1;
  double best = kDetourExtraUm;
  for (int i = 0; i < static_cast<int>(obstacles_.size()); ++i) {
    const auto& o = obstacles_[i];
    for (int k = 0; k < s_.horizon; ++k) {
      const double d = (ref.row(k).transpose() - Eigen::Vector2d(o.x_um, o.y_um)).norm() - margin_um(k + 1, o);
      if (d < best) {
        best = d;
        nearest = i;
      }
    }
  }
  return nearest;
}

double MpcPlanner::choose_route(const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias,
                                double J, int& done, int nearest) {
  const int H = s_.horizon;
  // Gauss–Newton only finds the optimum of the route it starts on, and a horizon of a
  // second cannot tell a detour that loses the path from one that keeps it.  So the route
  // past the nearest cell the reference crosses is chosen apart from the solve: each side's
  // detour (the reference pushed out of the margin on that side) is pursued at the bot's top
  // speed, and the side whose pursuit stays closer to the reference wins, with hysteresis.
  // When the plan runs on the other side it restarts from the chosen side's detour.
  // a restart last frame, onto the route around the same cell on the same side
  const bool restarted_last = detour_taken_;
  const int last_obstacle = route_obstacle_, last_turn = route_turn_;
  detour_taken_ = false;
  if (nearest < 0) {
    route_obstacle_ = -1;
  } else {
    // the two sides, labelled by the turn each detour makes about the cell (+1 counter-
    // clockwise, −1 clockwise): a label that does not change as the horizon slides on
    Eigen::MatrixX2d guide[2];
    double pursuit[2];
    int turn[2];
    const Eigen::Vector2d c(obstacles_[nearest].x_um, obstacles_[nearest].y_um);
    for (int j = 0; j < 2; ++j) {
      detour_reference(ref, obstacles_[nearest], j == 0 ? 1 : -1, guide[j]);
      pursuit[j] = pursuit_cost(p0, ref, guide[j]);
      double swept = 0;
      Eigen::Vector2d prev = p0 - c;
      for (int k = 0; k < H; ++k) {
        const Eigen::Vector2d w = guide[j].row(k).transpose() - c;
        swept += std::atan2(prev(0) * w(1) - prev(1) * w(0), prev.dot(w));
        prev = w;
      }
      turn[j] = swept >= 0 ? 1 : -1;
    }
    if (turn[0] == turn[1]) turn[1] = -turn[0];  // both barely turn: keep them apart
    const int better = pursuit[0] <= pursuit[1] ? 0 : 1;
    const int current = turn[0] == route_turn_ ? 0 : 1;
    const int turn_before = route_obstacle_ == nearest ? route_turn_ : 0;
    if (route_obstacle_ != nearest || pursuit[better] < kSwitchRatio * pursuit[current]) route_turn_ = turn[better];
    route_obstacle_ = nearest;
    // a route just chosen holds the plan to it, ambiguous or not: left alone, the solve
    // settles on whichever side it drifts to, against the choice
    const bool chosen_now = route_turn_ != turn_before;
    route_side_ = turn[0] == route_turn_ ? 0 : 1;
    // the side the plan runs on: the detour its predicted path keeps closer to
    const Eigen::MatrixX2d path = predict(p0, bias, u_).bottomRows(H);
    const double d0 = (path - guide[0]).rowwise().squaredNorm().sum(), d1 = (path - guide[1]).rowwise().squaredNorm().sum();
    const double d_route = route_side_ == 0 ? d0 : d1, d_other = route_side_ == 0 ? d1 : d0;
    if (d_route > (chosen_now ? 1.0 : 2.0) * d_other) {  // on the other side (clearly, unless the route is new)
      cold_start(p0, guide[route_side_], bias, u_);
      int d = 0;
      // a cold plan takes 4× a warm one's iterations, except right after another restart,
      // when the guide has barely moved: a bot held behind a cell restarts frame after frame
      const bool again = restarted_last && last_obstacle == nearest && last_turn == route_turn_;
      J = refine(p0, ref, bias, u_, (again ? 1 : 4) * s_.iterations, d);
      done += d;
      detour_taken_ = true;
    }
  }
  return J;
}

}  // namespace ubot
