#include "ubot/mismatch_model.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

namespace ubot {

using nlohmann::json;

namespace {
constexpr double kPriorMeanScaleRad = 0.05;  // the heading scale solver grids resolve with a grey-box mean
}

Eigen::VectorXd FeatureMap::operator()(double alpha_rad, double f_hz) const {
  Eigen::VectorXd phi(dims());
  phi(0) = std::cos(alpha_rad);
  phi(1) = std::sin(alpha_rad);
  if (use_f) phi(2) = (f_hz - f_offset_hz) / f_scale_hz;
  return phi;
}

namespace {

[[noreturn]] void fail(const std::string& where, const std::string& what) { throw ModelError(where + ": " + what); }

const json& member(const json& obj, const char* key, const std::string& where) {
  if (!obj.is_object()) fail(where, "expected an object");
  auto it = obj.find(key);
  if (it == obj.end()) fail(where, std::string("missing '") + key + "'");
  return *it;
}

double number(const json& obj, const char* key, const std::string& where) {
  const json& v = member(obj, key, where);
  if (!v.is_number() || v.is_boolean()) fail(where + "." + key, "not a number");
  const double x = v.get<double>();
  if (!std::isfinite(x)) fail(where + "." + key, "not a finite number");
  return x;
}

Eigen::VectorXd vector(const json& obj, const char* key, const std::string& where) {
  const json& v = member(obj, key, where);
  if (!v.is_array()) fail(where + "." + key, "expected an array of numbers");
  Eigen::VectorXd out(static_cast<Eigen::Index>(v.size()));
  for (size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number()) fail(where + "." + key, "expected an array of numbers");
    out(static_cast<Eigen::Index>(i)) = v[i].get<double>();
    if (!std::isfinite(out(static_cast<Eigen::Index>(i)))) fail(where + "." + key, "not all numbers are finite");
  }
  return out;
}

Eigen::MatrixXd matrix(const json& obj, const char* key, const std::string& where, Eigen::Index cols) {
  const json& v = member(obj, key, where);
  if (!v.is_array() || v.empty()) fail(where + "." + key, "expected a non-empty array of rows");
  Eigen::MatrixXd out(static_cast<Eigen::Index>(v.size()), cols);
  for (size_t i = 0; i < v.size(); ++i) {
    const json& row = v[i];
    if (!row.is_array() || static_cast<Eigen::Index>(row.size()) != cols) {
      fail(where + "." + key, "row " + std::to_string(i) + " does not have " + std::to_string(cols) + " features");
    }
    for (Eigen::Index j = 0; j < cols; ++j) {
      const json& x = row[static_cast<size_t>(j)];
      if (!x.is_number()) fail(where + "." + key, "row " + std::to_string(i) + " holds a non-number");
      out(static_cast<Eigen::Index>(i), j) = x.get<double>();
      if (!std::isfinite(out(static_cast<Eigen::Index>(i), j))) fail(where + "." + key, "not all numbers are finite");
    }
  }
  return out;
}

GpAxis parse_axis(const json& a, const std::string& where, int dims) {
  GpAxis gp;
  const json& k = member(a, "kernel", where);
  const json& type = member(k, "type", where + ".kernel");
  if (!type.is_string() || type.get<std::string>() != "constant*rbf+white") fail(where + ".kernel.type", "unsupported kernel");
  gp.constant = number(k, "constant", where + ".kernel");
  gp.noise_level = number(k, "noise_level", where + ".kernel");
  gp.length_scale = vector(k, "length_scale", where + ".kernel");
  gp.jitter = number(a, "jitter", where);
  gp.y_mean = number(a, "y_mean", where);
  gp.y_std = number(a, "y_std", where);
  if (gp.length_scale.size() != dims) fail(where + ".kernel.length_scale", "expected " + std::to_string(dims) + " length scales");
  if (!(gp.constant > 0) || !(gp.y_std > 0) || gp.noise_level < 0 || gp.jitter < 0 || (gp.length_scale.array() <= 0).any()) {
    fail(where, "hyperparameters must be positive");
  }
  gp.inputs = matrix(a, "inputs", where, dims);
  gp.dual_weights = vector(a, "dual_weights", where);
  if (gp.dual_weights.size() != gp.inputs.rows()) {
    fail(where, std::to_string(gp.inputs.rows()) + " inputs but " + std::to_string(gp.dual_weights.size()) + " dual weights");
  }
  if ((gp.inputs.leftCols(2).rowwise().squaredNorm().array() - 1.0).abs().maxCoeff() > 1e-6) {
    fail(where + ".inputs", "the first two features are not (cos a, sin a)");
  }
  gp.prepare(false);
  return gp;
}

Eigen::MatrixXd dense(const json& obj, const char* key, const std::string& where) {
  const json& v = member(obj, key, where);
  if (!v.is_array() || v.empty() || !v[0].is_array()) fail(where + "." + key, "expected a non-empty array of rows");
  return matrix(obj, key, where, static_cast<Eigen::Index>(v[0].size()));
}

SpectralAxis parse_spectral_axis(const json& a, const std::string& where, bool use_f) {
  SpectralAxis ax;
  const json& k = member(a, "kernel", where);
  const json& type = member(k, "type", where + ".kernel");
  if (!type.is_string() || type.get<std::string>() != "circular-rbf*rbf-f") fail(where + ".kernel.type", "unsupported kernel");
  ax.amplitude = number(k, "amplitude", where + ".kernel");
  ax.length_scale_rad = number(k, "length_scale_rad", where + ".kernel");
  const json& lf = member(k, "length_scale_f", where + ".kernel");
  if (lf.is_null() == use_f) fail(where + ".kernel.length_scale_f", "must be given exactly when f is an input");
  ax.length_scale_f = use_f ? number(k, "length_scale_f", where + ".kernel") : 0.0;
  if (use_f && !(ax.length_scale_f > 0)) fail(where + ".kernel.length_scale_f", "must be positive");
  ax.y_mean = number(a, "y_mean", where);
  ax.observation_var = number(a, "observation_var", where);
  ax.sqrt_weights = vector(a, "sqrt_weights", where);
  ax.f_points = vector(a, "f_points", where);
  ax.f_projector = dense(a, "f_projector", where);
  ax.mean_weights = vector(a, "mean_weights", where);
  ax.posterior_cov = dense(a, "posterior_cov", where);
  try {
    ax.validate();
  } catch (const std::invalid_argument& e) {
    fail(where, e.what());
  }
  return ax;
}

}  // namespace

