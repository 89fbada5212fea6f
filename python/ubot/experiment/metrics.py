"""Table-I metrics (the paper's Table I), from trials in memory or from a run log.

Per trial: final position error (µm) against the desired trajectory, and the medians over
frames of |v_x − v_x,d| and |v_y − v_y,d| (µm/s), velocities frame to frame.  The table
gives their mean over trials, baseline against corrected, and the improvement (%).
In a run log, positions are the true ones when the log has them (the twin:
``x_true, y_true``), else the tracked ones; each trial's desired trajectory is its desired
velocities integrated from the trial's own start.
"""
from __future__ import annotations

import numpy as np

from ..io import runlog

TABLE_KEYS = ("final_position_error_um", "median_vx_error_um_s", "median_vy_error_um_s")
TABLE_ROWS = (("Final position error", "final_position_error_um", "µm"),
              ("Median |vx| error", "median_vx_error_um_s", "µm/s"),
              ("Median |vy| error", "median_vy_error_um_s", "µm/s"))
METHODS = ("baseline", "corrected")


def trial_errors(p_um: np.ndarray, p_des_um: np.ndarray, v_des_um_s: np.ndarray, dt_s) -> dict:
    """Table-I metrics of one run: positions (n+1, 2) against desired ones, desired
    velocities (n, 2), frame intervals ``dt_s`` (a number or (n,) s)."""
    v = np.diff(p_um, axis=0) / np.reshape(dt_s, (-1, 1))
    err = np.abs(v - v_des_um_s)
    return {
        "final_position_error_um": float(np.linalg.norm(p_um[-1] - p_des_um[-1])),
        "median_vx_error_um_s": float(np.median(err[:, 0])),
        "median_vy_error_um_s": float(np.median(err[:, 1])),
        "positions_um": p_um,
        "velocity_error_um_s": v - v_des_um_s,
    }


def improvement_pct(base: float, corr: float) -> float:
    return float(100.0 * (base - corr) / base) if base > 0 else 0.0


def summary_table(results: dict) -> dict:
    """Mean over trials, baseline vs corrected, and the improvement (%) (NaN without trials)."""
    table = {}
    for key in TABLE_KEYS:
        b, c = (float(np.mean([r[key] for r in results[m]])) if results[m] else float("nan") for m in METHODS)
        table[key] = {"baseline": b, "corrected": c, "improvement_pct": improvement_pct(b, c)}
    return table


def format_table(metrics: dict) -> str:
    """The Table-I-style table as text (``metrics["table"]``)."""
    lines = [f"{'':22s} {'Baseline':>14s} {'Corrected':>14s} {'Improvement':>12s}"]
    for label, key, unit in TABLE_ROWS:
        r = metrics["table"][key]
        lines.append(
            f"{label:22s} {r['baseline']:>9.2f} {unit:4s} {r['corrected']:>9.2f} {unit:4s} {r['improvement_pct']:>10.0f} %"
        )
    return "\n".join(lines)


def format_tables(metrics: dict) -> str:
    """Table I for each learner (and the true plant's best command), side by side in rows."""
    tables = metrics.get("tables") or {"": metrics["table"]}
    lines = []
    for name, table in tables.items():
        if name:
            lines.append(f"-- {name}")
        lines.append(format_table({"table": table}))
    return "\n".join(lines)


def format_twin(metrics: dict) -> str:
    """The twin's table (``metrics["twin"]``) and how far its improvements are from the simulation's."""
    tw = metrics["twin"]
    lines = [f"Digital twin (firmware in simavr, {tw['trials']} trials per controller):",
             format_table({"table": tw["table"]}),
             "Improvement, twin minus simulation: " + ", ".join(
                 f"{name} {tw['improvement_difference_pp'][k]:+.1f} pp" for name, k in
                 (("final", "final_position_error_um"), ("|vx|", "median_vx_error_um_s"), ("|vy|", "median_vy_error_um_s")))]
    lat = tw.get("latency") or {}
    if lat.get("frames"):
        lines.append(f"loop latency capture->sent: p50 {lat['p50_ms']:.2f} ms, p99 {lat['p99_ms']:.2f} ms, "
                     f"max {lat['max_ms']:.2f} ms over {lat['frames']} frames (budget {lat['frame_budget_ms']:.1f} ms)")
    return "\n".join(lines)


def _positions(log: runlog.RunLog) -> np.ndarray:
    if "x_true" in log.extra:
        return np.column_stack([log.extra["x_true"], log.extra["y_true"]])
    return log.positions_um


def trial_metrics(log: runlog.RunLog, methods=METHODS) -> dict:
    """{method: [per-trial dict]} for the trial phases of an experiment log."""
    p_all = _positions(log)
    trial = log.extra.get("trial")
    out = {m: [] for m in methods}
    if trial is None:
        return out
    for m in methods:
        in_m = log.phase_mask(m)
        for i in np.unique(trial[in_m]):
            idx = np.flatnonzero(in_m & (trial == i) & (log.f > 0))
            if len(idx) < 2 or idx[-1] + 1 >= len(log):
                continue
            rows = np.append(idx, idx[-1] + 1)  # the row after the run holds where it ended
            p = p_all[rows]
            dt = np.diff(log.t[rows])
            v_des = np.column_stack([log.extra["vx_des"][idx], log.extra["vy_des"][idx]])
            p_des = p[0] + np.vstack([np.zeros(2), np.cumsum(v_des * dt[:, None], axis=0)])
            out[m].append({"trial": int(i), **trial_errors(p, p_des, v_des, dt), "desired_um": p_des})
    return out


def follow_metrics(log: runlog.RunLog) -> dict:
    """Position error against the reference over the ``follow`` rows (µm)."""
    m = log.phase_mask("follow")
    if not m.any():
        return {}
    e = np.linalg.norm(_positions(log)[m] - np.column_stack([log.extra["x_ref"][m], log.extra["y_ref"][m]]), axis=1)
    return {"rms_error_um": float(np.sqrt(np.mean(e**2))), "max_error_um": float(e.max()),
            "final_error_um": float(e[-1]), "frames": int(m.sum())}
