// What the heading solvers share: their result, and the grid size for a model.
#pragma once

#include <Eigen/Dense>

#include "ubot/mismatch_model.hpp"

namespace ubot {

enum class SolveStatus { kOk = 0, kNonFiniteInput = 1, kOutOfRange = 2 };
const char* solve_status_name(SolveStatus s);

struct SolveResult {
  SolveStatus status = SolveStatus::kOk;
  double alpha_rad = 0.0;
  double f_hz = 0.0;
  double cost = 0.0;                               // J at the solution, µm²/s²
  Eigen::Vector2d v_pred = Eigen::Vector2d::Zero();  // learned-model velocity there, µm/s
  int polished = 0;                                // brackets polished
};

// Grid size for a model's alpha length scale (rad): >= 10 points per length scale.
int default_grid_size(const MismatchModel& model);

}  // namespace ubot
