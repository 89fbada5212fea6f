"""Training rows of the structured learner, with the command-to-motion lag.

A lag of τ frames (τ = n + δ, 0 ≤ δ < 1) means the velocity over row k's interval is
``(1 − δ)·V(c_{k−n}) + δ·V(c_{k−n−1})``: the commands in force over the interval shifted
back by τ.  Every part of the model is linear in V, so a lagged row has the features
``(1 − δ) φ(c_{k−n}) + δ φ(c_{k−n−1})`` — exact for a fractional lag, and zero for a
field-off command (V = D̂ there).

Rows: every ``idle`` and ``learn`` row with a velocity (``train.estimate_velocity``) whose
lag window lies in the log.  The velocity rows k and k+1 share position k+1 (their noise
is correlated); where the frequency of the features changes along such a chain one row is
left out, so that no noise chain links two frequencies (``structured`` relies on it).
For a lag search the row set is the same for every lag up to ``window_frames``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..io import runlog
from . import spectral
from .errors import TrainingError
from .features import FeatureMap
from .noise import TridiagNoise
from .structured import Design, chain_groups
from .velocity import estimate_velocity

F_DISTINCT_TOL_HZ = 1e-6


@dataclass
class LaggedRows:
    """The training set of one lag (µm/s, rad, Hz)."""

    lag_frames: float
    rows: np.ndarray  # log indices k of the velocity rows
    design: Design
    y: np.ndarray  # (N, 2): v − D̂ − parametric − on·y_mean
    noise: TridiagNoise
    on: np.ndarray  # (N,) share of the interval with the field on
    v: np.ndarray  # (N, 2) measured velocity
    drift_hat_um_s: np.ndarray
    a0_hat_um: float
    y_mean: np.ndarray  # (2,)
    fmap: FeatureMap
    f_values_hz: np.ndarray  # the distinct learning frequencies (F, unscaled)


def lag_sources(n_rows: int, lag_frames: float):
    """(ia, ib, wa, wb): row k's velocity is ``wa V(c[ia]) + wb V(c[ib])``."""
    n = int(math.floor(lag_frames + 1e-12))
    d = lag_frames - n
    k = np.arange(n_rows)
    return k - n, k - n - 1, 1.0 - d, d


def mix(log: runlog.RunLog, lag_frames: float, rows: np.ndarray, per_command: np.ndarray) -> np.ndarray:
    """Row k's share of a quantity that is linear in V: ``wa·on·q[ia] + wb·on·q[ib]`` of
    ``per_command`` (one value or row per log row, zero where the field is off), for the
    velocity rows ``rows`` at a lag of ``lag_frames``."""
    ia, ib, wa, wb = lag_sources(len(log), lag_frames)
    ia, ib = ia[rows], ib[rows]
    q = np.asarray(per_command, float)
    ca, cb = wa * (log.f[ia] > 0), wb * (log.f[ib] > 0)
    if q.ndim > 1:
        ca, cb = ca[:, None], cb[:, None]
    return ca * q[ia] + cb * q[ib]


def _velocity(log: runlog.RunLog):
    return estimate_velocity(log, span=1)


def frequency_groups(log: runlog.RunLog, mask: np.ndarray):
    """Distinct frequencies (Hz) of the rows in ``mask`` with f > 0, and each row's group."""
    f = log.f
    on = mask & (f > 0)
    if not on.any():
        raise TrainingError(f"{log.source}: no learn rows with f > 0")
    vals = np.unique(np.round(f[on] / F_DISTINCT_TOL_HZ) * F_DISTINCT_TOL_HZ)
    group = np.full(len(f), -1)
    pos = np.searchsorted(vals, f)
    near = np.clip(pos, 0, len(vals) - 1)
    lower = np.clip(pos - 1, 0, len(vals) - 1)
    best = np.where(np.abs(vals[near] - f) < np.abs(vals[lower] - f), near, lower)
    ok = (f > 0) & (np.abs(vals[best] - f) <= 1e-3 * np.maximum(1.0, f))
    group[ok] = best[ok]
    return vals, group


