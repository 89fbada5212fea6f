"""Held-out error of a learned model against the paper's parametric model (``ubot report-fit``).

Blocks of ``HELD_OUT_BLOCK_S`` seconds are held out in turn (fold k holds out blocks k,
k+3, …); the model is fitted on the other blocks' idle and learn rows and both models
are scored on the held-out rows: the median of ``|v_pred − v_meas|`` (vector norm, µm/s)
on commanded rows (``learn``, f > 0) and on field-off rows (``idle``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..io import runlog
from .options import PaperOptions, StructuredOptions
from .train import estimate_velocity, fit_with

HELD_OUT_BLOCK_S = 2.0
FOLDS = (0, 1, 2)
MIN_IDLE_TRAIN = 20  # idle rows a fold keeps for D̂ before any is held out
WINDOW_S = 0.5  # ubot train's held-out error: velocities over 0.5 s windows


def interval_velocity(model, log: runlog.RunLog, lag_frames=None, parametric: bool = False) -> np.ndarray:
    """(N, 2) µm/s the model predicts over each row's interval, with the command lag: the
    lagged mix of the commands in force (``lagged.lag_sources``); field off before the log.
    ``parametric``: the paper's eq. 2 part only (``â0·f·[cos α, sin α] + D̂``)."""
    from .lagged import lag_sources

    lag = model.lag_frames if lag_frames is None else lag_frames
    v = model.predict_parametric(log.alpha, log.f) if parametric else model.predict_velocity(log.alpha, log.f)
    ia, ib, wa, wb = lag_sources(len(log), lag)
    off = np.broadcast_to(model.drift_hat_um_s, v.shape)
    va = np.where((ia >= 0)[:, None], v[np.clip(ia, 0, None)], off)
    vb = np.where((ib >= 0)[:, None], v[np.clip(ib, 0, None)], off)
    return wa * va + wb * vb


def window_error(model, log: runlog.RunLog, rows: np.ndarray, window_s: float = WINDOW_S, lag_frames=None,
                 parametric: bool = False) -> float:
    """RMS |v̄_pred − v̄_meas| (µm/s) over windows of ``window_s`` starting at the rows in
    ``rows`` (bool mask) whose whole window lies in ``rows``: position noise telescopes
    over a window, so this sees model error that a per-frame error hides."""
    dt = float(np.median(np.diff(log.t)))
    w = max(1, int(round(window_s / dt)))
    pv = interval_velocity(model, log, lag_frames, parametric)
    n = len(log)
    ok = rows.copy()
    cs = np.concatenate([[0], np.cumsum(ok.astype(int))])
    start = np.arange(0, n - w, w)
    full = (cs[start + w] - cs[start]) == w
    start = start[full]
    if not start.size:
        return math.nan
    meas = (log.positions_um[start + w] - log.positions_um[start]) / (log.t[start + w] - log.t[start])[:, None]
    cpv = np.concatenate([np.zeros((1, 2)), np.cumsum(pv * np.diff(np.append(log.t, log.t[-1]))[:, None], axis=0)])
    pred = (cpv[start + w] - cpv[start]) / (log.t[start + w] - log.t[start])[:, None]
    return float(np.sqrt(((pred - meas) ** 2).sum(1).mean()))


def train_heldout(log: runlog.RunLog, model, fold: int = 2) -> dict:
    """``ubot train``'s held-out check: ``model``'s hyperparameters conditioned on the other
    blocks only (``learner.condition``), scored on the held-out blocks' learn rows by
    ``window_error``, beside the paper's eq. 2 model from the same rows."""
    from .learner import condition

    held = heldout_split(log.t, fold)
    train_rows = ~held
    m = condition(log, model, train_rows)
    rows = held & log.phase_mask("learn") & (log.f > 0)
    return {"window_s": WINDOW_S, "fold": fold, "learned_um_s": window_error(m, log, rows),
            "parametric_um_s": window_error(m, log, rows, parametric=True)}


def heldout_split(t: np.ndarray, fold: int, block_s: float = HELD_OUT_BLOCK_S, every: int = 3) -> np.ndarray:
    """Held-out mask: 2 s blocks (from the first row) whose index ≡ ``fold`` (mod ``every``)."""
    b = np.floor((t - t[0]) / block_s).astype(int)
    return (b % every) == fold


