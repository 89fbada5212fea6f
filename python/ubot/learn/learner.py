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
from .errors import TrainingError
from .noise import initial_noise
from .posterior import SpectralAxis
from .structured import axis_lml, noise_stats

LAG_MAX_FRAMES = 8.0
LAG_GRID_STEP = 0.5
# harmonics the designs start with: what the shortest starting length scale needs; a fit
# that goes shorter asks for more (``fit.fit``'s ``more_harmonics``)
FIRST_HARMONICS = spectral.harmonics_needed(min(fitmod.ELL_STARTS))


class FitWarning(UserWarning):
    """A fit that ended on a bound (the message says which and what it means)."""


def _dt(log: runlog.RunLog) -> float:
    return float(np.median(np.diff(log.t)))


def _profile(log, rows, theta_noise, thetas, lag, window, terms, kmax, prep):
    tr = lagged.build(log, lag, rows=rows, window_frames=window, terms=terms, max_harmonics=kmax, prep=prep,
                      features_formed=False)
    st = noise_stats(tr.design, tr.noise, theta_noise, tr.y)
    return sum(axis_lml(st, i, th, tr.design.f_points, grad=False).lml for i, th in enumerate(thetas))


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
            return lagged.build(log, 0.0, rows=rows, window_frames=max_frames, terms=terms, prep=prep, max_harmonics=k)

        tr0 = at_lag0()
        bar.set_postfix_str("first fit")
        first = fitmod.fit(tr0.design, tr0.noise, tr0.y, initial_noise(tr0.y, tr0.noise.dt, tr0.noise.adjacent),
                           restarts=False, coarse=True, more_harmonics=lambda k: at_lag0(k).design)
    bar.update()
    bar.set_postfix_str("lag profile")
    thetas = [p.theta for p in first.posts]
    kmax = max(p.n_harmonics for p in first.posts)
    grid = np.arange(0.0, max_frames + 1e-9, LAG_GRID_STEP)
    prof = []
    for g in grid:
        prof.append(_profile(log, rows, first.noise_theta, thetas, g, max_frames, terms, kmax, prep))
        bar.update()
    prof = np.array(prof)
    i = int(np.argmax(prof))
    lo, hi = max(0.0, grid[i] - LAG_GRID_STEP), min(max_frames, grid[i] + LAG_GRID_STEP)
    res = minimize_scalar(lambda s: -_profile(log, rows, first.noise_theta, thetas, s, max_frames, terms, kmax, prep),
                          bounds=(lo, hi), method="bounded", options={"xatol": 0.01})
    lag = float(res.x) if -res.fun >= prof[i] else float(grid[i])
    bar.update()
    return {"lag_frames": lag, "grid_frames": grid, "profile": prof, "rows": rows, "first": first}


def blas_threads(threads: int | None):
    """Context capping BLAS threads (threadpoolctl) for scipy's and numpy's OpenBLAS alike.

    scipy ships its own OpenBLAS, loaded on first use of ``scipy.linalg``: it is loaded here
    first, else a limit set before it loads would not apply to it.  The learner's matrices
    are small (M ≤ a few hundred): one thread is fastest, and on a loaded machine more
    threads cost ~10× (issue #11).
    """
    import scipy.linalg  # noqa: F401  (load scipy's BLAS before limiting it)
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1 if threads is None else int(threads), user_api="blas")


def fit_structured(log: runlog.RunLog, lag="auto", terms=("tracking", "process"), restarts: bool = True,
                   max_lag_frames: float = LAG_MAX_FRAMES, warn: bool = True, threads: int | None = None,
                   bar=None):
    """Train a ``MismatchModel`` (file version 2) by the structured learner.

    ``threads``: BLAS threads (None: 1, fastest for these matrix sizes); ``bar``: a progress
    bar advanced by ``PROGRESS_STEPS`` in all (tqdm's interface)."""
    with blas_threads(threads):
        return _fit_structured(log, lag, terms, restarts, max_lag_frames, warn, _NoBar() if bar is None else bar)


def _fit_structured(log, lag, terms, restarts, max_lag_frames, warn, bar):
    from .model import MismatchModel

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
        return lagged.build(log, lag_frames, rows=rows, window_frames=max_lag_frames if rows is not None else None,
                            terms=terms, prep=prep, max_harmonics=k)

    tr = at_lag()
    # the first fit's noise (at lag 0, the same rows) starts the final fit: the lag moves it little
    n0 = est["first"].noise_theta if lag == "auto" else initial_noise(tr.y, tr.noise.dt, tr.noise.adjacent)
    if terms == ("white",):
        n0 = (float(np.var(tr.y)),)
    res = fitmod.fit(tr.design, tr.noise, tr.y, n0, restarts=restarts, more_harmonics=lambda k: at_lag(k).design)
    bar.update()
    if warn:
        for w in res.warnings:
            warnings.warn(f"{log.source}: {w}", FitWarning, stacklevel=3)
    noise = dict(zip(res.noise_terms, (float(v) for v in res.noise_theta)))
    obs_var = noise.get("white", 0.0) + 2.0 * noise.get("tracking", 0.0) / dt**2 + noise.get("process", 0.0) / dt
    axes = [SpectralAxis.from_posterior(p, obs_var, tr.y_mean[i]) for i, p in enumerate(res.posts)]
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
        noise={"terms": list(res.noise_terms),
               "tracking_um": math.sqrt(noise["tracking"]) if "tracking" in noise else None,
               "process_um2_s": noise.get("process"),
               "white_um2_s2": noise.get("white")},
    )
    return model


def condition(log: runlog.RunLog, model, rows_mask=None):
    """The posterior of ``model``'s hyperparameters (noise, kernels, lag) given only the
    idle/learn rows in ``rows_mask`` of ``log``: D̂, â0 and the weights are estimated again,
    nothing is optimised (one O(N·M²) pass)."""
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
        st = noise_stats(tr.design, tr.noise, th_noise, tr.y)
        axes = []
        for i, ax in enumerate(model.axes):
            th = [math.log(ax.amplitude), math.log(ax.length_scale_rad)]
            if ax.length_scale_f:
                th.append(math.log(ax.length_scale_f))
            post = axis_lml(st, i, np.array(th), tr.design.f_points, grad=False)
            axes.append(SpectralAxis.from_posterior(post, ax.observation_var, tr.y_mean[i]))
    return MismatchModel(tr.a0_hat_um, tr.drift_hat_um_s, model.gamma_rad, model.f_train_hz, model.features, axes,
                         training={}, lag_s=model.lag_s, dt_s=model.dt_s, noise=model.noise)