def candidate_rows(log: runlog.RunLog, window_frames: float) -> np.ndarray:
    """Rows usable for every lag up to ``window_frames``: phase idle/learn with the next row
    idle/learn too, a velocity, the window in the log, and no two different frequencies
    inside the window."""
    v = _velocity(log)
    n = len(log)
    w = int(math.floor(window_frames)) + 1
    usable = log.phase_mask("idle") | log.phase_mask("learn")
    ok = usable & np.isfinite(v).all(1)
    # and the next row in the same block: a block's last row gets its velocity from a row
    # that ubot run had not yet written when it trained, so without this the run's model
    # and `ubot train` on the finished log would differ
    ok &= np.append(usable[1:], False)
    ok &= np.arange(n) - w >= 0
    _vals, grp = frequency_groups(log, log.phase_mask("learn"))
    # groups over the window [k − w, k]: min and max of the non-negative ones must agree
    big = np.iinfo(np.int64).max // 4
    gmin = np.where(grp >= 0, grp, big)
    gmax = np.where(grp >= 0, grp, -1)
    lo = gmin.copy()
    hi = gmax.copy()
    for s in range(1, w + 1):
        lo[s:] = np.minimum(lo[s:], gmin[:-s])
        hi[s:] = np.maximum(hi[s:], gmax[:-s])
    ok &= ~((hi >= 0) & (lo != hi) & (lo < big))
    return np.flatnonzero(ok)


