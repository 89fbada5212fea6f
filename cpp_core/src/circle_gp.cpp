#include "ubot/circle_gp.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace ubot {

Eigen::VectorXd scaled_bessel(int n_max, double kappa) {
  if (!(kappa > 0.0) || n_max < 0)
    throw std::invalid_argument("scaled_bessel: kappa must be > 0 and n_max >= 0 (got " + std::to_string(kappa) + ", " +
                                std::to_string(n_max) + ")");
  // start far enough above n_max that the recurrence has forgotten its arbitrary start
  const int start = n_max + 16 + static_cast<int>(std::sqrt(40.0 * kappa));
  std::vector<double> v(static_cast<size_t>(start) + 2, 0.0);
  v[static_cast<size_t>(start)] = 1e-300;
  const double two_over = 2.0 / kappa;
  for (int k = start; k > 0; --k) {
    v[k - 1] = v[k + 1] + k * two_over * v[k];
    if (v[k - 1] > 1e250)  // rescale before overflow
      for (size_t j = static_cast<size_t>(k) - 1; j < v.size(); ++j) v[j] *= 1e-250;
  }
  // compensated sum: the normalisation is the only place where rounding accumulates
  double sum = 0.0, comp = 0.0;
  for (size_t j = 1; j < v.size(); ++j) {
    const double y = v[j] - comp, t = sum + y;
    comp = (t - sum) - y;
    sum = t;
  }
  const double norm = v[0] + 2.0 * sum;
  Eigen::VectorXd out(n_max + 1);
  for (int j = 0; j <= n_max; ++j) out(j) = v[static_cast<size_t>(j)] / norm;
  return out;
}

CircleAxisFit circle_axis_lml(const Eigen::Ref<const Eigen::MatrixXd>& gram, const Eigen::Ref<const Eigen::VectorXd>& proj,
                              double yry, double logdet_r, double n_rows, double amplitude, double length_scale,
                              int n_harmonics, bool with_gradient) {
  const Eigen::Index m = 2 * static_cast<Eigen::Index>(n_harmonics) + 1;
  if (n_harmonics < 0 || gram.rows() < m || gram.cols() < m || proj.size() < m)
    throw std::invalid_argument("circle_axis_lml: " + std::to_string(n_harmonics) + " harmonics need " +
                                std::to_string(m) + " features, the moments have " + std::to_string(gram.rows()) +
                                " x " + std::to_string(gram.cols()) + " and " + std::to_string(proj.size()));
  if (!(amplitude > 0.0) || !(length_scale > 0.0))
    throw std::invalid_argument("circle_axis_lml: amplitude and length scale must be > 0");
  const double kappa = 1.0 / (length_scale * length_scale);
  const Eigen::VectorXd i = scaled_bessel(n_harmonics + 1, kappa);
  // feature order [1, cos a, sin a, ..., cos Ka, sin Ka]: harmonic k >= 1 has weight 2 e^-kappa I_k
  Eigen::VectorXd lam(m), dlam(m);
  for (Eigen::Index f = 0; f < m; ++f) {
    const Eigen::Index k = (f + 1) / 2;
    const double im1 = k == 0 ? i(1) : i(k - 1);
    // d/dkappa [e^-kappa I_k] = e^-kappa ((I_{k-1} + I_{k+1}) / 2 - I_k); dkappa/dlog ell = -2 kappa
    const double d = 0.5 * (im1 + i(k + 1)) - i(k);
    const double mult = k == 0 ? 1.0 : 2.0;
    lam(f) = amplitude * mult * i(k);
    dlam(f) = amplitude * mult * d * (-2.0 * kappa);
  }
  CircleAxisFit out;
  out.sqrt_lam = lam.cwiseSqrt();
  const auto g = gram.topLeftCorner(m, m);
  const Eigen::VectorXd& sq = out.sqrt_lam;
  Eigen::MatrixXd a = sq.asDiagonal() * g * sq.asDiagonal();
  a.diagonal().array() += 1.0;
  Eigen::LLT<Eigen::MatrixXd> llt(a);
  if (llt.info() != Eigen::Success) {
    out.positive_definite = false;
    return out;
  }
  out.chol = llt.matrixL();
  const Eigen::VectorXd c = sq.cwiseProduct(proj.head(m));
  out.mean_u = llt.solve(c);
  const double logdet_a = 2.0 * out.chol.diagonal().array().log().sum();
  out.lml = -0.5 * (yry - c.dot(out.mean_u)) - 0.5 * (logdet_r + logdet_a) - 0.5 * n_rows * std::log(2.0 * M_PI);
  if (!with_gradient) return out;
  // d lml / d lam_h = 1/2 (z_h^2 - G_hh + (G D A^-1 D G)_hh), z = p - G beta, beta = D A^-1 c
  const Eigen::VectorXd beta = sq.cwiseProduct(out.mean_u);
  const Eigen::VectorXd z = proj.head(m) - g * beta;
  const Eigen::MatrixXd w = llt.matrixL().solve(sq.asDiagonal() * g);  // L^-1 D G: its column norms
  const Eigen::VectorXd t = z.cwiseAbs2() + w.colwise().squaredNorm().transpose() - g.diagonal();
  out.grad(0) = 0.5 * lam.dot(t);
  out.grad(1) = 0.5 * dlam.dot(t);
  return out;
}

}  // namespace ubot
