#include "ubot/gp_model.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ubot {

void GpAxis::prepare(bool with_std) {
  const Eigen::Index d = inputs.cols();
  if (length_scale.size() != d || dual_weights.size() != inputs.rows()) {
    throw std::invalid_argument("GpAxis: inputs, dual weights and length scales do not match");
  }
  inv_ls2_ = length_scale.array().square().inverse().matrix();
  scaled_inputs_ = inputs.array().rowwise() * length_scale.array().inverse().transpose();
  weights_ = (y_std * constant) * dual_weights;
  prepared_ = true;
  if (with_std && !chol_ready_) {
    const Eigen::Index n = inputs.rows();
    Eigen::MatrixXd k(n, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      k.col(j) = constant *
                 (-0.5 * (scaled_inputs_.rowwise() - scaled_inputs_.row(j)).rowwise().squaredNorm().array()).exp().matrix();
    }
    k.diagonal().array() += noise_level + jitter;
    Eigen::LLT<Eigen::MatrixXd> llt(k);
    if (llt.info() != Eigen::Success) {
      throw std::runtime_error("GpAxis: training covariance is not positive definite");
    }
    chol_lower_ = llt.matrixL();
    chol_ready_ = true;
  }
}

void GpAxis::kernel_column(const Eigen::Ref<const Eigen::VectorXd>& phi, Eigen::ArrayXd& k) const {
  // sum_j ((x_ij - phi_j) / l_j)^2, accumulated per feature so Eigen vectorises over i.
  k.setZero(scaled_inputs_.rows());
  for (Eigen::Index j = 0; j < scaled_inputs_.cols(); ++j) {
    const double q = phi(j) / length_scale(j);
    k += (scaled_inputs_.col(j).array() - q).square();
  }
  k = (-0.5 * k).exp();
}

double GpAxis::mean(const Eigen::Ref<const Eigen::VectorXd>& phi) const {
  Eigen::ArrayXd k;
  kernel_column(phi, k);
  return y_mean + (k * weights_.array()).sum();
}

MeanDerivs GpAxis::mean_derivs(double alpha, const Eigen::Ref<const Eigen::VectorXd>& phi, double f_scale) const {
  // k_i = exp(-q_i/2), q_i = sum_j (phi_j - x_ij)^2 / l_j^2; phi_0 = cos a, phi_1 = sin a,
  // phi_2 = (f - offset) / f_scale.  With r_ij = (phi_j - x_ij) / l_j^2:
  //   dk/da = -k s,  s = sum_j r_ij dphi_j/da;  d2k/da2 = k (s^2 - s'),
  //   s' = sum_j dphi_j^2 / l_j^2 + r_ij d2phi_j/da2.
  const double c = std::cos(alpha), sn = std::sin(alpha);
  Eigen::ArrayXd k;
  kernel_column(phi, k);
  const Eigen::ArrayXd r0 = (phi(0) / length_scale(0) - scaled_inputs_.col(0).array()) / length_scale(0);
  const Eigen::ArrayXd r1 = (phi(1) / length_scale(1) - scaled_inputs_.col(1).array()) / length_scale(1);
  const Eigen::ArrayXd s = -sn * r0 + c * r1;
  const double s_const = sn * sn * inv_ls2_(0) + c * c * inv_ls2_(1);
  const Eigen::ArrayXd sprime = s_const + (-c) * r0 + (-sn) * r1;
  const Eigen::ArrayXd kw = k * weights_.array();
  MeanDerivs out;
  out.value = y_mean + kw.sum();
  out.d_alpha = -(kw * s).sum();
  out.d2_alpha = (kw * (s.square() - sprime)).sum();
  if (dims() == 3) {
    const Eigen::ArrayXd r2 = (phi(2) / length_scale(2) - scaled_inputs_.col(2).array()) / length_scale(2);
    const double dphi2 = 1.0 / f_scale;
    const Eigen::ArrayXd t = r2 * dphi2;  // d q/2 / df
    out.d_f = -(kw * t).sum();
    out.d2_f = (kw * (t.square() - dphi2 * dphi2 * inv_ls2_(2))).sum();
    out.d_alpha_f = (kw * (s * t)).sum();
  }
  return out;
}

double GpAxis::latent_variance(const Eigen::Ref<const Eigen::VectorXd>& phi) const {
  if (!chol_ready_) throw std::logic_error("GpAxis: prepare(with_std=true) first");
  Eigen::ArrayXd k;
  kernel_column(phi, k);
  Eigen::VectorXd v = constant * k.matrix();
  chol_lower_.triangularView<Eigen::Lower>().solveInPlace(v);
  const double var = constant - v.squaredNorm();
  return (var > 0.0 ? var : 0.0) * y_std * y_std;
}

Eigen::VectorXd GpAxis::mean_batch(const Eigen::MatrixXd& features) const {
  if (features.cols() != dims()) throw std::invalid_argument("GpAxis: feature width does not match the model");
  Eigen::VectorXd out(features.rows());
  for (Eigen::Index i = 0; i < features.rows(); ++i) out(i) = mean(features.row(i).transpose());
  return out;
}

Eigen::VectorXd GpAxis::latent_variance_batch(const Eigen::MatrixXd& features) const {
  if (!chol_ready_) throw std::logic_error("GpAxis: prepare(with_std=true) first");
  if (features.cols() != dims()) throw std::invalid_argument("GpAxis: feature width does not match the model");
  Eigen::VectorXd out(features.rows());
  const Eigen::Index chunk = 512;
  Eigen::MatrixXd ks(size(), chunk);
  Eigen::ArrayXd k;
  for (Eigen::Index lo = 0; lo < features.rows(); lo += chunk) {
    const Eigen::Index m = std::min(chunk, features.rows() - lo);
    for (Eigen::Index j = 0; j < m; ++j) {
      kernel_column(features.row(lo + j).transpose(), k);
      ks.col(j) = constant * k.matrix();
    }
    auto block = ks.leftCols(m);
    chol_lower_.triangularView<Eigen::Lower>().solveInPlace(block);
    const Eigen::ArrayXd var = constant - block.colwise().squaredNorm().transpose().array();
    out.segment(lo, m) = var.max(0.0).matrix() * (y_std * y_std);
  }
  return out;
}

}  // namespace ubot
