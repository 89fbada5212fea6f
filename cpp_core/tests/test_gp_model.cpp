#include <gtest/gtest.h>

#include <cmath>

#include "ubot/gp_model.hpp"

TEST(GpMean, SingleSupportPointIsScaledRbf) {
  ubot::GpAxis gp;
  gp.inputs = Eigen::MatrixXd::Zero(1, 2);
  gp.dual_weights = Eigen::VectorXd::Constant(1, 2.0);
  gp.length_scale = Eigen::VectorXd::Constant(2, 0.5);
  gp.constant = 3.0;
  gp.y_mean = 1.0;
  gp.y_std = 2.0;
  Eigen::MatrixXd q(2, 2);
  q << 0.0, 0.0, 0.5, 0.0;
  gp.prepare(false);
  const Eigen::VectorXd m = gp.mean_batch(q);
  EXPECT_NEAR(m(0), 1.0 + 2.0 * 3.0 * 2.0, 1e-12);
  EXPECT_NEAR(m(1), 1.0 + 2.0 * 3.0 * 2.0 * std::exp(-0.5), 1e-12);
}