namespace {
MismatchModel parse_model_impl(const json& d, const std::string& where);
}

MismatchModel parse_model(const std::string& text, const std::string& where) {
  json d;
  try {
    d = json::parse(text);
  } catch (const json::exception& e) {  // parse errors, and number overflow (out_of_range)
    fail(where, std::string("corrupt model file (") + e.what() + ")");
  }
  try {
    return parse_model_impl(d, where);
  } catch (const json::exception& e) {
    fail(where, std::string("invalid model file (") + e.what() + ")");
  }
}

namespace {
RollingMean parse_rolling_mean(const json& d, const std::string& where, bool use_f) {
  if (!use_f) fail(where, "only a model with f as an input has one");
  RollingMean r;
  r.on = true;
  r.a_um = number(d, "a_um", where);
  r.f_stepout_hz = number(d, "f_stepout_hz", where);
  if (!(r.a_um > 0 && r.f_stepout_hz > 0)) fail(where, "a_um and f_stepout_hz must be positive");
  r.gamma_rad = number(d, "gamma_rad", where);
  const Eigen::VectorXd g = vector(d, "coil_gain", where);
  if (g.size() != 3) fail(where + ".coil_gain", "expected 3 numbers");
  r.coil_gain = g;
  const Eigen::MatrixXd tilt = matrix(d, "slide_from_coil", where, 3), cam = matrix(d, "camera_from_slide", where, 2);
  if (tilt.rows() != 3) fail(where + ".slide_from_coil", "expected 3 rows");
  if (cam.rows() != 2) fail(where + ".camera_from_slide", "expected 2 rows");
  r.slide_from_coil = tilt;
  r.camera_from_slide = cam;
  return r;
}

void parse_stepout_mean(const json& d, const std::string& where, bool use_f, PriorMean& out) {
  if (use_f) fail(where, "a 'stepout' mean is for a model without f as an input");
  static const char* names[PriorMean::kStepoutParams] = {"log_a_um",   "log_f_stepout_hz", "log_gain_y",
                                                         "log_gain_z", "tilt_x_rad",       "tilt_y_rad",
                                                         "camera_rotation_rad"};
  const json& p = member(d, "params", where);
  PriorMean::StepoutParams params;
  for (int j = 0; j < PriorMean::kStepoutParams; ++j) params(j) = number(p, names[j], where + ".params");
  const double f = number(d, "f_hz", where);
  if (!(f > 0)) fail(where + ".f_hz", "must be positive");
  const json& rows = member(d, "params_cov_factor", where);
  if (!rows.is_array() || (!rows.empty() && rows.size() != PriorMean::kStepoutParams)) {
    fail(where + ".params_cov_factor", "expected 7 rows");
  }
  Eigen::MatrixXd factor(PriorMean::kStepoutParams, 0);
  if (!rows.empty()) {
    if (!rows[0].is_array()) fail(where + ".params_cov_factor", "expected 7 rows");
    factor = matrix(d, "params_cov_factor", where, static_cast<Eigen::Index>(rows[0].size()));
  }
  out.set_stepout(params, number(d, "gamma_rad", where), f, factor);
}

// A version 2 file's step-out series, kept on the axes (or a version 3 file's, as such).
void set_axis_series(SpectralAxis& ax, const json& a, const char* coef, const char* factor, const std::string& where) {
  ax.prior_mean = vector(a, coef, where);
  auto e = a.find(factor);
  if (e != a.end() && !e->is_null()) ax.prior_cov_factor = dense(a, factor, where);
  try {
    ax.validate();
  } catch (const std::invalid_argument& err) {
    fail(where, err.what());
  }
}

// A version 3 file's prior_mean block (docs/model_format.md).
void parse_prior_mean(const json& d, const std::string& where, MismatchModel& m) {
  const json& kind = member(d, "kind", where);
  const std::string k = kind.is_string() ? kind.get<std::string>() : "";
  if (k == "rolling") {
    m.prior_mean.kind = PriorMean::Kind::kRolling;
    m.prior_mean.physics = parse_rolling_mean(d, where, m.features.use_f);
  } else if (k == "stepout") {
    parse_stepout_mean(d, where, m.features.use_f, m.prior_mean);
  } else if (k == "fourier_series") {
    if (m.features.use_f) fail(where, "only a fixed-f model has a step-out series");
    const json& axes = member(d, "axes", where);
    if (!axes.is_array() || axes.size() != 2) fail(where + ".axes", "expected one series per axis (2)");
    for (size_t i = 0; i < 2; ++i) {
      set_axis_series(m.spectral[i], axes[i], "coefficients", "cov_factor", where + ".axes[" + std::to_string(i) + "]");
    }
  } else {
    fail(where + ".kind", "unknown prior mean (known: stepout, rolling, fourier_series)");
  }
}

MismatchModel parse_model_impl(const json& d, const std::string& where) {
  if (!d.is_object()) fail(where, "not a ubot model file (top level is not an object)");
  auto schema = d.find("schema");
  if (schema == d.end() || !schema->is_string() || schema->get<std::string>() != kModelSchema) {
    fail(where, "not a ubot model file (schema is not ubot.mismatch-model)");
  }
  auto version = d.find("version");
  if (version == d.end() || !version->is_number_integer() ||
      version->get<long long>() < 1 || version->get<long long>() > kModelSchemaVersion) {
    fail(where, "model schema version is not supported (this ubot reads 1, 2, 3)");
  }
  MismatchModel m;
  m.version = static_cast<int>(version->get<long long>());
  m.a0_hat_um = number(d, "a0_hat_um", where);
  if (!(m.a0_hat_um > 0)) fail(where + ".a0_hat_um", "must be positive");
  const Eigen::VectorXd drift = vector(d, "drift_hat_um_s", where);
  if (drift.size() != 2) fail(where + ".drift_hat_um_s", "expected 2 numbers");
  m.drift_hat_um_s = drift;
  m.gamma_rad = number(d, "gamma_rad", where);
  const Eigen::VectorXd ftr = vector(d, "f_train_hz", where);
  if (ftr.size() != 2 || ftr(0) < 0 || ftr(1) < ftr(0)) fail(where + ".f_train_hz", "expected [min, max] with 0 <= min <= max");
  m.f_train_min_hz = ftr(0);
  m.f_train_max_hz = ftr(1);
  const json& feats = member(d, "features", where);
  const json& names = member(feats, "names", where + ".features");
  const json two = json::array({"cos_alpha", "sin_alpha"});
  const json three = json::array({"cos_alpha", "sin_alpha", "f_scaled"});
  if (names != two && names != three) fail(where + ".features.names", "unsupported feature names");
  m.features.use_f = names == three;
  m.features.f_offset_hz = number(feats, "f_offset_hz", where + ".features");
  m.features.f_scale_hz = number(feats, "f_scale_hz", where + ".features");
  if (!(m.features.f_scale_hz > 0)) fail(where + ".features.f_scale_hz", "must be positive");
  const json& axes = member(d, "axes", where);
  if (!axes.is_array() || axes.size() != 2) fail(where + ".axes", "expected a list of 2 GP axes");
  for (size_t i = 0; i < 2; ++i) {
    const std::string w = where + ".axes[" + std::to_string(i) + "]";
    if (m.version == 1) {
      m.axes[i] = parse_axis(axes[i], w, m.features.dims());
    } else {
      m.spectral[i] = parse_spectral_axis(axes[i], w, m.features.use_f);
    }
  }
  if (m.structured()) {
    m.lag_s = number(d, "lag_s", where);
    m.dt_s = number(d, "dt_s", where);
    if (m.lag_s < 0 || !(m.dt_s > 0)) fail(where, "lag_s must be >= 0 and dt_s > 0");
  }
  if (m.version == 2) {  // a step-out series on the axes, or a rolling mean
    for (size_t i = 0; i < 2; ++i) {
      const std::string w = where + ".axes[" + std::to_string(i) + "]";
      auto pm = axes[i].find("prior_mean");
      if (pm == axes[i].end() || pm->is_null()) continue;
      if (m.features.use_f) fail(w + ".prior_mean", "only a fixed-f model has a step-out prior mean");
      set_axis_series(m.spectral[i], axes[i], "prior_mean", "prior_mean_cov_factor", w);
    }
    auto rm = d.find("rolling_mean");
    if (rm != d.end() && !rm->is_null()) {
      m.prior_mean.kind = PriorMean::Kind::kRolling;
      m.prior_mean.physics = parse_rolling_mean(*rm, where + ".rolling_mean", m.features.use_f);
    }
  } else if (m.version == 3) {
    for (size_t i = 0; i < 2; ++i) {
      auto pm = axes[i].find("prior_mean");
      if (pm != axes[i].end() && !pm->is_null()) {
        fail(where + ".axes[" + std::to_string(i) + "].prior_mean", "a version 3 file keeps its prior mean in 'prior_mean'");
      }
    }
    auto pm = d.find("prior_mean");
    if (pm != d.end() && !pm->is_null()) parse_prior_mean(*pm, where + ".prior_mean", m);
  }
  return m;
}
}  // namespace

