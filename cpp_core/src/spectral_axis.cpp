#include "ubot/spectral_axis.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace ubot {

namespace {
// a(alpha) = sqrt_weights .* [1, cos a, sin a, ..., cos Ka, sin Ka] and its alpha derivative.
void circle(const Eigen::VectorXd& sw, double alpha, Eigen::VectorXd& a, Eigen::VectorXd* da) {
  const Eigen::Index n = sw.size();
  const int k_max = static_cast<int>((n - 1) / 2);
  a.resize(n);
  if (da) da->resize(n);
  a(0) = sw(0);
  if (da) (*da)(0) = 0.0;
  const double c1 = std::cos(alpha), s1 = std::sin(alpha);
  double ck = c1, sk = s1;
  for (int k = 1; k <= k_max; ++k) {
    a(2 * k - 1) = sw(2 * k - 1) * ck;
    a(2 * k) = sw(2 * k) * sk;
    if (da) {
      (*da)(2 * k - 1) = -k * sw(2 * k - 1) * sk;
      (*da)(2 * k) = k * sw(2 * k) * ck;
    }
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
}
// The prior mean's value and alpha derivatives (up to the second) at alpha.
void prior_series(const Eigen::VectorXd& c, double alpha, double& g, double& g1, double& g2) {
  g = g1 = g2 = 0.0;
  if (c.size() == 0) return;
  g = c(0);
  const int k_max = static_cast<int>((c.size() - 1) / 2);
  const double c1 = std::cos(alpha), s1 = std::sin(alpha);
  double ck = c1, sk = s1;
  for (int k = 1; k <= k_max; ++k) {
    const double a = c(2 * k - 1), b = c(2 * k);
    g += a * ck + b * sk;
    g1 += k * (b * ck - a * sk);
    g2 -= static_cast<double>(k) * k * (a * ck + b * sk);
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
}
}  // namespace

void SpectralAxis::validate() const {
  const Eigen::Index n = sqrt_weights.size();
  if (n < 1 || n % 2 != 1) throw std::invalid_argument("sqrt_weights must have 2K+1 entries");
  if (f_projector.rows() != f_points.size() || f_projector.cols() < 1) {
    throw std::invalid_argument("f_projector must have one row per f_point");
  }
  const Eigen::Index m = n * f_projector.cols();
  if (mean_weights.size() != m) {
    throw std::invalid_argument("mean_weights must have " + std::to_string(m) + " entries");
  }
  if (posterior_cov.rows() != m || posterior_cov.cols() != m) {
    throw std::invalid_argument("posterior_cov must be " + std::to_string(m) + "x" + std::to_string(m));
  }
  if (prior_mean.size() > 0 && (prior_mean.size() % 2 != 1 || uses_f())) {
    throw std::invalid_argument("prior_mean must have 2K+1 entries, on a fixed-f model only");
  }
  if (prior_cov_factor.size() > 0 && prior_cov_factor.rows() != prior_mean.size()) {
    throw std::invalid_argument("prior_mean_cov_factor needs one row per prior_mean coefficient");
  }
  if (!(amplitude > 0) || !(length_scale_rad > 0) || length_scale_f < 0 || observation_var < 0) {
    throw std::invalid_argument("amplitude and length scales must be positive");
  }
}

void SpectralAxis::f_features(double fs, Eigen::VectorXd& b, Eigen::VectorXd* db) const {
  if (!uses_f()) {
    b = Eigen::VectorXd::Ones(1);
    if (db) *db = Eigen::VectorXd::Zero(1);
    return;
  }
  const double il2 = 1.0 / (length_scale_f * length_scale_f);
  const Eigen::ArrayXd d = fs - f_points.array();
  const Eigen::ArrayXd k = (-0.5 * il2 * d.square()).exp();
  b = f_projector.transpose() * k.matrix();
  if (db) *db = f_projector.transpose() * (-il2 * d * k).matrix();
}

FourierSeries SpectralAxis::series_at(double fs) const {
  Eigen::VectorXd b;
  f_features(fs, b);
  const Eigen::Index r = rank_f(), n = sqrt_weights.size();
  // w_h = sum_s b_s m[h r + s]
  const Eigen::VectorXd w = Eigen::Map<const Eigen::MatrixXd>(mean_weights.data(), r, n).transpose() * b;
  const int k_gp = harmonics(), k_prior = prior_harmonics(), k_max = std::max(k_gp, k_prior);
  FourierSeries s;
  s.c0 = y_mean + sqrt_weights(0) * w(0) + (prior_mean.size() > 0 ? prior_mean(0) : 0.0);
  s.a = Eigen::VectorXd::Zero(k_max);
  s.b = Eigen::VectorXd::Zero(k_max);
  for (int k = 1; k <= k_gp; ++k) {
    s.a(k - 1) = sqrt_weights(2 * k - 1) * w(2 * k - 1);
    s.b(k - 1) = sqrt_weights(2 * k) * w(2 * k);
  }
  for (int k = 1; k <= k_prior; ++k) {
    s.a(k - 1) += prior_mean(2 * k - 1);
    s.b(k - 1) += prior_mean(2 * k);
  }
  return s;
}

double SpectralAxis::mean(double alpha, double fs) const {
  Eigen::VectorXd a, b;
  circle(sqrt_weights, alpha, a, nullptr);
  f_features(fs, b);
  const Eigen::Index r = rank_f(), n = a.size();
  const Eigen::Map<const Eigen::MatrixXd> m(mean_weights.data(), r, n);  // m(s, h) = w[h r + s]
  double g = 0.0, g1, g2;
  prior_series(prior_mean, alpha, g, g1, g2);
  return y_mean + b.dot(m * a) + g;
}

MeanDerivs SpectralAxis::mean_derivs(double alpha, double fs, double f_scale_hz) const {
  Eigen::VectorXd a, da, b, db;
  circle(sqrt_weights, alpha, a, &da);
  f_features(fs, b, &db);
  const Eigen::Index r = rank_f(), n = a.size();
  const Eigen::Map<const Eigen::MatrixXd> m(mean_weights.data(), r, n);
  // second alpha derivative: harmonic k scales by -k^2
  Eigen::VectorXd d2a(n);
  d2a(0) = 0.0;
  for (Eigen::Index i = 1; i < n; ++i) {
    const double k = static_cast<double>((i + 1) / 2);
    d2a(i) = -k * k * a(i);
  }
  const Eigen::VectorXd ma = m * a, mda = m * da;
  MeanDerivs out;
  out.value = y_mean + b.dot(ma);
  out.d_alpha = b.dot(mda);
  out.d2_alpha = b.dot(m * d2a);
  if (prior_mean.size() > 0) {
    double g, g1, g2;
    prior_series(prior_mean, alpha, g, g1, g2);
    out.value += g;
    out.d_alpha += g1;
    out.d2_alpha += g2;
  }
  if (uses_f()) {
    const double il2 = 1.0 / (length_scale_f * length_scale_f);
    const Eigen::ArrayXd d = fs - f_points.array();
    const Eigen::ArrayXd k = (-0.5 * il2 * d.square()).exp();
    const Eigen::VectorXd d2b = f_projector.transpose() * ((il2 * il2 * d.square() - il2) * k).matrix();
    const double sc = 1.0 / f_scale_hz;
    out.d_f = db.dot(ma) * sc;
    out.d2_f = d2b.dot(ma) * sc * sc;
    out.d_alpha_f = db.dot(mda) * sc;
  }
  return out;
}

double SpectralAxis::latent_variance(double alpha, double fs) const {
  Eigen::VectorXd a, b;
  circle(sqrt_weights, alpha, a, nullptr);
  f_features(fs, b);
  const Eigen::Index r = rank_f(), n = a.size();
  Eigen::VectorXd t(n * r);
  for (Eigen::Index h = 0; h < n; ++h) t.segment(h * r, r) = a(h) * b;
  double var = amplitude - t.squaredNorm() + t.dot(posterior_cov.selfadjointView<Eigen::Lower>() * t);
  var = var > 0.0 ? var : 0.0;
  if (prior_cov_factor.size() > 0) {
    Eigen::VectorXd phi(prior_cov_factor.rows());
    circle(Eigen::VectorXd::Ones(phi.size()), alpha, phi, nullptr);
    var += (prior_cov_factor.transpose() * phi).squaredNorm();
  }
  return var;
}

}  // namespace ubot
