"""The structured learner end to end: lag, noise and kernel by marginal likelihood, on
every row of the run log (``fit_from_log(..., learner="structured")``).

1. **Rows** (``lagged.build``): every idle and learn row with a velocity, the lagged
   command mix as features.
2. **Lag**: the profile marginal likelihood over the lag τ (frames) at the hyperparameters
   of a first fit — on a grid of ``LAG_GRID_STEP`` over [0, ``LAG_MAX_FRAMES``], then
   refined by a bounded scalar search around the best grid point — with the same rows for
   every τ.  A constant lag is a heading rotation ``ωτ`` when the sweep only turns one way
   (ω its turn rate): a GP absorbs that, so such a sweep barely identifies τ.  Two things
   make it identifiable: the sweep directions alternate (``learn_schedule`` sweeps back and
   forth: +ωτ and −ωτ cannot both be a function of α), and the transitions (the field
   switching on after the idle phase, or the frequency changing) show the delay directly.
3. **Fit** (``fit.fit``) at τ̂: shared tracking and process noise, each axis' kernel, with
   restarts; a parameter on a bound is reported in ``warnings``.
4. **Grey-box mean** (``prior_mean``: ``stepout`` at fixed f, ``rolling_mean`` with f as
   an input): the rolling velocity fitted to the same rows, its part of the targets as a
   prior mean, and the GP fitted again on what remains; kept if the marginal likelihood gains more than ``STEPOUT_PENALTY_PER_PARAM``·
   log N per parameter (BIC's ½), else the plain fit stands.
"""
from __future__ import annotations

import math
import os
import warnings

import numpy as np
from scipy.optimize import minimize_scalar

from ..io import runlog
from . import fit as fitmod
from . import lagged, spectral
from .errors import FitWarning
from .noise import initial_noise
from .options import LAG_MAX_FRAMES, StructuredOptions
from .posterior import SpectralAxis
from .rolling_mean import RollingMean
from .stepout import StepoutMean
from .structured import axis_lml, noise_stats

LAG_GRID_STEP = 0.5
# harmonics the designs start with: what the shortest starting length scale needs; a fit
# that goes shorter asks for more (``fit.fit``'s ``more_harmonics``)
FIRST_HARMONICS = spectral.harmonics_needed(min(fitmod.ELL_STARTS))
STEPOUT_PENALTY_PER_PARAM = 0.5  # × log N nats per grey-box parameter: BIC's
# with the dips in the mean, the GP has only the smooth mismatch left to follow: a shorter ℓ
# than ~11° of heading would be fitting noise (the plain fit, whose floor is ELL_MIN, stays
# the alternative the likelihood chooses from)
STEPOUT_ELL_MIN = 0.2


def _dt(log: runlog.RunLog) -> float:
    return float(np.median(np.diff(log.t)))


class _LagProfile:
    """The marginal likelihood at a lag with a first fit's noise and kernels held: the same
    rows at every lag (``rows``, with the lag window ``window`` frames)."""

    def __init__(self, prep, rows, first, window, terms):
        self.prep, self.rows, self.window, self.terms = prep, rows, window, terms
        self.theta_noise = first.noise_theta
        self.thetas = [p.theta for p in first.posts]
        self.kmax = max(p.n_harmonics for p in first.posts)

    def __call__(self, lag_frames: float) -> float:
        tr = lagged.build(self.prep, lag_frames, rows=self.rows, window_frames=self.window, terms=self.terms,
                          max_harmonics=self.kmax, features_formed=False)
        st = noise_stats(tr.design, tr.noise, self.theta_noise, tr.y)
        return sum(axis_lml(st, i, th, tr.design.f_points, grad=False).lml for i, th in enumerate(self.thetas))


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix_str(self, s):
        pass


PROGRESS_STEPS = int(LAG_MAX_FRAMES / LAG_GRID_STEP) + 1 + 3  # lag grid, refinement, two fits


