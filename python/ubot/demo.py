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
6. With ``planner="mpc"``: every controller of ``ubot.policies`` (eq. 7, eq. 14, feedback,
   MPC) follows a figure-8 and an obstacle course on the same rig and model
   (``planner.png``, ``metrics["planner"]``).
7. With ``twin``: the same experiment through the whole chain (``ubot run experiment
   --twin``: the firmware in simavr, the coil plant, the synthetic microscope, the tracker,
   the C++ core), beside the simulation.

Metrics per trial use the simulator's true positions: final position error (µm) and the
median over steps of |v_x − v_x,d| and |v_y − v_y,d| (µm/s), velocities from the true
positions frame to frame; the table gives their mean over trials.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .control.headings import FreeFrequencySolver, HeadingSolver, baseline_frequency, baseline_heading
from .control.references import HEADING_REFERENCES, reference_headings
from .control.steering import lag_target
from .experiment import report
from .experiment.metrics import format_table, format_twin, summary_table, trial_errors
from .experiment.schedules import GAMMA_VERTICAL_RAD, ExperimentSettings, command_schedule, rollout
from .io import runlog
from .io.files import atomic_write_text
from .learn.options import PaperOptions, StructuredOptions
from .learn.train import fit_with
from .sim import RollingUbotEnv, make_rig, nominal_velocity
from .sim.oracle import best_commands

__all__ = ["DemoConfig", "format_table", "format_twin", "run"]


@dataclass
class DemoConfig(ExperimentSettings):
    """Settings of ``ubot demo`` (units in names); the experiment's are ``ExperimentSettings``'."""

    out_dir: str = "reports/demo"
    trials: int = 100
    rig_seed: int | None = None
    kappa: float = 0.0
    progress: bool = True
    figures: bool = True
    twin: bool = False  # also run the experiment through the whole chain (ubot run --twin)
    twin_trials: int = 3  # trials per controller in the twin (each is 10 s of emulated firmware)
    learners: tuple = ("structured", "paper")  # Table I for each (same learning log, same seeds); the first drives the report
    ceiling: bool = True  # also run the true plant's best command (the simulator knows it)
    planner: str = ""  # "mpc": also every controller of ubot.policies on a figure-8 and an obstacle course


def _check(cfg: DemoConfig) -> None:
    from .learn.options import LEARNERS

    cfg.learners = tuple(cfg.learners)
    if not cfg.learners or any(name not in LEARNERS for name in cfg.learners):
        raise ValueError(f"demo: learners must be among {', '.join(LEARNERS)}, got {cfg.learners!r}")
    if cfg.reference not in HEADING_REFERENCES:
        raise ValueError(f"unknown reference {cfg.reference!r}: choose one of {', '.join(HEADING_REFERENCES)}")
    if cfg.trials < 1 or cfg.run_steps < 2 or cfg.learn_steps < 10 or cfg.idle_steps < 2:
        raise ValueError("demo: trials >= 1, run_steps >= 2, learn_steps >= 10 and idle_steps >= 2 are needed")
    if not (np.isfinite(cfg.kappa) and cfg.kappa >= 0):
        raise ValueError(f"demo: kappa must be a finite number >= 0, got {cfg.kappa!r}")
    if cfg.planner not in ("", "mpc"):
        raise ValueError(f"demo: planner must be 'mpc' or empty, got {cfg.planner!r}")
    if cfg.twin and cfg.twin_trials < 1:
        raise ValueError("demo: twin_trials >= 1 is needed")


def _commands(cfg: DemoConfig, model, v_des: np.ndarray) -> dict:
    """The baseline's and the corrected controller's (α, f) for each desired velocity;
    the corrected one aims at the velocity wanted when its command takes effect (the
    model's lag: 0 for the paper's learner, which has none)."""
    n = len(v_des)
    alpha_base = baseline_heading(model, v_des)
    v_des = lag_target(v_des, model.lag_frames)
    f_base = f_corr = np.full(n, cfg.f_hz)
    if cfg.free_f:
        # eq. 7 with f too; eq. 14 over (α, f) within the learned frequency range
        f_lo, f_hi = cfg.learn_frequencies_hz()[[0, -1]]
        f_base = np.clip(baseline_frequency(model, v_des), f_lo, f_hi)
        alpha_corr, f_corr = FreeFrequencySolver(model, f_lo, f_hi, kappa=cfg.kappa).solve(v_des)
    else:
        alpha_corr = HeadingSolver(model, cfg.f_hz, kappa=cfg.kappa).solve(v_des)
    return {"baseline": (alpha_base, f_base), "corrected": (alpha_corr, f_corr)}


