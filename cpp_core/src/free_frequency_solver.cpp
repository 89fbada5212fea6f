#include "ubot/free_frequency_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "solver_util.hpp"

namespace ubot {

using namespace detail;  // NOLINT: the solvers' small helpers (solver_util.hpp)

FreeFrequencySolver::FreeFrequencySolver(const MismatchModel& model, double f_min, double f_max, double kappa,
                                         int grid_alpha, int grid_f)
    : model_(&model), f_min_(f_min), f_max_(f_max), kappa_(kappa) {
  if (!model.f_is_input()) {
    throw std::invalid_argument("free-f solve needs a model trained on learning rows at more than one frequency");
  }
  if (!(std::isfinite(f_min) && std::isfinite(f_max) && f_min >= 0 && f_max > f_min)) {
    throw std::invalid_argument("free-f solve: need finite 0 <= f_min < f_max (Hz)");
  }
  if (!(std::isfinite(kappa) && kappa >= 0)) throw std::invalid_argument("free-f solve: kappa must be finite and >= 0");
  if (kappa > 0 && !model.has_std()) {
    throw std::invalid_argument("free-f solve: kappa > 0 needs the model's std (prepare_std first)");
  }
  ga_ = grid_alpha > 0 ? grid_alpha : std::min(default_grid_size(model), 1024);
  const double lf = model.f_length_scale_hz();
  gf_ = grid_f > 0 ? grid_f : std::min(std::max(static_cast<int>(std::ceil(8.0 * (f_max - f_min) / lf)) + 1, 9), 257);
  px_.resize(ga_ * gf_);
  py_.resize(ga_ * gf_);
  if (kappa_ > 0) penalty_.resize(ga_ * gf_);
  for (int j = 0; j < gf_; ++j) {
    const double f = f_min_ + (f_max_ - f_min_) * j / (gf_ - 1);
    for (int i = 0; i < ga_; ++i) {
      const double a = -kPi + kTwoPi * i / ga_;
      const Eigen::Vector2d v = model.velocity(a, f);
      px_(j * ga_ + i) = v(0);
      py_(j * ga_ + i) = v(1);
      if (kappa_ > 0) penalty_(j * ga_ + i) = kappa_ * model.latent_variance_sum(a, f);
    }
  }
}

double FreeFrequencySolver::cost(double alpha, double f, double vdx, double vdy) const {
  const double j = (model_->velocity(alpha, f) - Eigen::Vector2d(vdx, vdy)).squaredNorm();
  return kappa_ > 0 ? j + kappa_ * model_->latent_variance_sum(alpha, f) : j;
}

double FreeFrequencySolver::penalty(double a, double f, Eigen::Vector2d& g, Eigen::Matrix2d& h) const {
  // The variance is smooth on the scale of the length scales: central differences at a
  // small share of them are accurate to far below what moves the minimiser.
  const double ha = 1e-3 * std::min(1.0, model_->alpha_length_scale());
  const double hf = 1e-3 * std::min(f_max_ - f_min_, model_->f_length_scale_hz());
  const double fc = std::max(f, 2 * hf);  // the variance is 0 at f <= 0: keep the stencil above it
  auto s = [&](double da, double df) { return kappa_ * model_->latent_variance_sum(a + da, fc + df); };
  const double s0 = kappa_ * model_->latent_variance_sum(a, f), sap = s(ha, 0), sam = s(-ha, 0), sfp = s(0, hf), sfm = s(0, -hf);
  g << (sap - sam) / (2 * ha), (sfp - sfm) / (2 * hf);
  const double sc = fc == f ? s0 : s(0, 0);
  h(0, 0) = (sap - 2 * sc + sam) / (ha * ha);
  h(1, 1) = (sfp - 2 * sc + sfm) / (hf * hf);
  h(0, 1) = h(1, 0) = (s(ha, hf) - s(ha, -hf) - s(-ha, hf) + s(-ha, -hf)) / (4 * ha * hf);
  return s0;
}

double FreeFrequencySolver::polish(double a, double f, double vdx, double vdy, double& a_out, double& f_out,
                                   Eigen::Vector2d& v_out) const {
  // Projected Newton with backtracking on J(a, f) = |v(a, f) - v_d|^2, f kept in its box.
  const Eigen::Vector2d vd(vdx, vdy);
  VelocityDerivs d = model_->velocity_derivs(a, f);
  Eigen::Vector2d pg = Eigen::Vector2d::Zero();
  Eigen::Matrix2d ph = Eigen::Matrix2d::Zero();
  double j = (d.v - vd).squaredNorm() + (kappa_ > 0 ? penalty(a, f, pg, ph) : 0.0);
  for (int it = 0; it < 80; ++it) {
    const Eigen::Vector2d r = d.v - vd;
    Eigen::Vector2d g(2 * r.dot(d.dv_da), 2 * r.dot(d.dv_df));
    Eigen::Matrix2d h;
    h(0, 0) = 2 * (d.dv_da.squaredNorm() + r.dot(d.d2v_da2));
    h(1, 1) = 2 * (d.dv_df.squaredNorm() + r.dot(d.d2v_df2));
    h(0, 1) = h(1, 0) = 2 * (d.dv_da.dot(d.dv_df) + r.dot(d.d2v_dadf));
    g += pg;
    h += ph;
    // f at a bound with the gradient pushing out of the box: only alpha is free.
    const bool at_lo = f <= f_min_ && g(1) > 0, at_hi = f >= f_max_ && g(1) < 0;
    Eigen::Vector2d step;
    if (at_lo || at_hi) {
      step = Eigen::Vector2d(h(0, 0) > 0 ? -g(0) / h(0, 0) : -g(0) * 1e-3, 0.0);
    } else {
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(h);
      const Eigen::Vector2d ev = es.eigenvalues().cwiseMax(1e-9 * std::max(1.0, es.eigenvalues().cwiseAbs().maxCoeff()));
      step = -(es.eigenvectors() * ev.cwiseInverse().asDiagonal() * es.eigenvectors().transpose()) * g;
    }
    double t = 1.0;
    bool moved = false;
    for (int ls = 0; ls < 40; ++ls) {
      const double an = a + t * step(0);
      const double fn = std::min(std::max(f + t * step(1), f_min_), f_max_);
      const double jn = cost(an, fn, vdx, vdy);
      if (jn <= j) {
        const double da = an - a, df = fn - f;
        a = an;
        f = fn;
        j = jn;
        moved = true;
        if (std::abs(da) < 1e-11 && std::abs(df) < 1e-9) it = 1000;
        break;
      }
      t *= 0.5;
    }
    if (!moved) break;
    d = model_->velocity_derivs(a, f);
    j = (d.v - vd).squaredNorm() + (kappa_ > 0 ? penalty(a, f, pg, ph) : 0.0);
  }
  a_out = a;
  f_out = f;
  v_out = d.v;
  return j;
}

SolveResult FreeFrequencySolver::solve(double vdx, double vdy) const {
  SolveResult out;
  if (!std::isfinite(vdx) || !std::isfinite(vdy)) {
    out.status = SolveStatus::kNonFiniteInput;
    out.cost = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  Eigen::ArrayXd jg = (px_ - vdx).square() + (py_ - vdy).square();
  if (kappa_ > 0) jg += penalty_;
  std::vector<std::pair<double, int>> cands;
  for (int j = 0; j < gf_; ++j) {
    for (int i = 0; i < ga_; ++i) {
      const double v = jg(j * ga_ + i);
      // Minima in α of each f row, not only of the 2-D grid: past a step-out the speed
      // falls steeply in f, so a row beyond it can hide the basin of the row below from a
      // 2-D comparison although Newton along f reaches it from there.
      const bool is_min = !(jg(j * ga_ + (i + ga_ - 1) % ga_) < v) && !(jg(j * ga_ + (i + 1) % ga_) < v);
      if (is_min) cands.emplace_back(v, j * ga_ + i);
    }
  }
  std::sort(cands.begin(), cands.end());
  double best = std::numeric_limits<double>::infinity();
  for (size_t c = 0; c < cands.size() && c < 4; ++c) {
    const int idx = cands[c].second;
    const double a0 = -kPi + kTwoPi * (idx % ga_) / ga_;
    const double f0 = f_min_ + (f_max_ - f_min_) * (idx / ga_) / (gf_ - 1);
    double a, f;
    Eigen::Vector2d v;
    const double j = polish(a0, f0, vdx, vdy, a, f, v);
    ++out.polished;
    if (j < best) {
      best = j;
      out.alpha_rad = wrap(a);
      out.f_hz = f;
      out.v_pred = v;
    }
  }
  out.cost = best;
  return out;
}

}  // namespace ubot