def fit_heldout(log: runlog.RunLog, fold: int = 2, span: int = 1, block_s: float = HELD_OUT_BLOCK_S,
                options: StructuredOptions | PaperOptions | None = None) -> dict:
    """Fit on the other blocks' idle+learn rows; errors of both models on the held-out rows.

    When the held-out blocks hold more than half of the idle rows (a short idle phase),
    the idle rows stay in training (D̂ needs them) and no idle row is scored for this fold.
    Rows whose velocity interval ``[t_k, t_k+1]`` crosses a block edge belong to neither
    set (so no training velocity uses a held-out position).  The velocity of held-out rows
    comes from ``estimate_velocity(log, span)`` on the whole log, the same estimator
    training uses.  Errors are the norm ``|v_pred − v_meas|`` in µm/s, split into
    commanded rows (``learn``, f > 0) and field-off rows (``idle``).  ``options``: the
    learner (default: the structured one); the paper learner estimates velocities with the
    scored ``span``.
    """
    options = StructuredOptions() if options is None else options
    if isinstance(options, PaperOptions):
        options = dataclasses.replace(options, span=span)
    held = heldout_split(log.t, fold, block_s)
    idle = log.phase == "idle"
    # D̂ needs idle rows: they are held out only if at least half of them (and 20) stay
    idle_held_out = bool((idle & ~held).sum() >= max(MIN_IDLE_TRAIN, idle.sum() / 2))
    if not idle_held_out:
        held = held & ~idle
    h = (span - 1) // 2
    n = len(log)
    # A row's velocity uses rows k-h … k+1+h: all must lie on the same side.
    idx = np.arange(n)
    lo, hi = np.clip(idx - h, 0, n - 1), np.clip(idx + 1 + h, 0, n - 1)
    pure_held = held & held[lo] & held[hi]
    pure_train = ~held & ~held[lo] & ~held[hi]
    phase = log.phase.copy()
    phase[~pure_train] = "heldout"
    train = runlog.RunLog(t=log.t, x=log.x, y=log.y, alpha=log.alpha, f=log.f, gamma=log.gamma,
                          phase=phase, extra={}, source=log.source)
    model = fit_with(train, options)
    v = estimate_velocity(log, span=span)
    ok = pure_held & np.isfinite(v).all(1)
    out = {"fold": fold, "model": model, "idle_held_out": idle_held_out}
    for name, mask in (("learn", ok & (log.phase == "learn") & (log.f > 0)),
                       ("idle", ok & idle & (held if idle_held_out else False))):
        a, f = log.alpha[mask], log.f[mask]
        if mask.any():
            el = np.linalg.norm(model.predict_velocity(a, f) - v[mask], axis=1)
            ep = np.linalg.norm(model.predict_parametric(a, f) - v[mask], axis=1)
        else:
            el = ep = np.zeros(0)
        out[name] = {"n": int(mask.sum()), "err_learned": el, "err_parametric": ep}
    return out


def _med(x) -> float:
    return float(np.median(x)) if len(x) else math.nan


def _fits(logs, folds, span, jobs, bar, options):
    """``fit_heldout`` for every (log, fold), yielded in that order as each is done; with
    ``jobs`` > 1 in worker processes (joblib): the fits are independent and each is
    single-threaded."""
    tasks = [(log, k) for _, log in logs for k in folds]
    if jobs <= 1 or len(tasks) <= 1:
        results = (fit_heldout(log, fold=k, span=span, options=options) for log, k in tasks)
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=min(jobs, len(tasks)), return_as="generator")(
            delayed(fit_heldout)(log, fold=k, span=span, options=options) for log, k in tasks)
    for r in results:
        if bar is not None:
            bar.update()
        yield r


