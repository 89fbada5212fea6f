// Synthetic model files for the C++ tests: random support points on the unit circle (and
// in f), random dual weights, fixed hyperparameters.
#pragma once

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

namespace ubot_test {

inline nlohmann::json synthetic_model(int n, bool use_f, unsigned seed = 7, double ls = 0.6) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ang(-M_PI, M_PI), unit(0.0, 1.0), w(-2.0, 2.0);
  nlohmann::json axes = nlohmann::json::array();
  for (int ax = 0; ax < 2; ++ax) {
    nlohmann::json inputs = nlohmann::json::array(), dual = nlohmann::json::array();
    for (int i = 0; i < n; ++i) {
      const double a = ang(rng);
      nlohmann::json row = {std::cos(a), std::sin(a)};
      if (use_f) row.push_back(unit(rng));
      inputs.push_back(row);
      dual.push_back(w(rng) / std::sqrt(static_cast<double>(n)));
    }
    nlohmann::json ls_arr = {ls * (1.0 + 0.2 * ax), ls};
    if (use_f) ls_arr.push_back(0.4);
    axes.push_back({{"name", ax ? "y" : "x"},
                    {"kernel", {{"type", "constant*rbf+white"}, {"constant", 1.3}, {"length_scale", ls_arr}, {"noise_level", 0.2}}},
                    {"jitter", 1e-10},
                    {"y_mean", 0.4 - ax},
                    {"y_std", 2.5},
                    {"inputs", inputs},
                    {"dual_weights", dual}});
  }
  nlohmann::json names = {"cos_alpha", "sin_alpha"};
  if (use_f) names.push_back("f_scaled");
  return {{"schema", "ubot.mismatch-model"},
          {"version", 1},
          {"a0_hat_um", 3.2},
          {"drift_hat_um_s", {1.2, -0.8}},
          {"gamma_rad", M_PI / 2},
          {"f_train_hz", use_f ? nlohmann::json({4.0, 14.0}) : nlohmann::json({10.0, 10.0})},
          {"features", {{"names", names}, {"f_offset_hz", use_f ? 4.0 : 0.0}, {"f_scale_hz", use_f ? 10.0 : 1.0}}},
          {"axes", axes}};
}

}  // namespace ubot_test