def _trials(cfg: DemoConfig, env, commands: dict, v_des, p_des, out: Path, bar):
    """``trials`` runs of each controller, each with its own noise seed; trial 0's logs kept."""
    results = {m: [] for m in commands}
    logs0 = {}
    out.mkdir(parents=True, exist_ok=True)
    extra = {"vx_des": v_des[:, 0], "vy_des": v_des[:, 1]}
    for method, (alphas, freqs) in commands.items():
        sched = command_schedule(alphas, freqs, method, extra=extra)
        bar.set_postfix_str(f"{method} trials")
        for i in range(cfg.trials):
            log = rollout(env, sched, seed=cfg.seed + 1 + i)
            p = np.column_stack([log.extra["x_true"], log.extra["y_true"]])
            results[method].append(trial_errors(p, p_des, v_des, env.dt_s))
            if i == 0:
                logs0[method] = log
                runlog.write(out / f"{method}_trial0.csv", log)
            bar.update()
    return results, logs0


def run(**kwargs) -> dict:
    """Run the demo; returns the metrics dict (also written to ``out_dir/metrics.json``)."""
    cfg = DemoConfig(**kwargs)
    _check(cfg)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings = {}
    t_start = time.perf_counter()
    from tqdm import tqdm

    n_runs = 2 * len(cfg.learners) + (1 if cfg.ceiling else 0)
    bar = tqdm(total=3 + n_runs * cfg.trials, desc="ubot demo", disable=None if cfg.progress else True, unit="step")
    rig = make_rig("mismatched", cfg.rig_seed)
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    nominal = RollingUbotEnv(model_mismatch=False)

    bar.set_postfix_str("learning sweep")  # 1. learning data on the mismatched rig
    learn_log = rollout(env, cfg.learning_schedule(), seed=cfg.seed, source=str(out / "learn_log.csv"))
    runlog.write(out / "learn_log.csv", learn_log)
    bar.update()

    bar.set_postfix_str("training GPs")  # 2. train, each learner on the same log
    models = {}
    for name in cfg.learners:
        t0 = time.perf_counter()
        options = StructuredOptions(warn=False) if name == "structured" else PaperOptions(random_state=cfg.seed)
        models[name] = fit_with(learn_log, options)
        timings[f"train_{name}_s"] = time.perf_counter() - t0
    model = models[cfg.learners[0]]
    timings["train_s"] = timings[f"train_{cfg.learners[0]}_s"]
    model.save(out / "model.json")
    for name in cfg.learners[1:]:
        models[name].save(out / f"model_{name}.json")
    bar.update()

    # 3. the desired trajectory on the nominal rig, and each controller's commands for it
    alpha_ref = reference_headings(cfg.reference, cfg.run_steps)
    v_des = nominal_velocity(alpha_ref, cfg.f_hz, nominal.a0_nominal_um)
    des_log = rollout(nominal, command_schedule(alpha_ref, cfg.f_hz, "desired",
                                                extra={"vx_des": v_des[:, 0], "vy_des": v_des[:, 1]}),
                      seed=cfg.seed, observed=False)
    p_des = des_log.positions_um
    t0 = time.perf_counter()
    commands = {name: _commands(cfg, m, v_des) for name, m in models.items()}
    timings["solve_per_step_ms"] = 1e3 * (time.perf_counter() - t0) / cfg.run_steps / len(models)
    first = dict(commands[cfg.learners[0]])
    if cfg.ceiling:
        # the ceiling: the true plant's best command for each desired velocity (the simulator
        # knows it), aimed at the moment it takes effect on a rig with a command lag
        f_range = tuple(cfg.learn_frequencies_hz()[[0, -1]]) if cfg.free_f else None
        first["oracle"] = best_commands(lag_target(v_des, rig.command_lag_s / env.dt_s), rig, GAMMA_VERTICAL_RAD,
                                        cfg.f_hz, f_range)[:2]
    bar.update()

    # 4. trials: each learner's baseline and corrected runs (same seeds); the oracle once
    tables = {}
    results, logs0 = _trials(cfg, env, first, v_des, p_des, out, bar)
    tables[cfg.learners[0]] = summary_table(results)
    for name in cfg.learners[1:]:
        res_n, _ = _trials(cfg, env, commands[name], v_des, p_des, out / f"trials_{name}", bar)
        if "oracle" in results:
            res_n["oracle"] = results["oracle"]
        tables[name] = summary_table(res_n)
    bar.close()

    timings["total_s"] = time.perf_counter() - t_start
    metrics = {
        "config": asdict(cfg),
        "table": tables[cfg.learners[0]],
        "tables": tables,
        "model": {
            "a0_hat_um": model.a0_hat_um,
            "a0_nominal_um": nominal.a0_nominal_um,
            "drift_hat_um_s": model.drift_hat_um_s.tolist(),
            "drift_true_um_s": list(rig.drift_um_s),
            "length_scales": [ax.length_scale.tolist() for ax in model.axes],
            "n_gp_points": int(model.axes[0].n_terms),
            "lag_frames": model.lag_frames,
            "noise": model.noise,
            "learners": {name: {"a0_hat_um": m.a0_hat_um, "lag_frames": m.lag_frames,
                                "length_scales": [ax.length_scale.tolist() for ax in m.axes],
                                "noise": m.noise, "gp_terms": int(m.axes[0].n_terms)} for name, m in models.items()},
        },
        "rig": asdict(rig),
        "timings": timings,
        "build": report.build_info(),
    }
    if cfg.planner:  # the policies on paths (ubot.policies; docs/planner.md)
        from .experiment.tracking import planner_comparison

        bar.set_postfix_str("planner")
        metrics["planner"] = planner_comparison(env, model, rig, out if cfg.figures else None, seed=cfg.seed)
    if cfg.figures:
        trials = report.DemoTrials(p_des, v_des, results, logs0)
        metrics["figures"] = report.write_demo_report(out, cfg, metrics, model, trials, learn_log, rig=rig)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    if cfg.twin:  # after the simulation's results are safe on disk
        _twin_section(cfg, out, metrics)
    return metrics


