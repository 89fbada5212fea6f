#include "ubot/heading_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

namespace ubot {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
constexpr double kStepTolRad = 1e-7;  // Newton converges quadratically: the accepted step's error is ~1e-14

double wrap(double a) {
  double w = std::fmod(a + kPi, kTwoPi);
  if (w < 0) w += kTwoPi;
  return w - kPi;
}

int next_pow2(int n) {
  int p = 1;
  while (p < n) p <<= 1;
  return p;
}

// Fit a truncated Fourier series to a periodic function on [-pi, pi) by sampling, doubling
// the samples until the error at the midpoints between samples is below `tol`.
template <class F>
FourierSeries fit_fourier(F&& g, double tol, double& max_err) {
  FourierSeries s;
  for (int m = 32;; m *= 2) {
    Eigen::ArrayXd x(m), y(m);
    for (int i = 0; i < m; ++i) {
      x(i) = -kPi + kTwoPi * i / m;
      y(i) = g(x(i));
    }
    const int k = m / 2 - 1;
    s.c0 = y.mean();
    s.a.resize(k);
    s.b.resize(k);
    for (int j = 1; j <= k; ++j) {
      s.a(j - 1) = 2.0 / m * (y * (j * x).cos()).sum();
      s.b(j - 1) = 2.0 / m * (y * (j * x).sin()).sum();
    }
    // Drop the tail that adds less than tol/4 in all.
    double dropped = 0.0;
    int keep = k;
    while (keep > 1) {
      const double t = std::abs(s.a(keep - 1)) + std::abs(s.b(keep - 1));
      if (dropped + t > 0.25 * tol) break;
      dropped += t;
      --keep;
    }
    s.a.conservativeResize(keep);
    s.b.conservativeResize(keep);
    max_err = 0.0;
    for (int i = 0; i < m; ++i) {
      const double xm = x(i) + kPi / m;
      max_err = std::max(max_err, std::abs(s.value(xm) - g(xm)));
    }
    if (max_err <= tol || m >= 4096) return s;
  }
}
}  // namespace

const char* solve_status_name(SolveStatus s) {
  switch (s) {
    case SolveStatus::kOk: return "ok";
    case SolveStatus::kNonFiniteInput: return "non-finite input";
    case SolveStatus::kOutOfRange: return "out of range";
  }
  return "unknown";
}

// ------------------------------------------------------------------ FourierSeries

void FourierSeries::eval(double alpha, double& g, double& g1, double& g2) const {
  eval(std::cos(alpha), std::sin(alpha), g, g1, g2);
}