def _cut_chains(rows: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Leave out one row wherever a noise chain (consecutive rows) changes frequency group:
    the field-off row before the change if there is one, else the first row after it."""
    keep = np.ones(len(rows), bool)
    chain_group = -1
    for i in range(len(rows)):
        if not (i > 0 and keep[i - 1] and rows[i] == rows[i - 1] + 1):
            chain_group = -1
        g = group[i]
        if g >= 0 and chain_group >= 0 and g != chain_group:
            if group[i - 1] < 0:
                keep[i - 1] = False
            else:
                keep[i] = False
                chain_group = -1
                continue
        if g >= 0:
            chain_group = g
    return rows[keep]


class Prepared:
    """What ``build`` needs of a log whatever the lag (computed once for a lag search)."""

    def __init__(self, log: runlog.RunLog):
        self.log = log
        self.v = _velocity(log)
        self.learn = log.phase_mask("learn")
        self.idle = log.phase_mask("idle")
        self.f_vals, self.group = frequency_groups(log, self.learn)
        # the paper model's velocity per a0 (µm/s per µm): f·[cos α, sin α] while the field is on
        self.unit = np.column_stack([np.cos(log.alpha), np.sin(log.alpha)]) * (log.f * (log.f > 0))[:, None]
        self._phi = None

    def phi(self, n_harmonics: int) -> np.ndarray:
        """Features of every row's command with ``n_harmonics`` harmonics: the first columns
        of the most harmonics asked for so far (computed once)."""
        m = spectral.n_features(n_harmonics)
        if self._phi is None or self._phi.shape[1] < m:
            self._phi = spectral.circle_features(self.log.alpha, n_harmonics)
        return self._phi[:, :m]


def build(log: runlog.RunLog | Prepared, lag_frames: float, rows: np.ndarray | None = None,
          window_frames: float | None = None, terms=("tracking", "process"), max_harmonics: int | None = None,
          fmap: FeatureMap | None = None, features_formed: bool = True) -> LaggedRows:
    """The training set of ``log`` at a lag of ``lag_frames`` (frames, ≥ 0); ``log`` may be
    its ``Prepared`` form, which several builds of one log share.

    ``features_formed=False``: the design's features are left as a mix of the log's rows
    (``Design.mixed``), enough for ``structured.noise_stats`` and far cheaper at large N."""
    prep = log if isinstance(log, Prepared) else Prepared(log)
    log = prep.log
    if not (lag_frames >= 0 and math.isfinite(lag_frames)):
        raise TrainingError(f"{log.source}: lag must be a finite number of frames >= 0, got {lag_frames}")
    window = lag_frames if window_frames is None else max(window_frames, lag_frames)
    v_all = prep.v
    if rows is None:
        rows = candidate_rows(log, window)
    learn = prep.learn
    f_vals, grp_all = prep.f_vals, prep.group
    ia, ib, wa, wb = lag_sources(len(log), lag_frames)
    ia, ib = ia[rows], ib[rows]
    on_a, on_b = log.f[ia] > 0, log.f[ib] > 0
    ga, gb = grp_all[ia], grp_all[ib]
    on = wa * on_a + wb * on_b
    # drift: idle rows whose whole window is off; a0: learn rows whose window is on at one f
    idle = prep.idle[rows] & (~on_a) & (~on_b)
    if idle.sum() < 2:
        raise TrainingError(f"{log.source}: no idle rows (phase 'idle', field off) with a velocity: "
                            "cannot estimate the drift D̂")
    drift = v_all[rows[idle]].mean(0)
    steady = learn[rows] & on_a & on_b & (log.f[ia] == log.f[ib])
    if steady.sum() < 10:
        raise TrainingError(f"{log.source}: {int(steady.sum())} learn rows (phase 'learn', f > 0) with a velocity: "
                            "need at least 10")
    d = v_all[rows[steady]] - drift
    a0_hat_um = float(np.mean(np.sqrt(np.einsum("ij,ij->i", d, d)) / log.f[ia[steady]]))
    if not (a0_hat_um > 0 and math.isfinite(a0_hat_um)):
        raise TrainingError(f"{log.source}: estimated a0 is {a0_hat_um}: the bot did not move in the learn rows")
    if fmap is None:
        f_lo, f_hi = float(f_vals.min()), float(f_vals.max())
        use_f = len(f_vals) > 1
        fmap = FeatureMap(use_f=use_f, f_offset_hz=f_lo if use_f else 0.0, f_scale_hz=(f_hi - f_lo) if use_f else 1.0)
    f_points = (f_vals - fmap.f_offset_hz) / fmap.f_scale_hz if fmap.use_f else np.zeros(1)
    group = np.where(on_a, ga, np.where(on_b, gb, -1))
    if not fmap.use_f:
        group = np.where(group >= 0, 0, -1)
    keep_mask = ~(on_a & on_b & (ga != gb))
    rows, ia, ib, on_a, on_b, on, group = (x[keep_mask] for x in (rows, ia, ib, on_a, on_b, on, group))
    if fmap.use_f:
        sel = np.isin(rows, _cut_chains(rows, group))
        rows, ia, ib, on_a, on_b, on, group = (x[sel] for x in (rows, ia, ib, on_a, on_b, on, group))
    kmax = spectral.harmonics_needed(spectral.ELL_MIN) if max_harmonics is None else max_harmonics
    phi_all = prep.phi(kmax)
    # in place: at N ~ 1e5 these (N, 2K + 1) blocks are tens of MB, and each temporary costs
    if features_formed:
        phi, mixed = phi_all[ia], None
        phi *= (wa * on_a)[:, None]
        if wb > 0:
            lagging = phi_all[ib]
            lagging *= (wb * on_b)[:, None]
            phi += lagging
    else:
        # phi_all is a column slice of Prepared's features: the core reads it in place (row stride)
        mixed = (phi_all, ia.astype(np.int64), wa * on_a, ib.astype(np.int64), wb * on_b.astype(float))
        phi = None
    resid = prep.unit[ia]  # becomes v − D̂ − the paper model's velocity, in place
    resid *= -a0_hat_um * wa
    if wb > 0:
        resid -= (a0_hat_um * wb) * prep.unit[ib]
    v = v_all[rows]
    resid += v
    resid -= drift
    full_on = on > 1 - 1e-12
    n_full = int(np.count_nonzero(full_on))
    y_mean = (full_on @ resid) / n_full if n_full else np.zeros(2)
    y = resid - on[:, None] * y_mean
    dt = log.t[rows + 1] - log.t[rows]
    adjacent = np.diff(rows) == 1
    noise = TridiagNoise(dt, adjacent, terms)
    design = Design(phi, group, f_points, chain_groups(group, adjacent), mixed=mixed)
    return LaggedRows(float(lag_frames), rows, design, y, noise, on, v, drift, float(a0_hat_um), y_mean, fmap, f_vals)