MismatchModel load_model_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ModelError(path + ": cannot read model file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_model(ss.str(), path);
}

void MismatchModel::prepare_std() {
  if (version == 1) {
    for (auto& ax : axes) ax.prepare(true);
  }
}

bool MismatchModel::has_std() const { return structured() || (axes[0].has_std() && axes[1].has_std()); }

double MismatchModel::alpha_length_scale() const {
  if (structured()) {
    // a step-out series of K harmonics varies on ~1/K rad
    double ls = std::min(spectral[0].length_scale_rad, spectral[1].length_scale_rad);
    for (const auto& ax : spectral) {
      if (ax.prior_harmonics() > 0) ls = std::min(ls, 1.0 / ax.prior_harmonics());
    }
    // a grey-box mean's step-out dips are 0.3-0.7 rad wide, their edges sharper
    return prior_mean.on() ? std::min(ls, kPriorMeanScaleRad) : ls;
  }
  double ls = std::numeric_limits<double>::infinity();
  for (const auto& ax : axes) ls = std::min({ls, ax.length_scale(0), ax.length_scale(1)});
  return ls;
}

double MismatchModel::f_length_scale_hz() const {
  if (!f_is_input()) return std::numeric_limits<double>::infinity();
  const double l = structured() ? std::min(spectral[0].length_scale_f, spectral[1].length_scale_f)
                                : std::min(axes[0].length_scale(2), axes[1].length_scale(2));
  return l * features.f_scale_hz;
}

