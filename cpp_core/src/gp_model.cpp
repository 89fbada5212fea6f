#include "ubot/gp_model.hpp"

#include <stdexcept>

namespace ubot {

Eigen::VectorXd gp_mean(const GpAxis& gp, const Eigen::MatrixXd& features) {
  const Eigen::Index d = gp.inputs.cols();
  if (features.cols() != d || gp.length_scale.size() != d ||
      gp.dual_weights.size() != gp.inputs.rows()) {
    throw std::invalid_argument("gp_mean: feature dimensions do not match the model");
  }
  // Scale once so that each kernel entry is exp(-0.5 |a - b|^2).
  const Eigen::RowVectorXd inv_ls = gp.length_scale.cwiseInverse().transpose();
  const Eigen::MatrixXd xs = gp.inputs.array().rowwise() * inv_ls.array();
  const Eigen::MatrixXd qs = features.array().rowwise() * inv_ls.array();
  Eigen::VectorXd out(features.rows());
  for (Eigen::Index i = 0; i < qs.rows(); ++i) {
    const Eigen::VectorXd sq = (xs.rowwise() - qs.row(i)).rowwise().squaredNorm();
    const double k_dot_w = (-0.5 * sq.array()).exp().matrix().dot(gp.dual_weights);
    out(i) = gp.y_mean + gp.y_std * gp.constant * k_dot_w;
  }
  return out;
}

}  // namespace ubot
