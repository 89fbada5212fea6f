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


#: The paper's in situ Table I improvements (%), for comparison beside ours.
PAPER_IN_SITU_PCT = {"final_position_error_um": 43.0, "median_vx_error_um_s": 40.0, "median_vy_error_um_s": 23.0}


def _spread(x: np.ndarray) -> dict:
    """sd and the 95 % interval of the mean (Student t) of per-trial values."""
    n = len(x)
    if n < 2:
        return {"sd": float("nan"), "ci95": [float("nan"), float("nan")]}
    from scipy.stats import t as student_t

    sd = float(np.std(x, ddof=1))
    h = float(student_t.ppf(0.975, n - 1)) * sd / np.sqrt(n)
    return {"sd": sd, "ci95": [float(np.mean(x) - h), float(np.mean(x) + h)]}


def _improvement_ci(b: np.ndarray, c: np.ndarray, draws: int = 2000, seed: int = 0) -> list:
    """95 % bootstrap interval of the improvement of the means (trials resampled)."""
    if len(b) < 2 or len(c) < 2:
        return [float("nan"), float("nan")]
    rng = np.random.default_rng(seed)
    mb = b[rng.integers(0, len(b), (draws, len(b)))].mean(1)
    mc = c[rng.integers(0, len(c), (draws, len(c)))].mean(1)
    imp = 100.0 * (mb - mc) / mb
    return [float(np.percentile(imp, 2.5)), float(np.percentile(imp, 97.5))]


def summary_table(results: dict) -> dict:
    """Mean over trials, baseline vs corrected, and the improvement (%) (NaN without trials),
    with each mean's sd and 95 % interval, the improvement's 95 % bootstrap interval, and
    the paper's in situ improvement; an ``oracle`` entry of ``results`` (the true plant's
    best command) adds its mean as the ceiling."""
    table = {}
    for key in TABLE_KEYS:
        vals = {m: np.array([r[key] for r in results.get(m, [])], float) for m in (*METHODS, "oracle")}
        b, c = (float(vals[m].mean()) if len(vals[m]) else float("nan") for m in METHODS)
        row = {"baseline": b, "corrected": c, "improvement_pct": improvement_pct(b, c),
               "baseline_spread": _spread(vals["baseline"]), "corrected_spread": _spread(vals["corrected"]),
               "improvement_ci95_pct": _improvement_ci(vals["baseline"], vals["corrected"]),
               "paper_in_situ_improvement_pct": PAPER_IN_SITU_PCT[key]}
        if len(vals["oracle"]):
            o = float(vals["oracle"].mean())
            row["oracle"] = o
            row["oracle_improvement_pct"] = improvement_pct(b, o)
        table[key] = row
    return table


def format_table(metrics: dict) -> str:
    """The Table-I-style table as text (``metrics["table"]``), with the true plant's best
    command (the ceiling) when the table has it."""
    table = metrics["table"]
    ceiling = all("oracle" in table[k] for _, k, _ in TABLE_ROWS)
    lines = [f"{'':22s} {'Baseline':>14s} {'Corrected':>14s} {'Improvement':>12s}"
             + (f" {'True plant best':>22s}" if ceiling else "")]
    for label, key, unit in TABLE_ROWS:
        r = table[key]
        line = (f"{label:22s} {r['baseline']:>9.2f} {unit:4s} {r['corrected']:>9.2f} {unit:4s} "
                f"{r['improvement_pct']:>10.0f} %")
        if ceiling:
            line += f" {r['oracle']:>9.2f} {unit:4s} ({r['oracle_improvement_pct']:3.0f} %)"
        lines.append(line)
    return "\n".join(lines)


def format_tables(metrics: dict) -> str:
    """Table I for each learner (with the true plant's best command as the ceiling)."""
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


def run_errors(t_s, p_um, v_des_um_s, idx) -> dict:
    """Table-I metrics of the run on rows ``idx`` (field on) of whole-log arrays; the row
    after the last one holds where the run ended.  Adds the desired path ``desired_um``."""
    rows = np.append(idx, idx[-1] + 1)
    p = p_um[rows]
    dt = np.diff(t_s[rows])
    v_des = v_des_um_s[idx]
    p_des = p[0] + np.vstack([np.zeros(2), np.cumsum(v_des * dt[:, None], axis=0)])
    return {**trial_errors(p, p_des, v_des, dt), "desired_um": p_des}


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
            v_des = np.column_stack([log.extra["vx_des"], log.extra["vy_des"]])
            out[m].append({"trial": int(i), **run_errors(log.t, p_all, v_des, idx)})
    return out


def follow_metrics(log: runlog.RunLog) -> dict:
    """Position error against the reference over the ``follow`` rows (µm)."""
    m = log.phase_mask("follow")
    if not m.any():
        return {}
    e = np.linalg.norm(_positions(log)[m] - np.column_stack([log.extra["x_ref"][m], log.extra["y_ref"][m]]), axis=1)
    return {"rms_error_um": float(np.sqrt(np.mean(e**2))), "max_error_um": float(e.max()),
            "final_error_um": float(e[-1]), "frames": int(m.sum())}