void MismatchModel::set_mean_weights(int axis, const Eigen::VectorXd& w) {
  if (!structured()) throw std::invalid_argument("set_mean_weights: only a structured model has feature weights");
  if (axis < 0 || axis > 1) throw std::invalid_argument("set_mean_weights: axis must be 0 or 1");
  if (w.size() != spectral[axis].size()) {
    throw std::invalid_argument("set_mean_weights: expected " + std::to_string(spectral[axis].size()) + " weights");
  }
  if (!w.allFinite()) throw std::invalid_argument("set_mean_weights: weights are not finite");
  spectral[axis].mean_weights = w;
}

namespace {
double scaled_f(const FeatureMap& fm, double f) { return fm.use_f ? (f - fm.f_offset_hz) / fm.f_scale_hz : 0.0; }
}  // namespace

Eigen::Vector2d MismatchModel::prior_error(double alpha, double f) const {
  if (!prior_mean.on() || !(f > 0)) return Eigen::Vector2d::Zero();
  return prior_mean.error(alpha, f_is_input() ? f : f_fixed_hz(), a0_hat_um);
}

void MismatchModel::prior_alpha_derivs(double alpha, double f, Eigen::Vector2d& e, Eigen::Vector2d& e1,
                                       Eigen::Vector2d& e2) const {
  const double h = kPriorStepRad;
  const Eigen::Vector2d ep = prior_error(alpha + h, f), em = prior_error(alpha - h, f);
  e = prior_error(alpha, f);
  e1 = (ep - em) / (2 * h);
  e2 = (ep - 2 * e + em) / (h * h);
}

