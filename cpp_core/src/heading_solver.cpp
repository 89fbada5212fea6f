#include "ubot/heading_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "solver_util.hpp"

namespace ubot {

using namespace detail;  // NOLINT: the solvers' small helpers (solver_util.hpp)

const char* solve_status_name(SolveStatus s) {
  switch (s) {
    case SolveStatus::kOk: return "ok";
    case SolveStatus::kNonFiniteInput: return "non-finite input";
    case SolveStatus::kOutOfRange: return "out of range";
  }
  return "unknown";
}

namespace {
// s += t, coefficient by coefficient.
void add_to(FourierSeries& s, const FourierSeries& t) {
  const Eigen::Index k = std::max(s.a.size(), t.a.size());
  Eigen::VectorXd a = Eigen::VectorXd::Zero(k), b = Eigen::VectorXd::Zero(k);
  a.head(s.a.size()) += s.a;
  b.head(s.b.size()) += s.b;
  a.head(t.a.size()) += t.a;
  b.head(t.b.size()) += t.b;
  s.c0 += t.c0;
  s.a = a;
  s.b = b;
}
}  // namespace

int default_grid_size(const MismatchModel& model) {
  const double ls = model.alpha_length_scale();
  // On the unit circle a feature distance l is a heading distance of about l rad.
  const int n = static_cast<int>(std::ceil(10.0 * kTwoPi / std::max(ls, 1e-3)));
  return std::min(std::max(next_pow2(n), 128), 1 << 16);
}

HeadingSolver::HeadingSolver(const MismatchModel& model, double f_hz, double kappa, Path path, int grid)
    : model_(&model), f_hz_(f_hz), kappa_(kappa), path_(path) {
  if (!std::isfinite(f_hz) || f_hz <= 0) throw std::invalid_argument("HeadingSolver: f must be a finite frequency > 0 Hz");
  if (!std::isfinite(kappa) || kappa < 0) throw std::invalid_argument("HeadingSolver: kappa must be finite and >= 0");
  if (kappa > 0 && !model.has_std()) throw std::invalid_argument("HeadingSolver: kappa > 0 needs the model's std (prepare_std)");
  const double af = model.a0_hat_um * f_hz;
  // a grey-box prior mean: exact on the exact path (its step-out corners converge too
  // slowly for a series to be exact), a sampled series on the fast path
  exact_prior_ = model.structured() && model.prior_mean.on();
  auto exact_px = [&](double a) { return af * std::cos(a) + model.drift_hat_um_s(0) + axes_[0].value(a) + prior(a)(0); };
  auto exact_py = [&](double a) { return af * std::sin(a) + model.drift_hat_um_s(1) + axes_[1].value(a) + prior(a)(1); };
  const double scale = std::max(1.0, af + model.drift_hat_um_s.norm());
  if (model.structured()) {
    // The structured GP at a fixed f is a Fourier series: both paths are exact.
    const double fs = model.f_is_input() ? (f_hz - model.features.f_offset_hz) / model.features.f_scale_hz : 0.0;
    const bool sampled = exact_prior_ && path_ == Path::kFast;
    double prior_err = 0.0;
    for (int k = 0; k < 2; ++k) {
      FourierSeries ser = model.spectral[k].series_at(fs);
      axes_.emplace_back(ser);
      if (sampled) {
        double err = 0.0;
        add_to(ser, sample_fourier([&](double a) { return model.prior_error(a, f_hz)(k); }, kPriorSamples, err));
        prior_err = std::max(prior_err, err);
      }
      if (ser.a.size() == 0) {
        ser.a = Eigen::VectorXd::Zero(1);
        ser.b = Eigen::VectorXd::Zero(1);
      }
      ser.c0 += model.drift_hat_um_s(k);
      if (k == 0) ser.a(0) += af; else ser.b(0) += af;
      (k == 0 ? px_ : py_) = ser;
    }
    // the exact path with a grey-box mean does not measure the series it never uses
    fast_mean_error_ = exact_prior_ && !sampled ? std::numeric_limits<double>::infinity() : prior_err;
  } else {
    axes_.emplace_back(model.axes[0], model.features, f_hz);
    axes_.emplace_back(model.axes[1], model.features, f_hz);
    double e1 = 0, e2 = 0;
    px_ = fit_fourier(exact_px, 1e-11 * scale, e1);
    py_ = fit_fourier(exact_py, 1e-11 * scale, e2);
    fast_mean_error_ = std::max(e1, e2);
  }
  if (kappa_ > 0) {
    var_ = fit_fourier([&](double a) { return exact_penalty(a) / kappa_; }, 1e-11 * scale * scale, fast_var_error_);
  }

  // the grid by FFT needs more points than twice the series' harmonics
  const int k_series = static_cast<int>(std::max(px_.a.size(), py_.a.size()));
  int g = grid > 0 ? grid : default_grid_size(model);
  if (grid <= 0 && model.structured() && kappa_ == 0 && g <= 2 * k_series) g = next_pow2(2 * k_series + 1);
  step_ = kTwoPi / g;
  grid_alpha_.resize(g);
  grid_px_.resize(g);
  grid_py_.resize(g);
  grid_pen_ = Eigen::ArrayXd::Zero(g);
  double d1 = 0, d2 = 0, pen2 = 0;
  const bool by_fft = model.structured() && kappa_ == 0 && g > 2 * k_series;
  for (int i = 0; i < g; ++i) grid_alpha_(i) = -kPi + step_ * i;
  // the exact prior on the grid, and its derivatives' bounds by differences along it
  Eigen::ArrayXd prior_x = Eigen::ArrayXd::Zero(g), prior_y = Eigen::ArrayXd::Zero(g);
  if (exact_prior_ && path_ == Path::kExact) {
    for (int i = 0; i < g; ++i) {
      const Eigen::Vector2d e = prior(grid_alpha_(i));
      prior_x(i) = e(0);
      prior_y(i) = e(1);
    }
  }
  if (by_fft) {
    // px_, py_ are the model itself (exact = fast) but for an exact prior: the grid by FFT,
    // O(g log g) where point by point costs O(g K), which an online loop pays per frame.
    Eigen::ArrayXd x1, x2, y1, y2;
    px_.eval_grid(g, grid_px_, x1, x2);
    py_.eval_grid(g, grid_py_, y1, y2);
    grid_px_ += prior_x;
    grid_py_ += prior_y;
    d1 = (x1.square() + y1.square()).sqrt().maxCoeff();
    d2 = (x2.square() + y2.square()).sqrt().maxCoeff();
  }
  for (int i = 0; i < g && !by_fft; ++i) {  // otherwise point by point
    const double a = grid_alpha_(i);
    double v, v1x, v2x, v1y, v2y;
    px_.eval(a, v, v1x, v2x);
    py_.eval(a, v, v1y, v2y);
    d1 = std::max(d1, std::hypot(v1x, v1y));
    d2 = std::max(d2, std::hypot(v2x, v2y));
    if (path_ == Path::kExact) {
      grid_px_(i) = exact_px(a);
      grid_py_(i) = exact_py(a);
      if (kappa_ > 0) grid_pen_(i) = exact_penalty(a);
    } else {
      grid_px_(i) = px_.value(a);
      grid_py_(i) = py_.value(a);
      if (kappa_ > 0) grid_pen_(i) = kappa_ * var_.value(a);
    }
    if (kappa_ > 0) {
      double q, q1, q2;
      var_.eval(a, q, q1, q2);
      pen2 = std::max(pen2, kappa_ * std::abs(q2));
    }
  }
  if (exact_prior_ && path_ == Path::kExact) {
    double p1 = 0, p2 = 0;
    for (int i = 0; i < g; ++i) {
      const int l = (i + g - 1) % g, r = (i + 1) % g;
      p1 = std::max(p1, std::hypot(prior_x(r) - prior_x(l), prior_y(r) - prior_y(l)) / (2 * step_));
      p2 = std::max(p2, std::hypot(prior_x(r) - 2 * prior_x(i) + prior_x(l), prior_y(r) - 2 * prior_y(i) + prior_y(l)) /
                            (step_ * step_));
    }
    d1 += p1;
    d2 += p2;
  }
  // The grid sees the derivatives only at its points: widen the bounds for in-between.
  max_dp_ = 1.25 * d1;
  max_d2p_ = 1.25 * d2;
  max_dpen2_ = 1.25 * pen2;
}

Eigen::Vector2d HeadingSolver::prior(double alpha) const {
  return exact_prior_ ? model_->prior_error(alpha, f_hz_) : Eigen::Vector2d::Zero();
}

double HeadingSolver::exact_penalty(double alpha) const {
  return kappa_ * model_->latent_variance_sum(alpha, f_hz_);
}

void HeadingSolver::eval(Path path, double alpha, Eigen::Vector2d& p, Eigen::Vector2d& p1, Eigen::Vector2d& p2,
                         double& pen, double& pen1, double& pen2) const {
  pen = pen1 = pen2 = 0.0;
  if (path == Path::kFast) {
    const double c = std::cos(alpha), s = std::sin(alpha);
    px_.eval(c, s, p(0), p1(0), p2(0));
    py_.eval(c, s, p(1), p1(1), p2(1));
    if (kappa_ > 0) {
      var_.eval(alpha, pen, pen1, pen2);
      pen *= kappa_;
      pen1 *= kappa_;
      pen2 *= kappa_;
    }
    return;
  }
  const double af = model_->a0_hat_um * f_hz_, c = std::cos(alpha), s = std::sin(alpha);
  double m, m1, m2;
  axes_[0].eval(alpha, m, m1, m2);
  p(0) = af * c + model_->drift_hat_um_s(0) + m;
  p1(0) = -af * s + m1;
  p2(0) = -af * c + m2;
  axes_[1].eval(alpha, m, m1, m2);
  p(1) = af * s + model_->drift_hat_um_s(1) + m;
  p1(1) = af * c + m1;
  p2(1) = -af * s + m2;
  if (exact_prior_) {
    Eigen::Vector2d e, e1, e2;
    model_->prior_alpha_derivs(alpha, f_hz_, e, e1, e2);
    p += e;
    p1 += e1;
    p2 += e2;
  }
  if (kappa_ > 0) {
    // The exact variance has no cheap derivatives: central differences of the exact sum
    // (the penalty is smooth on the length scale, h = 1e-4 rad gives ~1e-8 relative).
    const double h = 1e-4;
    pen = exact_penalty(alpha);
    const double up = exact_penalty(alpha + h), dn = exact_penalty(alpha - h);
    pen1 = (up - dn) / (2 * h);
    pen2 = (up - 2 * pen + dn) / (h * h);
  }
}

double HeadingSolver::cost(double alpha, double vdx, double vdy) const {
  if (path_ == Path::kFast) {
    const double rx = px_.value(alpha) - vdx, ry = py_.value(alpha) - vdy;
    return rx * rx + ry * ry + (kappa_ > 0 ? kappa_ * var_.value(alpha) : 0.0);
  }
  const double af = model_->a0_hat_um * f_hz_;
  const Eigen::Vector2d e = prior(alpha);
  const double rx = af * std::cos(alpha) + model_->drift_hat_um_s(0) + axes_[0].value(alpha) + e(0) - vdx;
  const double ry = af * std::sin(alpha) + model_->drift_hat_um_s(1) + axes_[1].value(alpha) + e(1) - vdy;
  return rx * rx + ry * ry + (kappa_ > 0 ? exact_penalty(alpha) : 0.0);
}

double HeadingSolver::polish(Path path, double lo, double hi, double x, double vdx, double vdy, double& x_best,
                             Eigen::Vector2d& v_at) const {
  // Safeguarded Newton on J' = 0 inside [lo, hi]: the bracket shrinks toward descent and a
  // Newton step that leaves it is replaced by bisection.
  const Eigen::Vector2d vd(vdx, vdy);
  Eigen::Vector2d p, p1, p2;
  double pen, pen1, pen2;
  double best_j = std::numeric_limits<double>::infinity();
  x_best = x;
  for (int it = 0; it < 60; ++it) {
    eval(path, x, p, p1, p2, pen, pen1, pen2);
    const Eigen::Vector2d r = p - vd;
    const double j = r.squaredNorm() + pen;
    const double j1 = 2.0 * r.dot(p1) + pen1;
    const double j2 = 2.0 * (p1.squaredNorm() + r.dot(p2)) + pen2;
    if (j < best_j) {
      best_j = j;
      x_best = x;
      v_at = p;
    }
    if (j1 > 0) hi = std::min(hi, x); else lo = std::max(lo, x);
    double xn = j2 > 0 ? x - j1 / j2 : 0.5 * (lo + hi);
    if (!(xn > lo && xn < hi)) xn = 0.5 * (lo + hi);
    const double step = xn - x;
    if (std::abs(step) < kStepTolRad && j2 > 0) {
      // Accept the last Newton step without another evaluation: its error is second
      // order in an already tiny step.
      const double jn = j - 0.5 * j1 * j1 / j2;
      if (jn <= best_j) {
        best_j = jn;
        x_best = xn;
        v_at = p + p1 * step;
      }
      break;
    }
    if (hi - lo < 1e-15) break;
    x = xn;
  }
  return best_j;
}

SolveResult HeadingSolver::solve(double vdx, double vdy) const {
  SolveResult out;
  out.f_hz = f_hz_;
  if (!std::isfinite(vdx) || !std::isfinite(vdy)) {
    out.status = SolveStatus::kNonFiniteInput;
    out.cost = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  const Eigen::Index g = grid_alpha_.size();
  thread_local Eigen::ArrayXd jg;
  jg = (grid_px_ - vdx).square() + (grid_py_ - vdy).square() + grid_pen_;
  // One pass for the grid's local minima (periodic ends apart: no modulo in the loop).
  thread_local std::vector<Eigen::Index> mins;
  mins.clear();
  const double* j = jg.data();
  if (j[0] <= j[g - 1] && j[0] <= j[1]) mins.push_back(0);
  for (Eigen::Index i = 1; i + 1 < g; ++i) {
    if (j[i] <= j[i - 1] && j[i] <= j[i + 1]) mins.push_back(i);
  }
  if (j[g - 1] <= j[g - 2] && j[g - 1] <= j[0]) mins.push_back(g - 1);
  Eigen::Index ibest = mins.empty() ? 0 : mins[0];
  for (Eigen::Index i : mins) {
    if (j[i] < j[ibest]) ibest = i;
  }
  double best_j = std::numeric_limits<double>::infinity(), best_a = 0.0;
  Eigen::Vector2d best_v = Eigen::Vector2d::Zero();
  auto try_bracket = [&](Eigen::Index i) {
    const double a = grid_alpha_(i), jc = j[i];
    // Start at the vertex of the parabola through the three grid values.
    const double jl = j[i > 0 ? i - 1 : g - 1], jr = j[i + 1 < g ? i + 1 : 0];
    const double den = jl - 2.0 * jc + jr;
    double x0 = den > 0 ? a + 0.5 * step_ * (jl - jr) / den : a;
    x0 = std::min(std::max(x0, a - step_), a + step_);
    double xb;
    Eigen::Vector2d v_at;
    if (path_ == Path::kExact && !exact_prior_) {
      // Start the exact Newton iteration at the series' minimiser: it is within ~1e-13 rad
      // of the exact one, so the first exact step is accepted and one O(N) pass suffices.
      polish(Path::kFast, a - step_, a + step_, x0, vdx, vdy, xb, v_at);
      x0 = xb;
    }
    const double bj = polish(path_, a - step_, a + step_, x0, vdx, vdy, xb, v_at);
    ++out.polished;
    if (bj < best_j) {
      best_j = bj;
      best_a = xb;
      best_v = v_at;
    }
  };
  try_bracket(ibest);
  // Any other local minimum whose basin could hold a lower J: between grid points J dips
  // below its grid value by at most J''max h^2 / 8.
  const double dip_scale = step_ * step_ / 8.0;
  for (Eigen::Index i : mins) {
    if (i == ibest) continue;
    const double jc = j[i];
    const double j2max = 2.0 * (max_dp_ * max_dp_ + (std::sqrt(jc) + max_dp_ * step_) * max_d2p_) + max_dpen2_;
    if (jc - j2max * dip_scale < best_j) try_bracket(i);
  }
  out.alpha_rad = wrap(best_a);
  out.cost = best_j;
  out.v_pred = best_v;
  return out;
}

}  // namespace ubot