def estimate_lag(log: runlog.RunLog, terms=("tracking", "process"), max_frames: float = LAG_MAX_FRAMES,
                 first=None, prep=None, bar=None) -> dict:
    """Lag (frames) maximising the marginal likelihood; also the profile on the grid.

    ``bar``: a progress bar (``update``, ``set_postfix_str``, as tqdm's) or None."""
    bar = _NoBar() if bar is None else bar
    rows = lagged.candidate_rows(log, max_frames)
    prep = lagged.Prepared(log) if prep is None else prep
    if first is None:
        def at_lag0(k=FIRST_HARMONICS):
            return lagged.build(prep, 0.0, rows=rows, window_frames=max_frames, terms=terms, max_harmonics=k)

        tr0 = at_lag0()
        bar.set_postfix_str("first fit")
        first = fitmod.fit(tr0.design, tr0.noise, tr0.y, initial_noise(tr0.y, tr0.noise.dt, tr0.noise.adjacent),
                           restarts=False, coarse=True, more_harmonics=lambda k: at_lag0(k).design)
    bar.update()
    bar.set_postfix_str("lag profile")
    profile = _LagProfile(prep, rows, first, max_frames, terms)
    grid = np.arange(0.0, max_frames + 1e-9, LAG_GRID_STEP)
    prof = []
    for g in grid:
        prof.append(profile(g))
        bar.update()
    prof = np.array(prof)
    i = int(np.argmax(prof))
    lo, hi = max(0.0, grid[i] - LAG_GRID_STEP), min(max_frames, grid[i] + LAG_GRID_STEP)
    res = minimize_scalar(lambda s: -profile(s),
                          bounds=(lo, hi), method="bounded", options={"xatol": 0.01})
    lag = float(res.x) if -res.fun >= prof[i] else float(grid[i])
    bar.update()
    return {"lag_frames": lag, "grid_frames": grid, "profile": prof, "rows": rows, "first": first}


def blas_threads(threads: int | None):
    """Context capping BLAS threads (threadpoolctl) for scipy's and numpy's OpenBLAS alike.

    scipy ships its own OpenBLAS, loaded on first use of ``scipy.linalg``: it is loaded here
    first, else a limit set before it loads would not apply to it.  The learner's matrices
    are small (M ≤ a few hundred): one thread is fastest, and on a loaded machine more
    threads cost up to ~10×.
    """
    import scipy.linalg  # noqa: F401  (load scipy's BLAS before limiting it)
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1 if threads is None else int(threads), user_api="blas")


def fit_structured(log: runlog.RunLog, options: StructuredOptions = StructuredOptions(), bar=None):
    """Train a ``MismatchModel`` (file version 3) by the structured learner.

    ``options``: ``StructuredOptions``; ``bar``: a progress bar advanced by
    ``PROGRESS_STEPS`` in all (tqdm's interface)."""
    with blas_threads(options.threads):
        return _fit_structured(log, options, _NoBar() if bar is None else bar)


def _steady_rows(log, tr, same_f: bool = False):
    """What a grey-box mean is fitted to: ``tr``'s rows whose lag mixes two field-on commands
    (at one f, if ``same_f``), as (heading in force (lag-mixed), drift-free velocity (N, 2),
    the commands' f, the learning attitude γ)."""
    ia, ib, wa, wb = lagged.lag_sources(len(log), tr.lag_frames)
    ia, ib = ia[tr.rows], ib[tr.rows]
    steady = (log.f[ia] > 0) & (log.f[ib] > 0) & (tr.on > 1 - 1e-12)
    if same_f:
        steady &= log.f[ia] == log.f[ib]
    alpha = np.angle(wa * np.exp(1j * log.alpha[ia[steady]]) + wb * np.exp(1j * log.alpha[ib[steady]]))
    learn = log.phase_mask("learn")
    gamma = float(np.median(log.gamma[learn])) if learn.any() else math.pi / 2
    return alpha, tr.v[steady] - tr.drift_hat_um_s, log.f[ia[steady]], gamma


def _grey_box_mean(log, tr, kind):
    """The prior mean of class ``kind`` (``prior_mean.PriorMean``) fitted to ``tr``'s steady
    rows, and the GP's targets about it (N, 2): the residual itself, not centred (the
    axes' y_mean is then 0); None if it does not fit."""
    mean = kind.fit(*_steady_rows(log, tr, same_f=kind.same_f_rows), tr.a0_hat_um)
    if mean is None:
        return None
    # a fixed-f model's mean holds at its learned f (MismatchModel.prior_error)
    f_cmd = log.f if tr.fmap.use_f else np.where(log.f > 0, float(tr.f_values_hz[0]), 0.0)
    share = lagged.mix(log, tr.lag_frames, tr.rows, mean.error(log.alpha, f_cmd, tr.a0_hat_um))
    return mean, tr.y + tr.on[:, None] * tr.y_mean - share  # tr.y was centred


