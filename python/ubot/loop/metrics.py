"""Table-I metrics of a run log (``ubot demo``'s ``trial_errors`` and ``summary_table``).

Per trial: final position error (µm) against the desired trajectory (the desired
velocities integrated from the trial's own start) and the medians over frames of
|v_x − v_x,d| and |v_y − v_y,d| (µm/s), velocities frame to frame.  Positions are the
true ones when the log has them (the twin: ``x_true, y_true``), else the tracked ones.
"""
from __future__ import annotations

import numpy as np

from .. import runlog
from ..demo import trial_errors


def _positions(log: runlog.RunLog) -> np.ndarray:
    if "x_true" in log.extra:
        return np.column_stack([log.extra["x_true"], log.extra["y_true"]])
    return log.positions_um


def trial_metrics(log: runlog.RunLog, methods=("baseline", "corrected")) -> dict:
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