Eigen::Vector2d MismatchModel::gp_mean(double alpha, double f) const {
  if (!(f > 0)) return Eigen::Vector2d::Zero();  // field off: the bot only drifts (D_hat)
  if (structured()) {
    const double fs = scaled_f(features, f);
    const Eigen::Vector2d gp(spectral[0].mean(alpha, fs), spectral[1].mean(alpha, fs));
    return prior_mean.on() ? Eigen::Vector2d(gp + prior_error(alpha, f)) : gp;
  }
  const Eigen::VectorXd phi = features(alpha, f);
  return {axes[0].mean(phi), axes[1].mean(phi)};
}

Eigen::Vector2d MismatchModel::velocity(double alpha, double f) const {
  return a0_hat_um * f * Eigen::Vector2d(std::cos(alpha), std::sin(alpha)) + drift_hat_um_s + gp_mean(alpha, f);
}

VelocityDerivs MismatchModel::velocity_derivs(double alpha, double f) const {
  const double c = std::cos(alpha), s = std::sin(alpha);
  VelocityDerivs out;
  const bool on = f > 0;  // field off: no learned error (it was learned from f > 0 rows)
  MeanDerivs mx{}, my{};
  if (on && structured()) {
    const double fs = scaled_f(features, f);
    mx = spectral[0].mean_derivs(alpha, fs, features.f_scale_hz);
    my = spectral[1].mean_derivs(alpha, fs, features.f_scale_hz);
  } else if (on) {
    const Eigen::VectorXd phi = features(alpha, f);
    mx = axes[0].mean_derivs(alpha, phi, features.f_scale_hz);
    my = axes[1].mean_derivs(alpha, phi, features.f_scale_hz);
  }
  if (on && prior_mean.on()) {
    // the physics' derivatives by central differences (its Adler root has a corner at the
    // step-out, where no closed form is smoother): steps far below its ~0.1 rad, ~0.1 Hz features
    const double ha = kPriorStepRad, hf = 1e-4 * std::max(1.0, f);
    auto e = [&](double da, double df) { return prior_error(alpha + da, f + df); };
    Eigen::Vector2d e0, da, d2a;
    prior_alpha_derivs(alpha, f, e0, da, d2a);
    const Eigen::Vector2d efp = e(0, hf), efm = e(0, -hf);
    const Eigen::Vector2d mixed = (e(ha, hf) - e(ha, -hf) - e(-ha, hf) + e(-ha, -hf)) / (4 * ha * hf);
    const Eigen::Vector2d df = (efp - efm) / (2 * hf), d2f = (efp - 2 * e0 + efm) / (hf * hf);
    MeanDerivs* ms[2] = {&mx, &my};
    for (int k = 0; k < 2; ++k) {
      ms[k]->value += e0(k);
      ms[k]->d_alpha += da(k);
      ms[k]->d2_alpha += d2a(k);
      ms[k]->d_f += df(k);
      ms[k]->d2_f += d2f(k);
      ms[k]->d_alpha_f += mixed(k);
    }
  }
  const double af = a0_hat_um * f;
  out.v = Eigen::Vector2d(af * c + drift_hat_um_s(0) + mx.value, af * s + drift_hat_um_s(1) + my.value);
  out.dv_da = Eigen::Vector2d(-af * s + mx.d_alpha, af * c + my.d_alpha);
  out.d2v_da2 = Eigen::Vector2d(-af * c + mx.d2_alpha, -af * s + my.d2_alpha);
  out.dv_df = Eigen::Vector2d(a0_hat_um * c + mx.d_f, a0_hat_um * s + my.d_f);
  out.d2v_df2 = Eigen::Vector2d(mx.d2_f, my.d2_f);
  out.d2v_dadf = Eigen::Vector2d(-a0_hat_um * s + mx.d_alpha_f, a0_hat_um * c + my.d_alpha_f);
  return out;
}

