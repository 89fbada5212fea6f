"""The paper's in-silico experiment (Sec. V-A), end to end: ``ubot demo``.

1. ``idle_steps`` frames with the field off (D̂), then ``learn_steps`` frames sweeping α
   over [−π, π) ``sweeps`` times at ``f_hz`` — on the mismatched rig, logged as a rig
   would (observed positions).
2. Train the mismatch model on that log (``ubot.learn``).
3. The desired trajectory: the reference headings on the nominal rig (no mismatch, no
   noise), whose velocity is the desired velocity ``v_d``.
4. ``trials`` baseline runs (eq. 7 headings) and ``trials`` corrected runs (eq. 14) on the
   mismatched rig, each trial with its own noise seed, from the same start.
5. A report folder: figures, ``metrics.json``, the Table-I-style table, ``report.html``.

Metrics per trial use the simulator's true positions: final position error (µm) and the
median over steps of |v_x − v_x,d| and |v_y − v_y,d| (µm/s), velocities from the true
positions frame to frame; the table gives their mean over trials.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import control, experiment, learn, runlog
from .sim import RigParams, RollingUbotEnv, nominal_velocity


@dataclass
class DemoConfig:
    """Settings of ``ubot demo`` (units in names)."""

    out_dir: str = "reports/demo"
    seed: int = 0
    trials: int = 100
    idle_steps: int = 100
    learn_steps: int = 1800
    sweeps: int = 3
    run_steps: int = 300
    f_hz: float = 10.0
    reference: str = "circle"
    rig_seed: int | None = None
    kappa: float = 0.0
    free_f: bool = False  # the paper's future work: learn at several f, solve for (α, f)
    progress: bool = True
    figures: bool = True
    twin: bool = False  # also run the experiment through the whole chain (ubot run --twin)
    twin_trials: int = 3  # trials per controller in the twin (each is 10 s of emulated firmware)


REFERENCES = ("circle", "scurve", "line")


def reference_headings(kind: str, n_steps: int) -> np.ndarray:
    """Headings (rad) of the built-in reference trajectories, one per frame."""
    k = np.arange(n_steps) / n_steps
    if kind == "circle":
        return control.wrap_angle(2 * np.pi * k)
    if kind == "scurve":
        return 0.5 * np.pi * np.sin(2 * np.pi * k)
    if kind == "line":
        return np.full(n_steps, np.pi / 4)
    raise ValueError(f"unknown reference {kind!r}: choose one of {', '.join(REFERENCES)}")


TABLE_KEYS = ("final_position_error_um", "median_vx_error_um_s", "median_vy_error_um_s")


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


def _trial_metrics(log: runlog.RunLog, p_des: np.ndarray, v_des: np.ndarray, dt_s: float) -> dict:
    p = np.column_stack([log.extra["x_true"], log.extra["y_true"]]) if "x_true" in log.extra else log.positions_um
    return trial_errors(p, p_des, v_des, dt_s)


def improvement_pct(base: float, corr: float) -> float:
    return float(100.0 * (base - corr) / base) if base > 0 else 0.0


def summary_table(results: dict) -> dict:
    """Mean over trials, baseline vs corrected, and the improvement (%) (NaN without trials)."""
    table = {}
    for key in TABLE_KEYS:
        b, c = (float(np.mean([r[key] for r in results[m]])) if results[m] else float("nan")
                for m in ("baseline", "corrected"))
        table[key] = {"baseline": b, "corrected": c, "improvement_pct": improvement_pct(b, c)}
    return table


def run(**kwargs) -> dict:
    """Run the demo; returns the metrics dict (also written to ``out_dir/metrics.json``)."""
    cfg = DemoConfig(**kwargs)
    if cfg.reference not in REFERENCES:
        raise ValueError(f"unknown reference {cfg.reference!r}: choose one of {', '.join(REFERENCES)}")
    if cfg.trials < 1 or cfg.run_steps < 2 or cfg.learn_steps < 10 or cfg.idle_steps < 2:
        raise ValueError("demo: trials >= 1, run_steps >= 2, learn_steps >= 10 and idle_steps >= 2 are needed")
    if cfg.twin and cfg.kappa:
        raise ValueError("demo --twin does not take --kappa (the loop solves eq. 14 without the uncertainty term)")
    if cfg.twin and cfg.twin_trials < 1:
        raise ValueError("demo: twin_trials >= 1 is needed")
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings = {}
    t_start = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(total=3 + 2 * cfg.trials, desc="ubot demo", disable=None if cfg.progress else True, unit="step")

    rig = RigParams.sample(np.random.default_rng(cfg.rig_seed)) if cfg.rig_seed is not None else RigParams.mismatched()
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    nominal = RollingUbotEnv(model_mismatch=False)
    dt = env.dt_s

    # 1. learning data on the mismatched rig
    bar.set_postfix_str("learning sweep")
    f_values = cfg.f_hz * np.array([0.5, 0.75, 1.0, 1.25]) if cfg.free_f else None
    sched = experiment.concat(
        experiment.idle_schedule(cfg.idle_steps),
        experiment.learn_schedule_multi_f(cfg.learn_steps, f_values) if cfg.free_f
        else experiment.learn_schedule(cfg.learn_steps, cfg.f_hz, cfg.sweeps),
    )
    learn_log = experiment.rollout(env, sched, seed=cfg.seed, source=str(out / "learn_log.csv"))
    runlog.write(out / "learn_log.csv", learn_log)
    bar.update()

    # 2. train
    bar.set_postfix_str("training GPs")
    t0 = time.perf_counter()
    model = learn.fit_from_log(learn_log, random_state=cfg.seed)
    timings["train_s"] = time.perf_counter() - t0
    model.save(out / "model.json")
    bar.update()

    # 3. desired trajectory on the nominal rig
    alpha_ref = reference_headings(cfg.reference, cfg.run_steps)
    v_des = nominal_velocity(alpha_ref, cfg.f_hz, nominal.a0_nominal_um)
    des_log = experiment.rollout(
        nominal, experiment.command_schedule(alpha_ref, cfg.f_hz, "desired", extra={"vx_des": v_des[:, 0], "vy_des": v_des[:, 1]}),
        seed=cfg.seed, observed=False,
    )
    p_des = des_log.positions_um
    t0 = time.perf_counter()
    alpha_base = control.baseline_heading(model, v_des)
    f_base = f_corr = np.full(cfg.run_steps, cfg.f_hz)
    if cfg.free_f:
        # eq. 7 with f too; eq. 14 over (α, f) within the learned frequency range
        f_base = np.clip(control.baseline_frequency(model, v_des), f_values[0], f_values[-1])
        alpha_corr, f_corr = control.FreeFrequencySolver(model, f_values[0], f_values[-1]).solve(v_des)
    else:
        alpha_corr = control.HeadingSolver(model, cfg.f_hz, kappa=cfg.kappa).solve(v_des)
    timings["solve_per_step_ms"] = 1e3 * (time.perf_counter() - t0) / cfg.run_steps
    bar.update()

    # 4. trials
    results = {"baseline": [], "corrected": []}
    logs0 = {}
    for method, alphas, freqs in (("baseline", alpha_base, f_base), ("corrected", alpha_corr, f_corr)):
        sched = experiment.command_schedule(alphas, freqs, method, extra={"vx_des": v_des[:, 0], "vy_des": v_des[:, 1]})
        bar.set_postfix_str(f"{method} trials")
        for i in range(cfg.trials):
            log = experiment.rollout(env, sched, seed=cfg.seed + 1 + i)
            results[method].append(_trial_metrics(log, p_des, v_des, dt))
            if i == 0:
                logs0[method] = log
                runlog.write(out / f"{method}_trial0.csv", log)
            bar.update()
    bar.close()

    table = summary_table(results)
    timings["total_s"] = time.perf_counter() - t_start
    metrics = {
        "config": asdict(cfg),
        "table": table,
        "model": {
            "a0_hat_um": model.a0_hat_um,
            "a0_nominal_um": nominal.a0_nominal_um,
            "drift_hat_um_s": model.drift_hat_um_s.tolist(),
            "drift_true_um_s": list(rig.drift_um_s),
            "length_scales": [ax.length_scale.tolist() for ax in model.axes],
            "n_gp_points": int(model.axes[0].inputs.shape[0]),
        },
        "rig": asdict(rig),
        "timings": timings,
    }
    if cfg.figures:
        from . import report

        metrics["figures"] = report.write_demo_report(out, cfg, metrics, model, p_des, v_des, results, logs0, learn_log)
    runlog.atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    if cfg.twin:  # after the simulation's results are safe on disk
        from .loop.run import RunError

        try:
            metrics["twin"], twin_results = _run_twin(cfg, out, table)
            if cfg.figures:
                from . import report

                metrics["figures"] = report.write_twin_report(out, cfg, metrics, twin_results)
        except RunError as exc:
            metrics["twin"] = {"error": str(exc)}
        runlog.atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return metrics


def _run_twin(cfg: DemoConfig, out: Path, sim_table: dict) -> dict:
    """The same experiment through the whole chain: firmware in simavr, coil plant,
    synthetic microscope, tracker, C++ core (``ubot run experiment --twin``)."""
    from .loop.config import resolve
    from .loop.run import RunError
    from .loop.run import run as run_loop

    twin_out = out / "twin"
    if (twin_out / "run_log.csv").exists():
        # a report folder is rewritten by each demo; the twin's recording is kept aside
        twin_out.rename(out / f"twin-{time.strftime('%Y%m%d-%H%M%S')}")
    run_cfg = resolve(overrides={
        "mode": "experiment", "twin": True, "out_dir": str(twin_out), "seed": cfg.seed, "trials": cfg.twin_trials,
        "idle_steps": cfg.idle_steps, "learn_steps": cfg.learn_steps, "sweeps": cfg.sweeps,
        "run_steps": cfg.run_steps, "f_hz": cfg.f_hz, "reference": cfg.reference, "free_f": cfg.free_f,
        "rig_seed": -1 if cfg.rig_seed is None else cfg.rig_seed, "progress": cfg.progress,
    })
    t0 = time.perf_counter()
    rep = run_loop(run_cfg, say=lambda m: None)
    if "table" not in rep:
        raise RunError(f"{rep['log']}: the twin run has no complete baseline and corrected trials")
    diff = {k: rep["table"][k]["improvement_pct"] - sim_table[k]["improvement_pct"] for k in sim_table}
    from .loop import metrics as loop_metrics

    results = loop_metrics.trial_metrics(runlog.read(rep["log"]))
    return {"table": rep["table"], "improvement_difference_pp": diff, "latency": rep.get("latency"),
            "coils_off": rep.get("coils_off"), "log": rep["log"], "wall_s": time.perf_counter() - t0,
            "trials": cfg.twin_trials}, results


def format_twin(metrics: dict) -> str:
    """The twin's table and how far its improvements are from the simulation's."""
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


def format_table(metrics: dict) -> str:
    """The Table-I-style table as text."""
    rows = [
        ("Final position error", "final_position_error_um", "µm"),
        ("Median |vx| error", "median_vx_error_um_s", "µm/s"),
        ("Median |vy| error", "median_vy_error_um_s", "µm/s"),
    ]
    lines = [f"{'':22s} {'Baseline':>14s} {'Corrected':>14s} {'Improvement':>12s}"]
    for label, key, unit in rows:
        r = metrics["table"][key]
        lines.append(
            f"{label:22s} {r['baseline']:>9.2f} {unit:4s} {r['corrected']:>9.2f} {unit:4s} {r['improvement_pct']:>10.0f} %"
        )
    return "\n".join(lines)