def _grey_box_prior(log, tr, res, more_harmonics, restarts):
    """Step 4: (fit result, the mean, info) with the grey-box mean (step-out at fixed f,
    rolling with f as an input); (None, mean, info) when it does not pay its parameters;
    None if it does not fit."""
    got = _grey_box_mean(log, tr, RollingMean if tr.fmap.use_f else StepoutMean)
    if got is None:
        return None
    mean, y = got
    res_gb, info = _fit_about_mean(tr, res, y, more_harmonics, restarts, mean)
    return (res_gb if info["kept"] else None), mean, info


def _fit_about_mean(tr, res, y, more_harmonics, restarts, mean):
    """The GP fitted to targets ``y`` about a grey-box mean, and the info of whether the
    mean pays its ``n_params`` parameters (a BIC penalty on the likelihood gain over
    ``res``, the fit without it)."""
    # with the physics in the mean, a GP with nothing left that varies with heading is the
    # expected outcome, not a fit gone wrong: said in the info, not warned
    res_gb = fitmod.fit(tr.design, tr.noise, y, res.noise_theta, restarts=restarts,
                        more_harmonics=more_harmonics, ell_min=STEPOUT_ELL_MIN, nothing_left_ok=True)
    gain = res_gb.lml - res.lml
    penalty = STEPOUT_PENALTY_PER_PARAM * mean.n_params * math.log(tr.design.n)
    return res_gb, {**mean.to_json(), "log_likelihood_gain": float(gain), "penalty": float(penalty),
                    "kept": bool(gain > penalty), "flat_axes": res_gb.flat_axes}


def _turns_one_way(log: runlog.RunLog) -> bool:
    """True if the heading only ever turns one way over the learn rows with the field on."""
    on = np.flatnonzero(log.phase_mask("learn") & (log.f > 0))
    if len(on) < 3:
        return False
    run = np.diff(on) == 1  # consecutive rows only: a gap is no turn
    d = np.angle(np.exp(1j * np.diff(log.alpha[on])))[run]
    d = d[np.abs(d) > 1e-9]
    return len(d) > 0 and (bool(np.all(d > 0)) or bool(np.all(d < 0)))


def _fit_structured(log, options: StructuredOptions, bar):
    from .model import MismatchModel

    lag, terms, restarts = options.lag, tuple(options.noise_terms), options.restarts
    max_lag_frames, stepout_mean = options.max_lag_frames, options.stepout_mean

    dt = _dt(log)
    info = {}
    rows = None
    prep = lagged.Prepared(log)
    if lag == "auto":
        est = estimate_lag(log, terms, max_lag_frames, prep=prep, bar=bar)
        lag_frames, rows = est["lag_frames"], est["rows"]
        info["lag_profile"] = {"grid_frames": est["grid_frames"].tolist(),
                               "log_likelihood": [float(v) for v in est["profile"] - est["profile"].max()]}
    else:
        lag_frames = float(lag)
        bar.update(PROGRESS_STEPS - 1)
    bar.set_postfix_str(f"fit at lag {lag_frames:.2f} frames")
    def at_lag(k=FIRST_HARMONICS):
        return lagged.build(prep, lag_frames, rows=rows, window_frames=max_lag_frames if rows is not None else None,
                            terms=terms, max_harmonics=k)

    tr = at_lag()
    # the first fit's noise (at lag 0, the same rows) starts the final fit: the lag moves it little
    n0 = est["first"].noise_theta if lag == "auto" else initial_noise(tr.y, tr.noise.dt, tr.noise.adjacent)
    if terms == ("white",):
        n0 = (float(np.var(tr.y)),)
    res = fitmod.fit(tr.design, tr.noise, tr.y, n0, restarts=restarts, more_harmonics=lambda k: at_lag(k).design)
    prior, y_mean = None, tr.y_mean
    if stepout_mean:
        got = _grey_box_prior(log, tr, res, lambda k: at_lag(k).design, restarts)
        if got is not None:
            res_gb, mean, info["rolling_mean" if tr.fmap.use_f else "stepout_mean"] = got
            if res_gb is not None:
                res, prior, y_mean = res_gb, mean, np.zeros(2)
    bar.update()
    if lag == "auto" and _turns_one_way(log):
        res.warnings.append(
            f"the learning sweep turns one way only: a lag then looks like a heading offset, and the estimate "
            f"({lag_frames:.2f} frames) rests on the field switching on, which the bot's spin-up delays too; "
            f"sweep back and forth (ubot run --sweeps 2 or more) to identify it")
    if options.warn:
        for w in res.warnings:
            warnings.warn(f"{log.source}: {w}", FitWarning, stacklevel=3)
    noise = dict(zip(res.noise_terms, (float(v) for v in res.noise_theta)))
    obs_var = noise.get("white", 0.0) + 2.0 * noise.get("tracking", 0.0) / dt**2 + noise.get("process", 0.0) / dt
    axes = [SpectralAxis.from_posterior(p, obs_var, y_mean[i]) for i, p in enumerate(res.posts)]
    f_lo, f_hi = float(tr.f_values_hz.min()), float(tr.f_values_hz.max())
    learn = log.phase_mask("learn")
    model = MismatchModel(
        a0_hat_um=tr.a0_hat_um,
        drift_hat_um_s=tr.drift_hat_um_s,
        gamma_rad=float(np.median(log.gamma[learn])) if learn.any() else math.pi / 2,
        f_train_hz=(f_lo, f_hi),
        features=tr.fmap,
        axes=axes,
        training={
            "log": os.path.basename(log.source),
            "learner": "structured",
            "n_rows": int(tr.design.n),
            "n_learn": int((tr.on > 0).sum()),
            "n_idle": int((tr.on == 0).sum()),
            "velocity_estimator": "interval difference",
            "log_marginal_likelihood": res.lml,
            "evaluations": res.evaluations,
            "restarts": res.restarts,
            "warnings": res.warnings,
            **info,
        },
        lag_s=lag_frames * dt,
        dt_s=dt,
        prior_mean=prior,
        noise={"terms": list(res.noise_terms),
               "tracking_um": math.sqrt(noise["tracking"]) if "tracking" in noise else None,
               "process_um2_s": noise.get("process"),
               "white_um2_s2": noise.get("white")},
    )
    return model