def report_fit(logs, folds=FOLDS, span: int = 1, bar=None, jobs: int = 1, options=None) -> list:
    """Held-out comparison for each ``(name, log)``; the folds' errors are pooled.

    Returns one dict per log: ``learned``, ``parametric`` (pooled median errors on
    commanded rows, µm/s), ``idle_learned``, ``idle_parametric``, ``n``, ``n_idle`` and
    per-fold details.  ``bar`` (a tqdm-like object) is advanced once per fit; ``jobs``:
    fits run side by side (processes), the same numbers as one at a time.
    """
    logs = list(logs)
    fits = _fits(logs, tuple(folds), span, int(jobs), bar, options)
    reports = []
    for name, log in logs:
        per = [next(fits) for _ in folds]
        pooled = {(part, m): np.concatenate([p[part][m] for p in per])
                  for part in ("learn", "idle") for m in ("err_learned", "err_parametric")}
        reports.append({
            "name": name,
            "rows": len(log),
            "n": int(sum(p["learn"]["n"] for p in per)),
            "n_idle": int(sum(p["idle"]["n"] for p in per)),
            "learned": _med(pooled[("learn", "err_learned")]),
            "parametric": _med(pooled[("learn", "err_parametric")]),
            "idle_learned": _med(pooled[("idle", "err_learned")]),
            "idle_parametric": _med(pooled[("idle", "err_parametric")]),
            "folds": [
                {
                    "fold": p["fold"],
                    "n": p["learn"]["n"],
                    "learned": _med(p["learn"]["err_learned"]),
                    "parametric": _med(p["learn"]["err_parametric"]),
                    "a0_hat_um": p["model"].a0_hat_um,
                    "drift_hat_um_s": [float(d) for d in p["model"].drift_hat_um_s],
                    "f_is_input": p["model"].f_is_input,
                }
                for p in per
            ],
        })
    return reports


def format_report(reports: list, span: int = 1) -> str:
    """The text ``ubot report-fit`` prints."""
    lines = [f"held out: every third {HELD_OUT_BLOCK_S:g} s block (fold k holds out blocks k, k+3, ...); "
             f"velocity: learn.estimate_velocity(span={span}) on every row; "
             f"error: median |v_pred - v_meas| (vector norm, um/s)"]
    for rep in reports:
        lines += ["", f"{rep['name']}: {rep['rows']} rows",
                  "  fold  held-out commanded rows  learned  parametric   a0_hat um  f input"]
        for fr in rep["folds"]:
            lines.append(f"  {fr['fold']:>4}  {fr['n']:>23}  {fr['learned']:7.2f}  {fr['parametric']:10.2f}"
                         f"   {fr['a0_hat_um']:9.3f}  {'yes' if fr['f_is_input'] else 'no'}")
        better = "learned better" if rep["learned"] < rep["parametric"] else "parametric better"
        lines.append(f"  pooled commanded rows (f > 0, n={rep['n']}): learned {rep['learned']:.2f} um/s, "
                     f"parametric {rep['parametric']:.2f} um/s ({better})")
        lines.append(f"  pooled field-off rows (idle, n={rep['n_idle']}): learned {rep['idle_learned']:.2f} um/s, "
                     f"parametric {rep['idle_parametric']:.2f} um/s")
    return "\n".join(lines)


def lag_heldout(log: runlog.RunLog, lags=("auto", 0.0), folds=FOLDS,
                options: StructuredOptions = StructuredOptions()) -> dict:
    """Held-out error of the structured learner at each lag setting of ``lags``: fitted on
    the idle rows and the other blocks' learn rows, scored by ``window_error`` (0.5 s windows, so
    position noise telescopes) on the held-out commanded rows with the model's own lag;
    pooled over ``folds`` as an rms.  Also the paper's eq. 2 model on the same rows."""
    out = {str(k): [] for k in lags}
    out["parametric"] = []
    lag_est = {}
    for fold in folds:
        held = heldout_split(log.t, fold)
        # only learn rows are held out (a short idle phase may lie in one block), and no
        # training velocity interval [t_k, t_k+1] reaches into a held-out block
        phase = log.phase.copy()
        phase[(held | np.append(held[1:], False)) & (phase == "learn")] = "heldout"
        train = runlog.RunLog(t=log.t, x=log.x, y=log.y, alpha=log.alpha, f=log.f, gamma=log.gamma,
                              phase=phase, extra={}, source=log.source)
        rows = held & log.phase_mask("learn") & (log.f > 0)
        for lag in lags:
            m = fit_with(train, dataclasses.replace(options, lag=lag, warn=False))
            lag_est.setdefault(str(lag), []).append(m.lag_frames)
            out[str(lag)].append(window_error(m, log, rows))
            if lag == lags[0]:
                out["parametric"].append(window_error(m, log, rows, parametric=True))
    rms = {k: float(np.sqrt(np.nanmean(np.square(v)))) for k, v in out.items()}
    return {"rms_um_s": rms, "per_fold": out, "lag_frames": lag_est}
