"""Maximum marginal likelihood for the structured GP: every row, restarts, bounds.

Nested: the outer problem is the noise (shared by the two axes: tracking σ_p² and process
q, or one white variance), by L-BFGS-B on their logs with the exact gradient at the inner
optimum (envelope theorem).  For each noise setting the data enter only through
``structured.NoiseStats`` (one O(N·M²) pass); the inner problem — each axis' amplitude,
heading length scale and frequency length scale — then costs O(M³) per evaluation, so its
restarts (data-driven amplitudes × a spread of length scales) are nearly free.  After the
outer loop the inner restarts run once more at the final noise; if one beats the warm
start, the outer loop runs again from there.  With f as an input an evaluation is
O((M_α r)³), and the nested search's ~10 inner evaluations per noise step dominate: the
noise and both kernels then move together in one L-BFGS-B (the inner restarts still pick
its start), a quarter of the evaluations for the same optimum.

Bounds keep the length scales physical (``spectral.ELL_MIN`` … : a heading length scale
below ~9° fits tracking noise); a fit that ends on a bound says which and what it means.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from . import spectral
from .lapack import NotPositiveDefinite
from .noise import TridiagNoise
from .structured import Design, axis_lml, noise_gradient, noise_stats

ELL_STARTS = (0.3, 0.7, 1.5, 4.0)
# with f as an input each evaluation costs O((M_alpha r)^3): fewer starts
ELL_STARTS_F = (0.5, 1.5)
ELL_F_STARTS_F = (0.5,)
NOISE_BOUNDS = {"white": (1e-10, 1e6), "tracking": (1e-10, 1e2), "process": (1e-10, 1e4)}
WARM_ELL_ROOM = 1.3
FAILED = 1e30  # objective value of a trial point whose factorisation failed
BOUND_TOL = 1e-3  # in log units: closer than this to a bound counts as on it
FLAT_AMPLITUDE = 1e-4  # (µm/s)²: a GP of σ ≤ 0.01 µm/s adds nothing a controller would notice
AXES = ("x", "y")


@dataclass
class FitResult:
    noise_terms: tuple
    noise_theta: np.ndarray  # variances: white (µm/s)², tracking σ_p² (µm²), process q (µm²/s)
    posts: list  # AxisPosterior per axis
    lml: float
    warnings: list = field(default_factory=list)
    evaluations: int = 0
    restarts: int = 0
    flat_axes: list = field(default_factory=list)  # with ``nothing_left_ok``: axes with nothing left, not warned


def _amplitude_start(stats, axis: int, k0: int = 4) -> float:
    """Mean square over α of a GLS fit with ``k0`` harmonics: a data-driven σ² start."""
    m0 = min(2 * k0 + 1, stats.gram.shape[1])
    ms = []
    for g in range(stats.gram.shape[0]):
        gg = stats.gram[g, :m0, :m0]
        if not np.any(gg):
            continue
        beta = np.linalg.solve(gg + 1e-9 * np.trace(gg) / m0 * np.eye(m0), stats.proj[g, :m0, axis])
        ms.append(beta[0] ** 2 + 0.5 * float(beta[1:] @ beta[1:]))
    return max(float(np.mean(ms)) if ms else 1.0, 1e-6)


def _axis_bounds(stats, axis: int, use_f: bool, f_points=None, ell_floor: float = spectral.ELL_MIN):
    s0 = _amplitude_start(stats, axis)
    b = [(math.log(1e-6 * s0), math.log(1e4 * s0)), (math.log(max(spectral.ELL_MIN, ell_floor)), math.log(spectral.ELL_MAX))]
    if use_f:
        b.append((math.log(spectral.f_length_scale_min(f_points)), math.log(spectral.ELL_F_MAX)))
    return b, s0


def _fit_axis(stats, axis: int, f_points, starts, bounds, count):
    """Best of L-BFGS-B runs from ``starts``; also whether they ended in different optima
    (``count()`` is called once per evaluation)."""
    best, ends = None, []
    for th0 in starts:
        def fun(th):
            count()
            try:
                p = axis_lml(stats, axis, th, f_points)
            except NotPositiveDefinite:  # round-off at an extreme trial point: step back from it
                return FAILED, np.zeros_like(th)
            return -p.lml, -p.grad
        res = minimize(fun, np.clip(th0, [b[0] for b in bounds], [b[1] for b in bounds]), jac=True,
                       method="L-BFGS-B", bounds=bounds, options={"maxiter": 200, "ftol": 1e-12, "gtol": 1e-7})
        if res.fun >= FAILED:
            continue
        ends.append(-res.fun)
        if best is None or -res.fun > best[0]:
            best = (-res.fun, res.x)
    if best is None:
        raise NotPositiveDefinite("every start of the kernel fit failed (the noise statistics lost precision)")
    multimodal = (max(ends) - min(ends)) > 1e-6 * max(1.0, abs(best[0]))
    return axis_lml(stats, axis, best[1], f_points), multimodal


def _starts(s0: float, use_f: bool):
    out = []
    for ell in (ELL_STARTS_F if use_f else ELL_STARTS):
        for ellf in (ELL_F_STARTS_F if use_f else (None,)):
            th = [math.log(s0), math.log(ell)] + ([math.log(ellf)] if use_f else [])
            out.append(np.array(th))
    return out


@dataclass(frozen=True)
class FitSettings:
    """How a fit searches (``fit``).

    ``restarts``: the kernel fit's restarts; ``fixed_noise``: keep the starting noise;
    ``coarse``: stop the noise search early (a first look, e.g. for the lag profile, whose
    result starts the final fit); ``ell_min``: the heading length scale's lower bound (≥
    ``spectral.ELL_MIN``); ``nothing_left_ok``: a GP with nothing left that varies with
    heading (``bound_warnings``) is the expected outcome, listed in ``flat_axes``, not warned.
    """

    restarts: bool = True
    fixed_noise: bool = False
    coarse: bool = False
    ell_min: float = spectral.ELL_MIN
    nothing_left_ok: bool = False


class MarginalLikelihoodFit:
    """One maximum-marginal-likelihood fit of the noise and each axis' kernel (the nested
    search of the module's docstring).  It owns the rows' design (grown on demand by
    ``more_harmonics``), the cache of inner optima per noise setting, the warm starts per
    axis and the evaluation count.

    ``more_harmonics(K)``, if given, returns the same rows' design with at least K
    harmonics: ``design`` may then hold fewer than the shortest length scale needs, and
    grows only if a fit reaches the length scale it represents (at N ~ 1e5 the full
    ``spectral.ELL_MIN`` design is ~200 columns, most of them never used).
    """

    def __init__(self, design: Design, noise: TridiagNoise, y: np.ndarray, more_harmonics=None,
                 settings: FitSettings = FitSettings()):
        self.design, self.noise, self.y = design, noise, y
        self.more_harmonics, self.settings = more_harmonics, settings
        self.use_f = design.n_groups > 1
        self.kmax = design.max_harmonics if more_harmonics is None else spectral.harmonics_needed(spectral.ELL_MIN)
        self.noise_bounds = [tuple(math.log(v) for v in NOISE_BOUNDS[t]) for t in noise.terms]
        self.evaluations = 0
        self.multimodal = False
        self.warm = {}   # axis -> kernel parameters (log) of the last inner optimum
        self.cache = {}  # (log noise, full) -> (stats, posts) of the last inner optimum
        # harmonics of the noise statistics: what the current length scales need (the
        # smallest start's at first), grown when a length scale reaches what they represent
        self.kcap = min(self.kmax, spectral.harmonics_needed(min(ELL_STARTS_F if self.use_f else ELL_STARTS)))

    def _count(self):
        self.evaluations += 1

    def design_for(self, k: int) -> Design:
        if self.design.max_harmonics < k:
            self.design = self.more_harmonics(k)
        return self.design

    def inner(self, log_noise, full: bool):
        """Each axis' kernel at this noise: from every start (``full``) or the warm one."""
        y, warm, kmax, ell_min = self.y, self.warm, self.kmax, self.settings.ell_min
        key = (tuple(np.round(log_noise, 14)), full)
        if key in self.cache:
            return self.cache[key]
        if not full and len(warm) == y.shape[1]:
            # warm-started: the harmonics the current length scales need, with room to
            # shorten by WARM_ELL_ROOM before the floor (reaching it grows them again below)
            self.kcap = min(kmax, max(spectral.harmonics_needed(math.exp(th[1]) / WARM_ELL_ROOM) for th in warm.values()))
        while True:
            stats = noise_stats(self.design_for(self.kcap), self.noise, np.exp(log_noise), y, self.kcap)
            floor = max(ell_min, spectral.length_scale_floor(self.kcap) if self.kcap < kmax else spectral.ELL_MIN)
            posts = []
            for axis in range(y.shape[1]):
                bounds, s0 = _axis_bounds(stats, axis, self.use_f, self.design.f_points, floor)
                starts = _starts(s0, self.use_f) if (full or axis not in warm) else [warm[axis]]
                if full and axis in warm:
                    starts.append(warm[axis])
                post, multi = _fit_axis(stats, axis, self.design.f_points, starts, bounds, self._count)
                self.multimodal |= multi and full
                warm[axis] = post.theta
                posts.append(post)
            at_floor = any(abs(p.theta[1] - math.log(max(spectral.ELL_MIN, floor))) < BOUND_TOL for p in posts)
            if self.kcap >= kmax or not at_floor or floor <= ell_min:
                break
            self.kcap = min(kmax, int(math.ceil(self.kcap * 1.6)) + 1)
        self.cache.clear()
        self.cache[key] = (stats, posts)
        self.cache[(key[0], False)] = (stats, posts)
        return stats, posts

    def outer(self, log_noise):
        """The nested objective of the noise: minus the lml at each axis' inner optimum, and
        its exact gradient there (envelope theorem)."""
        try:
            stats, posts = self.inner(log_noise, full=False)
        except NotPositiveDefinite:  # a trial noise so small that the statistics lose precision
            return FAILED, np.zeros_like(log_noise)
        g = noise_gradient(self.design, self.noise, stats, self.y, posts)
        return -sum(p.lml for p in posts), -g

    def joint(self, log_noise):
        """Noise and both axes' kernels in one L-BFGS-B from the warm start (f as an input,
        where one kernel evaluation costs O((m r)³): the nested search spends ~10 inner
        evaluations per noise step, the joint one evaluates each axis once per step)."""
        y, warm, kmax = self.y, self.warm, self.kmax
        n_noise, n_th = len(log_noise), [warm[a].size for a in range(y.shape[1])]
        stats0 = self.inner(log_noise, full=False)[0]
        bounds = list(self.noise_bounds)
        for axis in range(y.shape[1]):
            bounds += _axis_bounds(stats0, axis, self.use_f, self.design.f_points)[0]

        def split(x):
            out, i = [], n_noise
            for k in n_th:
                out.append(x[i:i + k])
                i += k
            return x[:n_noise], out

        def fun(x):
            ln, ths = split(x)
            k = min(kmax, max(spectral.harmonics_needed(math.exp(th[1])) for th in ths))
            try:
                st = noise_stats(self.design_for(k), self.noise, np.exp(ln), y, k)
                ps = []
                for axis, th in enumerate(ths):
                    self.evaluations += 1
                    ps.append(axis_lml(st, axis, th, self.design.f_points))
            except NotPositiveDefinite:
                return FAILED, np.zeros_like(x)
            g = noise_gradient(self.design, self.noise, st, y, ps)
            return -sum(p.lml for p in ps), -np.concatenate([g] + [p.grad for p in ps])

        x0 = np.concatenate([log_noise] + [warm[a] for a in range(y.shape[1])])
        lo, hi = [b[0] for b in bounds], [b[1] for b in bounds]
        res = minimize(fun, np.clip(x0, lo, hi), jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 300, "ftol": 1e-9, "gtol": 1e-3} if self.settings.coarse
                       else {"maxiter": 300, "ftol": 1e-13, "gtol": 1e-6})
        ln, ths = split(res.x)
        for axis, th in enumerate(ths):
            warm[axis] = th
        return ln

    def run(self, noise0) -> FitResult:
        """The fit from starting variances ``noise0`` (one per ``noise.terms``)."""
        st, nb = self.settings, self.noise_bounds
        log_noise = np.clip(np.log(np.asarray(noise0, float)), [b[0] for b in nb], [b[1] for b in nb])
        n_restarts = 1
        stats, posts = self.inner(log_noise, full=st.restarts)
        for _round in range(3):
            if not st.fixed_noise:
                if self.use_f:
                    log_noise = self.joint(log_noise)
                else:
                    res = minimize(self.outer, log_noise, jac=True, method="L-BFGS-B", bounds=nb,
                                   options={"maxiter": 100, "ftol": 1e-9, "gtol": 1e-3} if st.coarse
                                   else {"maxiter": 100, "ftol": 1e-13, "gtol": 1e-6})
                    log_noise = res.x
            stats, posts = self.inner(log_noise, full=False)
            if not (st.restarts and self.multimodal):
                break
            # the first restarts found several optima: look again at the final noise
            lml_warm = sum(p.lml for p in posts)
            self.multimodal = False
            stats, posts = self.inner(log_noise, full=True)
            n_restarts += 1
            if sum(p.lml for p in posts) <= lml_warm + 1e-6 * max(1.0, abs(lml_warm)) or st.fixed_noise:
                break
        result = FitResult(self.noise.terms, np.exp(log_noise), posts, float(sum(p.lml for p in posts)),
                           evaluations=self.evaluations, restarts=n_restarts)
        result.warnings = bound_warnings(result, stats, nb, self.use_f, self.design.f_points, st.ell_min,
                                         result.flat_axes if st.nothing_left_ok else None)
        return result