def condition(log: runlog.RunLog, model, rows_mask=None):
    """The posterior of ``model``'s hyperparameters (noise, kernels, lag) given only the
    idle/learn rows in ``rows_mask`` of ``log``: D̂, â0, the weights and a step-out mean
    (if the model has one) are estimated again, nothing else is optimised (one O(N·M²)
    pass; the mean's least squares is ~0.2 s)."""
    from .model import MismatchModel

    phase = log.phase.copy()
    if rows_mask is not None:
        phase[~rows_mask] = "heldout"
    sub = runlog.RunLog(t=log.t, x=log.x, y=log.y, alpha=log.alpha, f=log.f, gamma=log.gamma, phase=phase,
                        extra={}, source=log.source)
    terms = tuple(model.noise.get("terms", ("tracking", "process")))
    kmax = max(ax.n_harmonics for ax in model.axes)
    with blas_threads(None):
        tr = lagged.build(sub, model.lag_frames, terms=terms, max_harmonics=kmax, fmap=model.features)
        th_noise = [{"white": model.noise.get("white_um2_s2"),
                     "tracking": (model.noise.get("tracking_um") or 0.0) ** 2,
                     "process": model.noise.get("process_um2_s")}[t] for t in terms]
        y, prior, y_mean = tr.y, None, tr.y_mean
        # a version 2 file's series is not refitted: its kind of mean (the step-out) is
        kind = (None if model.prior_mean is None else
                StepoutMean if model.prior_mean.kind == "fourier_series" else type(model.prior_mean))
        got = None if kind is None else _grey_box_mean(sub, tr, kind)
        if got is not None:
            (prior, y), y_mean = got, np.zeros(2)
        st = noise_stats(tr.design, tr.noise, th_noise, y)
        axes = []
        for i, ax in enumerate(model.axes):
            th = [math.log(ax.amplitude), math.log(ax.length_scale_rad)]
            if ax.length_scale_f:
                th.append(math.log(ax.length_scale_f))
            post = axis_lml(st, i, np.array(th), tr.design.f_points, grad=False)
            axes.append(SpectralAxis.from_posterior(post, ax.observation_var, y_mean[i]))
    return MismatchModel(tr.a0_hat_um, tr.drift_hat_um_s, model.gamma_rad, model.f_train_hz, model.features, axes,
                         training={}, lag_s=model.lag_s, dt_s=model.dt_s, noise=model.noise, prior_mean=prior)