namespace {
Eigen::Vector2d latent_var(const MismatchModel& m, double alpha, double f) {
  if (m.structured()) {
    const double fs = scaled_f(m.features, f);
    const Eigen::Vector2d gp(m.spectral[0].latent_variance(alpha, fs), m.spectral[1].latent_variance(alpha, fs));
    return gp + m.prior_mean.variance(alpha, m.f_is_input() ? f : m.f_fixed_hz());
  }
  const Eigen::VectorXd phi = m.features(alpha, f);
  return {m.axes[0].latent_variance(phi), m.axes[1].latent_variance(phi)};
}

Eigen::Vector2d noise_var(const MismatchModel& m) {
  if (m.structured()) return {m.spectral[0].observation_var, m.spectral[1].observation_var};
  return {m.axes[0].noise_variance(), m.axes[1].noise_variance()};
}
}  // namespace

double MismatchModel::latent_variance_sum(double alpha, double f) const {
  if (!(f > 0)) return 0.0;
  return latent_var(*this, alpha, f).sum();
}

Eigen::Vector2d MismatchModel::std_latent(double alpha, double f) const {
  if (!(f > 0)) return Eigen::Vector2d::Zero();
  return latent_var(*this, alpha, f).cwiseSqrt();
}

Eigen::Vector2d MismatchModel::std_with_noise(double alpha, double f) const {
  if (!(f > 0)) return noise_var(*this).cwiseSqrt();
  return (latent_var(*this, alpha, f) + noise_var(*this)).cwiseSqrt();
}

}  // namespace ubot