void FourierSeries::eval(double c1, double s1, double& g, double& g1, double& g2) const {
  double ck = c1, sk = s1;
  g = c0;
  g1 = 0.0;
  g2 = 0.0;
  const Eigen::Index n = a.size();
  for (Eigen::Index k = 1; k <= n; ++k) {
    const double ak = a(k - 1), bk = b(k - 1);
    const double t = ak * ck + bk * sk;
    g += t;
    g1 += static_cast<double>(k) * (bk * ck - ak * sk);
    g2 -= static_cast<double>(k * k) * t;
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
}

double FourierSeries::value(double alpha) const {
  const double c1 = std::cos(alpha), s1 = std::sin(alpha);
  double ck = c1, sk = s1, g = c0;
  for (Eigen::Index k = 0; k < a.size(); ++k) {
    g += a(k) * ck + b(k) * sk;
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
  return g;
}

// ------------------------------------------------------------------ AxisAtFixedF

AxisAtFixedF::AxisAtFixedF(const GpAxis& gp, const FeatureMap& fm, double f_hz) {
  const Eigen::Index n = gp.size();
  const double il0 = 1.0 / (gp.length_scale(0) * gp.length_scale(0));
  const double il1 = 1.0 / (gp.length_scale(1) * gp.length_scale(1));
  const Eigen::ArrayXd u = gp.inputs.col(0).array() * il0;
  const Eigen::ArrayXd w = gp.inputs.col(1).array() * il1;
  Eigen::ArrayXd z = 0.5 * (gp.inputs.col(0).array().square() * il0 + gp.inputs.col(1).array().square() * il1);
  if (fm.use_f) {
    const double fs = (f_hz - fm.f_offset_hz) / fm.f_scale_hz;
    z += 0.5 * ((fs - gp.inputs.col(2).array()) / gp.length_scale(2)).square();
  }
  const Eigen::ArrayXd weight = gp.y_std * gp.constant * gp.dual_weights.array();
  // Merge support points whose terms coincide (a learning protocol that sweeps the same
  // headings several times repeats its inputs): their weights add, the sum is unchanged.
  std::vector<Eigen::Index> order(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) order[static_cast<size_t>(i)] = i;
  // Sort by rounded keys so that copies equal but for rounding end up adjacent (a plain
  // sort on u interleaves the mirrored headings a and -a, whose u coincide).
  auto key = [&](Eigen::Index i) {
    return std::make_tuple(std::llround(u(i) * 1e10), std::llround(w(i) * 1e10), std::llround(z(i) * 1e10));
  };
  std::sort(order.begin(), order.end(), [&](Eigen::Index a, Eigen::Index b) { return key(a) < key(b); });
  auto same = [&](Eigen::Index a, Eigen::Index b) {
    auto close = [](double x, double y) { return std::abs(x - y) <= 1e-13 * (1.0 + std::abs(x)); };
    return close(u(a), u(b)) && close(w(a), w(b)) && close(z(a), z(b));
  };
  std::vector<double> mu, mw, mz, mweight;
  for (size_t k = 0; k < order.size(); ++k) {
    const Eigen::Index i = order[k];
    if (!mu.empty() && same(order[k - 1], i)) {
      mweight.back() += weight(i);
      continue;
    }
    mu.push_back(u(i));
    mw.push_back(w(i));
    mz.push_back(z(i));
    mweight.push_back(weight(i));
  }
  const Eigen::Index m = static_cast<Eigen::Index>(mu.size());
  u_ = Eigen::Map<Eigen::ArrayXd>(mu.data(), m);
  w_ = Eigen::Map<Eigen::ArrayXd>(mw.data(), m);
  sgn_.resize(m);
  lz_.resize(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    const double wt = mweight[static_cast<size_t>(i)];
    sgn_(i) = wt > 0 ? 1.0 : (wt < 0 ? -1.0 : 0.0);
    lz_(i) = wt != 0.0 ? std::log(std::abs(wt)) - mz[static_cast<size_t>(i)] : -std::numeric_limits<double>::infinity();
  }
  u2_ = u_.square();
  w2_ = w_.square();
  uw_ = u_ * w_;
  p0_ = il0;
  p1_ = il1;
  y_mean_ = gp.y_mean;
}

double AxisAtFixedF::value(double alpha) const {
  const double c = std::cos(alpha), s = std::sin(alpha);
  const double a = 0.5 * (c * c * p0_ + s * s * p1_);
  return y_mean_ + (sgn_ * (c * u_ + s * w_ + (lz_ - a)).exp()).sum();
}

void AxisAtFixedF::eval(double alpha, double& m, double& m1, double& m2) const {
  // k_i W_i = sgn_i exp(g_i), g_i = c u_i + s w_i + lz_i - A(a), A = (c^2 p0 + s^2 p1) / 2.
  // g' = -s u + c w - A',  g'' = -c u - s w - A'';  m' = sum kW g',  m'' = sum kW (g'' + g'^2).
  // Expanded in the sums S0, Su, Sw, Suu, Sww, Suw, one exp per support point.
  const double c = std::cos(alpha), s = std::sin(alpha);
  const double a = 0.5 * (c * c * p0_ + s * s * p1_);
  const double a1 = s * c * (p1_ - p0_);
  const double a2 = (c * c - s * s) * (p1_ - p0_);
  thread_local Eigen::ArrayXd t;
  t = sgn_ * (c * u_ + s * w_ + (lz_ - a)).exp();
  const double s0 = t.sum();
  const double su = (t * u_).sum();
  const double sw = (t * w_).sum();
  const double suu = (t * u2_).sum();
  const double sww = (t * w2_).sum();
  const double suw = (t * uw_).sum();
  m = y_mean_ + s0;
  m1 = -s * su + c * sw - a1 * s0;
  const double sgg = s * s * suu + c * c * sww + a1 * a1 * s0 - 2 * s * c * suw + 2 * s * a1 * su - 2 * c * a1 * sw;
  m2 = (-c * su - s * sw - a2 * s0) + sgg;
}

// ------------------------------------------------------------------ HeadingSolver

int default_grid_size(const MismatchModel& model) {
  double ls = std::numeric_limits<double>::infinity();
  for (const auto& ax : model.axes) ls = std::min({ls, ax.length_scale(0), ax.length_scale(1)});
  // On the unit circle a feature distance l is a heading distance of about l rad.
  const int n = static_cast<int>(std::ceil(10.0 * kTwoPi / std::max(ls, 1e-3)));
  return std::min(std::max(next_pow2(n), 128), 1 << 16);
}

HeadingSolver::HeadingSolver(const MismatchModel& model, double f_hz, double kappa, Path path, int grid)
    : model_(&model), f_hz_(f_hz), kappa_(kappa), path_(path) {
  if (!std::isfinite(f_hz) || f_hz <= 0) throw std::invalid_argument("HeadingSolver: f must be a finite frequency > 0 Hz");
  if (!std::isfinite(kappa) || kappa < 0) throw std::invalid_argument("HeadingSolver: kappa must be finite and >= 0");
  if (kappa > 0 && !model.has_std()) throw std::invalid_argument("HeadingSolver: kappa > 0 needs the model's std (prepare_std)");
  axes_.emplace_back(model.axes[0], model.features, f_hz);
  axes_.emplace_back(model.axes[1], model.features, f_hz);

  const double af = model.a0_hat_um * f_hz;
  auto exact_px = [&](double a) { return af * std::cos(a) + model.drift_hat_um_s(0) + axes_[0].value(a); };
  auto exact_py = [&](double a) { return af * std::sin(a) + model.drift_hat_um_s(1) + axes_[1].value(a); };
  const double scale = std::max(1.0, af + model.drift_hat_um_s.norm());
  double e1 = 0, e2 = 0;
  px_ = fit_fourier(exact_px, 1e-11 * scale, e1);
  py_ = fit_fourier(exact_py, 1e-11 * scale, e2);
  fast_mean_error_ = std::max(e1, e2);
  if (kappa_ > 0) {
    var_ = fit_fourier([&](double a) { return exact_penalty(a) / kappa_; }, 1e-11 * scale * scale, fast_var_error_);
  }

  const int g = grid > 0 ? grid : default_grid_size(model);
  step_ = kTwoPi / g;
  grid_alpha_.resize(g);
  grid_px_.resize(g);
  grid_py_.resize(g);
  grid_pen_ = Eigen::ArrayXd::Zero(g);
  double d1 = 0, d2 = 0, pen2 = 0;
  for (int i = 0; i < g; ++i) {
    const double a = -kPi + step_ * i;
    grid_alpha_(i) = a;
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
  // The grid sees the derivatives only at its points: widen the bounds for in-between.
  max_dp_ = 1.25 * d1;
  max_d2p_ = 1.25 * d2;
  max_dpen2_ = 1.25 * pen2;
}

double HeadingSolver::exact_penalty(double alpha) const {
  const Eigen::VectorXd phi = model_->features(alpha, f_hz_);
  return kappa_ * (model_->axes[0].latent_variance(phi) + model_->axes[1].latent_variance(phi));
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
  const double rx = af * std::cos(alpha) + model_->drift_hat_um_s(0) + axes_[0].value(alpha) - vdx;
  const double ry = af * std::sin(alpha) + model_->drift_hat_um_s(1) + axes_[1].value(alpha) - vdy;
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
    if (path_ == Path::kExact) {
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

// ------------------------------------------------------------------ FreeFrequencySolver

FreeFrequencySolver::FreeFrequencySolver(const MismatchModel& model, double f_min, double f_max, int grid_alpha,
                                         int grid_f)
    : model_(&model), f_min_(f_min), f_max_(f_max) {
  if (!model.f_is_input()) {
    throw std::invalid_argument("free-f solve needs a model trained on learning rows at more than one frequency");
  }
  if (!(std::isfinite(f_min) && std::isfinite(f_max) && f_min >= 0 && f_max > f_min)) {
    throw std::invalid_argument("free-f solve: need finite 0 <= f_min < f_max (Hz)");
  }
  ga_ = grid_alpha > 0 ? grid_alpha : std::min(default_grid_size(model), 1024);
  double lf = std::min(model.axes[0].length_scale(2), model.axes[1].length_scale(2)) * model.features.f_scale_hz;
  gf_ = grid_f > 0 ? grid_f : std::min(std::max(static_cast<int>(std::ceil(8.0 * (f_max - f_min) / lf)) + 1, 9), 257);
  px_.resize(ga_ * gf_);
  py_.resize(ga_ * gf_);
  for (int j = 0; j < gf_; ++j) {
    const double f = f_min_ + (f_max_ - f_min_) * j / (gf_ - 1);
    for (int i = 0; i < ga_; ++i) {
      const Eigen::Vector2d v = model.velocity(-kPi + kTwoPi * i / ga_, f);
      px_(j * ga_ + i) = v(0);
      py_(j * ga_ + i) = v(1);
    }
  }
}

double FreeFrequencySolver::cost(double alpha, double f, double vdx, double vdy) const {
  return (model_->velocity(alpha, f) - Eigen::Vector2d(vdx, vdy)).squaredNorm();
}

double FreeFrequencySolver::polish(double a, double f, double vdx, double vdy, double& a_out, double& f_out,
                                   Eigen::Vector2d& v_out) const {
  // Projected Newton with backtracking on J(a, f) = |v(a, f) - v_d|^2, f kept in its box.
  const Eigen::Vector2d vd(vdx, vdy);
  VelocityDerivs d = model_->velocity_derivs(a, f);
  double j = (d.v - vd).squaredNorm();
  for (int it = 0; it < 80; ++it) {
    const Eigen::Vector2d r = d.v - vd;
    Eigen::Vector2d g(2 * r.dot(d.dv_da), 2 * r.dot(d.dv_df));
    Eigen::Matrix2d h;
    h(0, 0) = 2 * (d.dv_da.squaredNorm() + r.dot(d.d2v_da2));
    h(1, 1) = 2 * (d.dv_df.squaredNorm() + r.dot(d.d2v_df2));
    h(0, 1) = h(1, 0) = 2 * (d.dv_da.dot(d.dv_df) + r.dot(d.d2v_dadf));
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
    j = (d.v - vd).squaredNorm();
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
  const Eigen::ArrayXd jg = (px_ - vdx).square() + (py_ - vdy).square();
  std::vector<std::pair<double, int>> cands;
  for (int j = 0; j < gf_; ++j) {
    for (int i = 0; i < ga_; ++i) {
      const double v = jg(j * ga_ + i);
      bool is_min = true;
      for (int dj = -1; dj <= 1 && is_min; ++dj) {
        const int jj = j + dj;
        if (jj < 0 || jj >= gf_) continue;
        for (int di = -1; di <= 1; ++di) {
          if (!dj && !di) continue;
          if (jg(jj * ga_ + (i + di + ga_) % ga_) < v) {
            is_min = false;
            break;
          }
        }
      }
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