def _twin_section(cfg: DemoConfig, out: Path, metrics: dict) -> None:
    """Run the twin, add its results (or its error) to ``metrics`` and the report."""
    from .loop.run import RunError

    try:
        metrics["twin"], twin_results = _run_twin(cfg, out, metrics["table"])
        if cfg.figures:
            metrics["figures"] = report.write_twin_report(out, cfg, metrics, twin_results)
    except RunError as exc:
        metrics["twin"] = {"error": str(exc)}
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")


def _run_twin(cfg: DemoConfig, out: Path, sim_table: dict):
    """The same experiment through the whole chain: firmware in simavr, coil plant,
    synthetic microscope, tracker, C++ core (``ubot run experiment --twin``)."""
    from .experiment.metrics import trial_metrics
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
        "kappa": cfg.kappa, "rig_seed": -1 if cfg.rig_seed is None else cfg.rig_seed, "progress": cfg.progress,
    })
    t0 = time.perf_counter()
    rep = run_loop(run_cfg, say=lambda m: None)
    if rep.table is None:
        raise RunError(f"{rep.log}: the twin run has no complete baseline and corrected trials")
    diff = {k: rep.table[k]["improvement_pct"] - sim_table[k]["improvement_pct"] for k in sim_table}
    results = trial_metrics(runlog.read(rep.log))
    return {"table": rep.table, "improvement_difference_pp": diff, "latency": rep.latency,
            "coils_off": rep.coils_off, "log": rep.log, "wall_s": time.perf_counter() - t0,
            "trials": cfg.twin_trials}, results


def run_bots(out_dir: str = "reports/demo", bots: int = 2, cases: int = 50, seed: int = 0, learn_steps: int = 2400,
             twin_cases: int | None = None, progress: bool = True, say=print) -> dict:
    """``ubot demo --bots 2``: two bots, one field (docs/multibot.md): the simulator's benchmark
    (``experiment.multibot``: ``multibot.json``, ``multibot.png``) in ``out_dir``, and unless
    ``twin_cases`` is None the same through the firmware in simavr (``ubot run goals --twin``,
    in ``out_dir/twin-bots``): ``twin_cases`` random goals within 100 µm."""
    twin = twin_cases is not None
    from .experiment import multibot

    if bots != 2:
        raise ValueError(f"demo --bots: 2 is what the demo runs (got {bots}); ubot run goals takes more")
    if cases < 1 or (twin and twin_cases < 1):
        raise ValueError("demo --bots: trials and twin trials must be >= 1")
    out = Path(out_dir)
    res = multibot.run(multibot.BenchSettings(cases=cases, seed=seed, learn_steps=learn_steps), out_dir=out,
                       force=True, progress=progress, say=say)
    if twin:
        from .loop.config import resolve
        from .loop.run import format_summary
        from .loop.run import run as run_loop

        rng = np.random.default_rng(seed + 7)
        goals = out / "twin-goals.csv"
        rows = ["case,robot,dx_um,dy_um"]
        for c in range(twin_cases):
            for k in range(2):
                r, th = 100.0 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
                rows.append(f"{c},{k},{r * math.cos(th):.3f},{r * math.sin(th):.3f}")
        goals.write_text("\n".join(rows) + "\n")
        twin_out = out / "twin-bots"
        if (twin_out / "run_log.csv").exists():
            twin_out.rename(out / f"twin-bots-{time.strftime('%Y%m%d-%H%M%S')}")
        cfg = resolve(None, {"mode": "goals", "twin": True, "bots": 2, "goals": str(goals), "out_dir": str(twin_out),
                             "seed": seed, "learn_steps": min(learn_steps, 1200), "progress": progress})
        rep = run_loop(cfg, say=say)
        say(format_summary(rep))
        res["twin"] = rep.goals["cases"]
    return res
