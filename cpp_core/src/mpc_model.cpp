// The learned model as the planner sees it (mpc.hpp): its velocity and Jacobian from the
// model or a cubic Hermite table, a fixed-f model scaled by eq. 2, and the table of σ².
#include <algorithm>
#include <cmath>

#include "mpc_internal.hpp"
#include "ubot/mpc.hpp"

namespace ubot {

using detail::kTwoPi;
using detail::mpc_grid_alpha;
using detail::mpc_grid_f;

namespace {
constexpr int kVarAlpha = 256;  // σ² table: headings
constexpr int kVarF = 16;       // σ² table: frequencies (f as input only)

// Periodic Catmull-Rom on a uniform grid over [−π, π): value and derivative at x.
void periodic_cubic(const Eigen::MatrixXd& tab, int col, double x, double& val, double& dval) {
  const int n = static_cast<int>(tab.rows());
  const double h = kTwoPi / n;
  double t = (x + detail::kPi) / h;
  t -= n * std::floor(t / n);
  int i = static_cast<int>(std::floor(t));
  const double s = t - i;
  i %= n;
  auto at = [&](int j) { return tab(((j % n) + n) % n, col); };
  const double p0 = at(i - 1), p1 = at(i), p2 = at(i + 1), p3 = at(i + 2);
  const double a = -0.5 * p0 + 1.5 * p1 - 1.5 * p2 + 0.5 * p3;
  const double b = p0 - 2.5 * p1 + 2.0 * p2 - 0.5 * p3;
  const double c = -0.5 * p0 + 0.5 * p2;
  val = ((a * s + b) * s + c) * s + p1;
  dval = ((3 * a * s + 2 * b) * s + c) / h;
}

// Cubic Hermite basis on [0, 1]: weights of p0, h·m0, p1, h·m1 and their s-derivatives.
inline void hermite(double s, double w[4], double dw[4]) {
  const double s2 = s * s, s3 = s2 * s;
  w[0] = 2 * s3 - 3 * s2 + 1;
  w[1] = s3 - 2 * s2 + s;
  w[2] = -2 * s3 + 3 * s2;
  w[3] = s3 - s2;
  dw[0] = 6 * s2 - 6 * s;
  dw[1] = 3 * s2 - 4 * s + 1;
  dw[2] = -6 * s2 + 6 * s;
  dw[3] = 3 * s2 - 2 * s;
}
}  // namespace

void MpcPlanner::build_variance() {
  n_alpha_ = kVarAlpha;
  n_f_ = s_.f_model_hz > 0 || s_.f_max_hz == s_.f_min_hz ? 1 : kVarF;
  var_tab_.resize(n_alpha_, n_f_);
  for (int j = 0; j < n_f_; ++j) {
    const double f = s_.f_model_hz > 0 ? s_.f_model_hz : mpc_grid_f(s_, j, n_f_);
    for (int i = 0; i < n_alpha_; ++i) var_tab_(i, j) = model_.std_latent(mpc_grid_alpha(i, n_alpha_), f).squaredNorm();
  }
}

void MpcPlanner::build_table() {
  tab_na_ = s_.table_alpha;
  tab_nf_ = s_.f_model_hz > 0 || s_.f_max_hz == s_.f_min_hz ? 1 : s_.table_f;
  vtab_.resize(static_cast<size_t>(tab_na_) * tab_nf_);
  for (int j = 0; j < tab_nf_; ++j) {
    const double f = s_.f_model_hz > 0 ? s_.f_model_hz : mpc_grid_f(s_, j, tab_nf_);
    for (int i = 0; i < tab_na_; ++i) {
      const VelocityDerivs d = model_.velocity_derivs(mpc_grid_alpha(i, tab_na_), f);
      auto& node = vtab_[static_cast<size_t>(j) * tab_na_ + i];
      node.col(0) = d.v;
      node.col(1) = d.dv_da;
      node.col(2) = d.dv_df;
      node.col(3) = d.d2v_dadf;
    }
  }
}

MpcEval MpcPlanner::eval_table(double a, double f) const {
  const double ha = kTwoPi / tab_na_;
  double t = (a + detail::kPi) / ha;
  t -= tab_na_ * std::floor(t / tab_na_);
  int i0 = std::min(static_cast<int>(t), tab_na_ - 1);
  const double sa = t - i0;
  const int i1 = (i0 + 1) % tab_na_;
  double wa[4], dwa[4];
  hermite(sa, wa, dwa);
  MpcEval e;
  if (tab_nf_ == 1) {
    const auto& n0 = vtab_[i0];
    const auto& n1 = vtab_[i1];
    e.v = wa[0] * n0.col(0) + wa[1] * ha * n0.col(1) + wa[2] * n1.col(0) + wa[3] * ha * n1.col(1);
    e.dv.col(0) = (dwa[0] * n0.col(0) + dwa[1] * ha * n0.col(1) + dwa[2] * n1.col(0) + dwa[3] * ha * n1.col(1)) / ha;
    e.dv.col(1).setZero();
    return e;
  }
  const double hf = (s_.f_max_hz - s_.f_min_hz) / (tab_nf_ - 1);
  const double tf = std::clamp((f - s_.f_min_hz) / hf, 0.0, static_cast<double>(tab_nf_ - 1));
  const int j0 = std::min(static_cast<int>(tf), tab_nf_ - 2);
  const double sf = tf - j0;
  double wf[4], dwf[4];
  hermite(sf, wf, dwf);
  e.v.setZero();
  e.dv.setZero();
  // corners (ia, jb): value weights Wa·Wf on v, ha·Wa'·Wf on v_α, Wa·hf·Wf' on v_f, ha·hf on v_αf
  for (int ca = 0; ca < 2; ++ca) {
    for (int cf = 0; cf < 2; ++cf) {
      const auto& n = vtab_[static_cast<size_t>(j0 + cf) * tab_na_ + (ca ? i1 : i0)];
      const double a0w = wa[2 * ca], a1w = wa[2 * ca + 1] * ha, da0 = dwa[2 * ca] / ha, da1 = dwa[2 * ca + 1];
      const double f0w = wf[2 * cf], f1w = wf[2 * cf + 1] * hf, df0 = dwf[2 * cf] / hf, df1 = dwf[2 * cf + 1];
      e.v += a0w * f0w * n.col(0) + a1w * f0w * n.col(1) + a0w * f1w * n.col(2) + a1w * f1w * n.col(3);
      e.dv.col(0) += da0 * f0w * n.col(0) + da1 * f0w * n.col(1) + da0 * f1w * n.col(2) + da1 * f1w * n.col(3);
      e.dv.col(1) += a0w * df0 * n.col(0) + a1w * df0 * n.col(1) + a0w * df1 * n.col(2) + a1w * df1 * n.col(3);
    }
  }
  return e;
}

MpcEval MpcPlanner::eval_model(double a, double f) const {
  const VelocityDerivs d = model_.velocity_derivs(a, f);
  MpcEval e;
  e.v = d.v;
  e.dv.col(0) = d.dv_da;
  e.dv.col(1) = d.dv_df;
  return e;
}

MpcEval MpcPlanner::eval(double a, double f) const {
  MpcEval e;
  if (s_.f_model_hz > 0) {  // eq. 2 scaling of a fixed-f model
    const double f0 = s_.f_model_hz;
    const MpcEval d = tab_na_ ? eval_table(a, f0) : eval_model(a, f0);
    const Eigen::Vector2d roll = d.v - drift_;
    e.v = (f / f0) * roll + drift_;
    e.dv.col(0) = (f / f0) * d.dv.col(0);
    e.dv.col(1) = roll / f0;
  } else {
    const MpcEval d = tab_na_ ? eval_table(a, f) : eval_model(a, f);
    e.v = d.v;
    e.dv = d.dv;
  }
  e.dvar.setZero();
  if (n_alpha_ > 0) {
    if (n_f_ == 1) {
      periodic_cubic(var_tab_, 0, a, e.var, e.dvar(0));
    } else {
      const double span = s_.f_max_hz - s_.f_min_hz;
      double t = std::clamp((f - s_.f_min_hz) / span * (n_f_ - 1), 0.0, static_cast<double>(n_f_ - 1));
      const int j = std::min(static_cast<int>(t), n_f_ - 2);
      const double w = t - j;
      double v0, d0, v1, d1;
      periodic_cubic(var_tab_, j, a, v0, d0);
      periodic_cubic(var_tab_, j + 1, a, v1, d1);
      e.var = (1 - w) * v0 + w * v1;
      e.dvar(0) = (1 - w) * d0 + w * d1;
      const bool inside = f > s_.f_min_hz && f < s_.f_max_hz;
      e.dvar(1) = inside ? (v1 - v0) * (n_f_ - 1) / span : 0.0;
    }
  }
  return e;
}

}  // namespace ubot
