// The learned model of one rig and bot, read from the JSON model file of ubot.learn
// (docs/model_format.md):  v(a, f) = a0_hat f [cos a, sin a] + D_hat + mu(a, f).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <stdexcept>
#include <string>

#include "ubot/gp_model.hpp"
#include "ubot/prior_mean.hpp"
#include "ubot/spectral_axis.hpp"

namespace ubot {

inline constexpr const char* kModelSchema = "ubot.mismatch-model";
inline constexpr int kModelSchemaVersion = 3;  // the newest; versions 1 and 2 still load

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
  int version = 1;
  std::array<GpAxis, 2> axes;          // version 1: exact GP sums over the training points
  std::array<SpectralAxis, 2> spectral;  // versions 2 and 3: the structured GP in feature space
  double lag_s = 0.0;  // command-to-motion delay (s) the controllers compensate (structured)
  double dt_s = 0.0;   // frame interval of the training log (structured)
  // The grey-box physics the axes are learned around (structured; off without one); a
  // fixed-f model evaluates it at its learned f (prior_error).
  PriorMean prior_mean;

  bool structured() const { return version >= 2; }
  bool f_is_input() const { return features.use_f; }
  // The smallest heading length scale of the two axes (rad on the unit circle) and the
  // smallest frequency length scale (Hz; infinity when f is fixed).
  double alpha_length_scale() const;
  double f_length_scale_hz() const;
  // Terms of the x axis' mean: support points (version 1) or feature weights (version 2).
  Eigen::Index n_terms() const { return structured() ? spectral[0].size() : axes[0].size(); }
  // Sum over the axes of the latent variance, (µm/s)^2 (prepare_std first for version 1).
  double latent_variance_sum(double alpha_rad, double f_hz) const;
  // Version 2: replace an axis' posterior mean weights (online learning); O(M).
  void set_mean_weights(int axis, const Eigen::VectorXd& w);
  // The frequency of a fixed-f model (the learn rows' f).
  double f_fixed_hz() const { return f_is_input() ? 0.5 * (f_train_min_hz + f_train_max_hz) : f_train_min_hz; }

  // Factorise the GPs' covariances so the std is available (O(N^3) per axis).
  void prepare_std();
  bool has_std() const;

  Eigen::Vector2d gp_mean(double alpha_rad, double f_hz) const;  // mu, the prior mean's share included
  // The prior mean's share of mu (0 without one, or with the field off), at the learned f
  // on a fixed-f model.
  Eigen::Vector2d prior_error(double alpha_rad, double f_hz) const;
  // It and its first two heading derivatives, by central differences of kPriorStepRad (its
  // Adler root has a corner at the step-out, where no closed form is smoother).
  void prior_alpha_derivs(double alpha_rad, double f_hz, Eigen::Vector2d& e, Eigen::Vector2d& e1,
                          Eigen::Vector2d& e2) const;
  static constexpr double kPriorStepRad = 1e-4;  // far below the width of its dips (~0.1 rad)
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