def fit(design: Design, noise: TridiagNoise, y: np.ndarray, noise0, more_harmonics=None, **settings) -> FitResult:
    """Fit the noise and each axis' kernel parameters by maximum marginal likelihood, from
    starting variances ``noise0`` (``MarginalLikelihoodFit``; ``settings``: ``FitSettings``'
    fields)."""
    return MarginalLikelihoodFit(design, noise, y, more_harmonics, FitSettings(**settings)).run(noise0)


def bound_warnings(result: FitResult, stats, noise_bounds, use_f: bool, f_points=None,
                   ell_min: float = spectral.ELL_MIN, flat_axes: list | None = None) -> list:
    """One sentence per fitted parameter that ended on a bound, with what it means.

    ``flat_axes`` (a list to fill, or None): where the mean holds the physics (``stepout``,
    ``rolling_mean``), an axis with nothing left that varies with heading (or with f) is not
    warned but appended there:
    its heading length scale on the upper bound or its amplitude on the lower, or an
    amplitude ≤ ``FLAT_AMPLITUDE``, which leaves the length scale unidentified (whatever
    bound it sits on says nothing)."""
    out = []
    for axis, post in enumerate(result.posts):
        axis_start = len(out)
        lenient = flat_axes is not None
        bounds, _ = _axis_bounds(stats, axis, use_f, f_points, ell_min)
        lo = [abs(t - b[0]) < BOUND_TOL for t, b in zip(post.theta, bounds)]
        hi = [abs(t - b[1]) < BOUND_TOL for t, b in zip(post.theta, bounds)]
        name = AXES[axis] if axis < 2 else str(axis)
        if lo[1]:
            out.append(f"{name}-axis heading length scale is on its lower bound {max(ell_min, spectral.ELL_MIN):g} "
                       f"(~{math.degrees(max(ell_min, spectral.ELL_MIN)):.0f}° of heading): "
                       "the data ask for finer structure than a rolling bot's mismatch has: noise the noise model "
                       "does not explain (outliers, a lag that is not modelled) is being fitted")
        if hi[1] and not lenient:
            out.append(f"{name}-axis heading length scale is on its upper bound {spectral.ELL_MAX:g}: "
                       "the error does not vary with heading (a constant offset fits it)")
        if lo[0] and not lenient:
            out.append(f"{name}-axis amplitude is on its lower bound: no heading-dependent error is detectable")
        if hi[0]:
            out.append(f"{name}-axis amplitude is on its upper bound: the error is far larger than the data's scale")
        if use_f and lo[2]:
            capped = np.size(f_points) > spectral.F_RANK_MAX
            out.append(f"{name}-axis frequency length scale is on its lower bound {math.exp(bounds[2][0]):.3g} (scaled f): "
                       + (f"the error changes faster with f than {spectral.F_RANK_MAX} exact frequency features of the "
                          f"{np.size(f_points)} learning frequencies can follow (the bound keeps a fit affordable)"
                          if capped else "the error at one learning frequency says nothing of the error at the next: "
                          "a step-out between them (the bot slips at the higher f in some headings) does this; "
                          "learn at more frequencies in between, or below the step-out"))
        if use_f and hi[2] and not lenient:  # with the physics in the mean, a residual flat in f is expected
            out.append(f"{name}-axis frequency length scale is on its upper bound: the error does not change with f")
        if lenient and post.amplitude <= FLAT_AMPLITUDE:
            del out[axis_start:]
            if lo[1] or hi[1] or (use_f and (lo[2] or hi[2])):
                flat_axes.append(name)
        elif lenient and hi[1]:
            flat_axes.append(name)
    for term, th, (blo, bhi) in zip(result.noise_terms, np.log(result.noise_theta), noise_bounds):
        if abs(th - blo) < BOUND_TOL:
            out.append(f"{term} noise is on its lower bound: the data hold no detectable {term} noise")
        elif abs(th - bhi) < BOUND_TOL:
            out.append(f"{term} noise is on its upper bound: the velocities are mostly noise")
    return out
