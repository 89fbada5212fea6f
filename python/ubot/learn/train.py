"""Training (paper Sec. IV-B): velocities from positions, D̂, â0, the error set, the GPs.

Pipeline (``fit_from_log``):

1. **Velocity** of each row by ``estimate_velocity``: the difference of positions across
   the interval in which that row's command is in force, ``(p[k+1] - p[k]) / (t[k+1] -
   t[k])``, optionally widened symmetrically (``span``) around that interval.  It has no
   lag, so ``alpha[k]`` and ``v[k]`` stay aligned; its noise is white but for a negative
   lag-1 correlation, which the WhiteKernel absorbs.  A low-pass filter (the paper's
   choice) would correlate the noise across rows and pull the fitted length scale down,
   and a causal one would lag the command.
2. **D̂** = mean velocity *vector* of the ``idle`` rows (eq. 16 writes a norm; a typo).
3. **â0** = mean of ``|v - D̂| / f`` over the ``learn`` rows with f > 0 (eq. 18).
4. **Training set** (eq. 19): ``v_e = v - (â0·f·[cos α, sin α] + D̂)``.
5. **GPs**: one per axis, scikit-learn, kernel ``C·RBF + White`` with fitted
   hyperparameters, on the features ``[cos α, sin α]`` — continuous across ±π, unlike an
   RBF on raw α — and ``f`` (scaled) as a further feature when the learn rows hold more
   than one frequency.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ..io import runlog
from .errors import TrainingError
from .features import FeatureMap
from .model import MismatchModel
from .options import PaperOptions, StructuredOptions, options_for
from .velocity import estimate_velocity

F_DISTINCT_TOL_HZ = 1e-6


@dataclass
class TrainingData:
    """What ``prepare_training`` extracts from a log (all in µm/s, rad, Hz)."""

    drift_hat_um_s: np.ndarray
    a0_hat_um: float
    alpha_rad: np.ndarray
    f_hz: np.ndarray
    gamma_rad: np.ndarray
    v_um_s: np.ndarray
    v_error_um_s: np.ndarray
    n_idle: int


def prepare_training(log: runlog.RunLog, span: int = 1) -> TrainingData:
    """D̂ (eq. 16, as a vector), â0 (eq. 18) and the error set (eq. 19) from a log."""
    v = estimate_velocity(log, span=span)
    finite = np.isfinite(v).all(1)
    idle = log.phase_mask("idle") & finite
    if not idle.any():
        raise TrainingError(f"{log.source}: no idle rows (phase 'idle') with a velocity: cannot estimate the drift D̂")
    learn = log.phase_mask("learn") & finite & (log.f > 0)
    if learn.sum() < 10:
        raise TrainingError(f"{log.source}: {int(learn.sum())} learn rows (phase 'learn', f > 0): need at least 10")
    drift = v[idle].mean(0)
    a0 = float(np.mean(np.linalg.norm(v[learn] - drift, axis=1) / log.f[learn]))
    if not (a0 > 0 and math.isfinite(a0)):
        raise TrainingError(f"{log.source}: estimated a0 is {a0}: the bot did not move in the learn rows")
    alpha, f = log.alpha[learn], log.f[learn]
    v_model = a0 * f[:, None] * np.column_stack([np.cos(alpha), np.sin(alpha)]) + drift
    return TrainingData(drift, a0, alpha, f, log.gamma[learn], v[learn], v[learn] - v_model, int(idle.sum()))


def fit_from_log(log: runlog.RunLog, learner: str = "structured", *, bar=None, **options) -> MismatchModel:
    """Train a ``MismatchModel`` on the ``idle`` and ``learn`` rows of a run log.

    ``learner="structured"`` (``learner.fit_structured``, ``StructuredOptions``): the exact
    structured GP on every row, tracking + process noise, the lag, restarts, the grey-box
    means; file version 3; ``bar``: a progress bar (tqdm's interface).  ``learner="paper"``
    (``fit_paper``, ``PaperOptions``): the paper's method as published; file version 1.
    ``options``: that learner's options by name; one it does not have is a ValueError.
    """
    return fit_with(log, options_for(learner, **options), bar=bar)


def fit_with(log: runlog.RunLog, options: StructuredOptions | PaperOptions, bar=None) -> MismatchModel:
    """Train by the learner whose options ``options`` are (``fit_from_log``)."""
    if isinstance(options, PaperOptions):
        if bar is not None:
            raise ValueError("the paper learner reports no progress: bar is for the structured learner")
        return fit_paper(log, options)
    if not isinstance(options, StructuredOptions):
        raise TypeError(f"options: expected StructuredOptions or PaperOptions, got {type(options).__name__}")
    from .learner import fit_structured

    return fit_structured(log, options, bar=bar)


def fit_paper(log: runlog.RunLog, options: PaperOptions = PaperOptions()) -> MismatchModel:
    """The paper's learner (Sec. IV-B): one scikit-learn GP per axis, ``C·RBF + White`` on
    thinned points of the error set (eq. 19); file version 1."""
    from .estimator import MismatchGP  # scikit-learn, imported only when training

    span = options.span
    data = prepare_training(log, span=span)
    f_lo, f_hi = float(data.f_hz.min()), float(data.f_hz.max())
    use_f = (f_hi - f_lo) > F_DISTINCT_TOL_HZ
    fmap = FeatureMap(use_f=use_f, f_offset_hz=f_lo if use_f else 0.0, f_scale_hz=(f_hi - f_lo) if use_f else 1.0)
    est = MismatchGP(length_scale=options.length_scale, n_restarts_optimizer=options.n_restarts_optimizer,
                     random_state=options.random_state, max_points=options.max_points,
                     hyperparameter_points=options.hyperparameter_points)
    est.fit(fmap(data.alpha_rad, data.f_hz), data.v_error_um_s)
    return MismatchModel(
        a0_hat_um=data.a0_hat_um,
        drift_hat_um_s=data.drift_hat_um_s,
        gamma_rad=float(np.median(data.gamma_rad)),
        f_train_hz=(f_lo, f_hi),
        features=fmap,
        axes=est.axes_,
        training={
            "log": os.path.basename(log.source),
            "n_idle": data.n_idle,
            "n_learn": int(len(data.alpha_rad)),
            "n_gp_points": int(est.axes_[0].inputs.shape[0]),
            "learner": "paper",
            "velocity_estimator": "interval difference",
            "span": span,
        },
    )
