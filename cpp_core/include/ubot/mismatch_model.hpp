// The learned model of one rig and bot, read from the JSON model file of ubot.learn
// (docs/model_format.md):  v(a, f) = a0_hat f [cos a, sin a] + D_hat + mu(a, f).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <stdexcept>
#include <string>

#include "ubot/gp_model.hpp"

namespace ubot {

inline constexpr const char* kModelSchema = "ubot.mismatch-model";
inline constexpr int kModelSchemaVersion = 1;

// A model file that cannot be used; what() names the file (or "<model>") and the problem.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct FeatureMap {
  bool use_f = false;
  double f_offset_hz = 0.0;
  double f_scale_hz = 1.0;
  int dims() const { return use_f ? 3 : 2; }
  Eigen::VectorXd operator()(double alpha_rad, double f_hz) const;
};

// Velocity (µm/s) and its derivatives along alpha and f of the full learned model.
struct VelocityDerivs {
  Eigen::Vector2d v, dv_da, d2v_da2, dv_df, d2v_df2, d2v_dadf;
};

class MismatchModel {
 public:
  double a0_hat_um = 0.0;
  Eigen::Vector2d drift_hat_um_s = Eigen::Vector2d::Zero();
  double gamma_rad = 0.0;
  double f_train_min_hz = 0.0, f_train_max_hz = 0.0;
  FeatureMap features;
  std::array<GpAxis, 2> axes;

  bool f_is_input() const { return features.use_f; }
  // The frequency of a fixed-f model (the learn rows' f).
  double f_fixed_hz() const { return f_is_input() ? 0.5 * (f_train_min_hz + f_train_max_hz) : f_train_min_hz; }

  // Factorise the GPs' covariances so the std is available (O(N^3) per axis).
  void prepare_std();
  bool has_std() const { return axes[0].has_std() && axes[1].has_std(); }

  Eigen::Vector2d gp_mean(double alpha_rad, double f_hz) const;
  Eigen::Vector2d velocity(double alpha_rad, double f_hz) const;
  VelocityDerivs velocity_derivs(double alpha_rad, double f_hz) const;
  // Per-axis posterior std, µm/s: latent (the mean's uncertainty) or with the white
  // noise included (= scikit-learn's predict(return_std=True)).
  Eigen::Vector2d std_latent(double alpha_rad, double f_hz) const;
  Eigen::Vector2d std_with_noise(double alpha_rad, double f_hz) const;
};

// Parse and validate a model; `where` names the source in error messages.
MismatchModel parse_model(const std::string& json_text, const std::string& where = "<model>");
MismatchModel load_model_file(const std::string& path);

}  // namespace ubot
