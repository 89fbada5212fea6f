"""Commands of the learning side: ``demo``, ``simulate``, ``train``, ``solve``, ``predict``."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from .common import UsageError, say

# A solve whose best velocity misses the desired one by more than this share of the
# desired speed (relative to the drift) is told it asked for more than the model reaches.
REACH_TOLERANCE = 0.05


# ------------------------------------------------------------------ commands

def cmd_demo(args) -> int:
    from .. import demo
    from ..experiment.metrics import format_tables, format_twin
    from .common import CommandFailed

    if args.bots > 1:  # two bots, one field: the benchmark of docs/multibot.md (and the twin)
        res = demo.run_bots(out_dir=args.out, bots=args.bots, cases=50 if args.trials is None else args.trials,
                            seed=args.seed, twin_cases=args.twin_trials if args.twin else None, progress=not args.quiet,
                            say=say)
        if args.twin and not all(c["reached"] for c in res["twin"]):
            raise CommandFailed("twin: not every case reached its goals")
        return 0
    learners = {"both": ("structured", "paper"), "structured": ("structured",), "paper": ("paper",)}[args.learner]
    metrics = demo.run(learners=learners,
        out_dir=args.out, seed=args.seed, trials=100 if args.trials is None else args.trials, idle_steps=args.idle_steps,
        learn_steps=args.learn_steps, run_steps=args.run_steps, f_hz=args.f, reference=args.reference,
        rig_seed=args.rig_seed, kappa=args.kappa, free_f=args.free_f, progress=not args.quiet,
        twin=args.twin, twin_trials=args.twin_trials, planner=args.planner or "",
    )
    say(format_tables(metrics))
    if "planner" in metrics:
        for ref, scores in metrics["planner"]["scores"].items():
            say(f"planner, {ref}: " + ", ".join(
                f"{ctl} rms {sc['rms_path_error_um']:.2f} um" + (f" ({sc['collisions']} collisions)" if ref == "course" else "")
                for ctl, sc in scores.items()))
    if args.twin:
        if "error" in metrics["twin"]:
            raise CommandFailed(f"twin: {metrics['twin']['error']}")
        say(format_twin(metrics))
    say(f"report: {Path(args.out) / 'report.html'}  (training {metrics['timings']['train_s']:.1f} s, "
        f"total {metrics['timings']['total_s']:.1f} s)")
    return 0


def cmd_simulate(args) -> int:
    from ..experiment import schedules
    from ..io import runlog
    from ..io.files import check_outputs
    from ..sim import RollingUbotEnv

    check_outputs([args.output], args.force)
    env = RollingUbotEnv(model_mismatch=not args.no_mismatch, rig_seed=args.rig_seed)
    if args.commands:
        sched = schedules.schedule_from_csv(args.commands, args.phase)
    else:
        parts = []
        if args.idle_steps:
            parts.append(schedules.idle_schedule(args.idle_steps))
        if args.learn_steps:
            if args.f_values:
                parts.append(schedules.learn_schedule_multi_f(args.learn_steps, args.f_values))
            else:
                parts.append(schedules.learn_schedule(args.learn_steps, args.f, args.sweeps))
        if not parts:
            raise UsageError("nothing to run (give --idle-steps, --learn-steps or --commands)")
        sched = schedules.concat(*parts)
    bar = _progress_bar(len(sched["alpha"]), "ubot simulate", args.quiet)
    try:
        log = schedules.rollout(env, sched, seed=args.seed, source=args.output, bar=bar)
    finally:
        bar.close()
    runlog.write(args.output, log, overwrite=args.force)
    say(f"wrote {args.output}: {len(log)} rows, {log.t[-1]:.2f} s")
    return 0


def _progress_bar(total: int, desc: str, quiet: bool):
    """A tqdm bar on a terminal only (``disable=None``), none with ``--quiet``."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=True if quiet else None, unit="step", leave=False)


def cmd_train(args) -> int:
    from ..io import multilog, runlog
    from ..io.files import check_outputs, per_robot_path

    log = runlog.read(args.log)
    bots = multilog.split(log)
    if len(bots) > 1:  # a multi-bot log: one model per bot id
        outs = [str(per_robot_path(args.output, k, True)) for k in range(len(bots))]
        check_outputs(outs, args.force)
        for k, (bot_log, out) in enumerate(zip(bots, outs)):
            say(f"robot {k}:")
            _train_one(args, bot_log, out)
        return 0
    check_outputs([args.output], args.force)
    _train_one(args, log, args.output)
    return 0


def _train_one(args, log, output) -> None:
    import warnings

    from ..learn.errors import FitWarning
    from ..learn.learner import PROGRESS_STEPS
    from ..learn.train import fit_from_log

    if args.learner == "paper":
        model = fit_from_log(log, learner="paper", span=args.span, n_restarts_optimizer=args.restarts,
                             random_state=args.seed)
    else:
        bar = _progress_bar(PROGRESS_STEPS, "ubot train", args.quiet)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FitWarning)
            model = fit_from_log(log, lag=args.lag, restarts=not args.no_restarts, threads=args.threads, bar=bar,
                                 stepout_mean=not args.no_stepout_mean)
        bar.close()
        for w in caught:
            say(f"warning: {w.message}")
    model.save(output, overwrite=args.force)
    ls = ", ".join("[" + " ".join(f"{v:.3g}" for v in ax.length_scale) + "]" for ax in model.axes)
    f_desc = (f"f input over [{model.f_train_hz[0]:g}, {model.f_train_hz[1]:g}] Hz" if model.f_is_input
              else f"f = {model.f_fixed_hz:g} Hz")
    say(f"wrote {output} (model file version {model.version}, {args.learner} learner): a0_hat = "
        f"{model.a0_hat_um:.4g} µm, D_hat = ({model.drift_hat_um_s[0]:.3g}, {model.drift_hat_um_s[1]:.3g}) µm/s, "
        f"{model.axes[0].n_terms} GP terms, {f_desc}, length scales {ls}")
    if model.version != 1:
        nz = model.noise
        d = nz.get("process_um2_s")
        say(f"noise: tracking sigma_p = {nz['tracking_um']:.4g} µm (on positions), process q = {d:.4g} µm²/s "
            f"(Brownian D = q/2 = {d / 2:.4g} µm²/s); lag = {model.lag_frames:.2f} frames "
            f"({1e3 * model.lag_s:.0f} ms); {model.training.get('n_rows')} rows, every one used")
        so = model.training.get("stepout_mean")
        if so:
            say(f"step-out mean: {'kept' if so['kept'] else 'not kept'} (log likelihood {so['log_likelihood_gain']:+.1f} "
                f"against a penalty of {so['penalty']:.1f}; circular-field step-out "
                f"{math.exp(so['params']['log_f_stepout_hz']):.3g} Hz)"
                + (f"; nothing left that varies with heading on the {' and '.join(so['flat_axes'])} axis"
                   if so["kept"] and so["flat_axes"] else ""))
        rm = model.training.get("rolling_mean")
        if rm:
            say(f"rolling mean (f as input): {'kept' if rm['kept'] else 'not kept'} (log likelihood "
                f"{rm['log_likelihood_gain']:+.1f} against a penalty of {rm['penalty']:.1f}; circular-field step-out "
                f"{rm['f_stepout_hz']:.3g} Hz, coil gains {', '.join(f'{g:.2f}' for g in rm['coil_gain'])}, "
                f"fit {rm['fit_rms_um_s']:.3g} µm/s rms per heading bin)")
        from ..learn.heldout import train_heldout

        h = train_heldout(log, model)
        say(f"held-out (every third 2 s block, rms |v_pred - v_meas| over {h['window_s']:g} s windows): "
            f"learned {h['learned_um_s']:.3f} µm/s, paper's eq. 2 model {h['parametric_um_s']:.3f} µm/s")


def _free_f_solver(model, args):
    from ..control.headings import FreeFrequencySolver

    if args.method != "corrected":
        raise UsageError("--free-f solves the corrected problem only (the baseline's f is |v_d − D̂| / â0)")
    if not model.f_is_input:
        raise UsageError(f"{args.model}: --free-f needs a model trained on learning rows at more than one frequency "
                         f"(this one learned at f = {model.f_fixed_hz:g} Hz only)")
    f_min = model.f_train_hz[0] if args.f_min is None else args.f_min
    f_max = model.f_train_hz[1] if args.f_max is None else args.f_max
    return FreeFrequencySolver(model, f_min, f_max, kappa=args.kappa)


def _check_f(f, where):
    bad = np.flatnonzero(~((f > 0) & (f <= 1000)))
    if bad.size:
        row = "" if where == "--f" else f"row {bad[0] + 2}: "
        raise UsageError(f"{where}: {row}f must be a positive frequency up to 1000 Hz, got {f[bad[0]]:g}")


def _warn_unreachable(model, vd, alpha, f, where: str) -> None:
    """One warning line when the model cannot reach some desired velocities: the answer
    is then the closest velocity it reaches (the desired one clipped to what it can do)."""
    from ..control.headings import core_model

    core = core_model(model)  # O(M) a row in C++; the Python path is ~10x slower on big batches
    v = core.velocity(np.asarray(alpha, float), np.asarray(f, float)) if core is not None else \
        model.predict_velocity(alpha, f)
    miss = np.linalg.norm(v - vd, axis=1)
    speed = np.linalg.norm(vd - model.drift_hat_um_s, axis=1)
    far = miss > REACH_TOLERANCE * np.maximum(speed, 1.0)
    if far.any():
        i = int(np.argmax(np.where(far, miss, -1.0)))
        what = "the desired velocity is" if len(vd) == 1 else f"{int(far.sum())} of {len(vd)} desired velocities are"
        row = "" if len(vd) == 1 else f" (farthest: row {i + 2})"
        reach = (f"f in [{model.f_train_hz[0]:g}, {model.f_train_hz[1]:g}] Hz" if np.ptp(f) > 0 or model.f_is_input
                 else f"f = {float(f[0]):g} Hz")
        print(f"ubot solve: warning: {where}: {what} beyond what the model reaches at {reach}{row}: "
              f"({vd[i, 0]:.3g}, {vd[i, 1]:.3g}) µm/s answered with the closest it reaches, "
              f"({v[i, 0]:.3g}, {v[i, 1]:.3g}) µm/s, {miss[i]:.3g} µm/s away", file=sys.stderr)


def _read_batch(path, required):
    from ..io.limits import check_limits
    from ..io.table import TableError, read_table

    tab = read_table(path, required=required)
    check_limits(tab, str(path), TableError)
    return tab


def cmd_solve(args) -> int:
    from ..control.headings import solve_batch
    from ..io.files import check_outputs
    from ..io.table import write_table
    from ..learn.model import MismatchModel

    if (args.vd is None) == (args.batch is None):
        raise UsageError("give exactly one of --vd VX VY or --batch IN.csv")
    if args.batch is not None and not args.output:
        raise UsageError("--batch needs -o OUT.csv")
    if args.output:
        check_outputs([args.output], args.force)
    model = MismatchModel.load(args.model)
    if args.batch is not None:
        tab = _read_batch(args.batch, ("vx_des", "vy_des"))
        vd = np.column_stack([tab["vx_des"], tab["vy_des"]])
        if args.free_f:
            tab["alpha"], tab["f"] = _free_f_solver(model, args).solve(vd)
            _warn_unreachable(model, vd, tab["alpha"], tab["f"], args.batch)
            write_table(args.output, tab, overwrite=args.force)
            say(f"wrote {args.output}: {len(vd)} headings and frequencies (corrected, free f)")
            return 0
        f = tab["f"] if "f" in tab else np.full(len(vd), args.f if args.f is not None else model.f_fixed_hz)
        _check_f(f, args.batch)
        tab["alpha"] = solve_batch(model, vd, f, args.method, args.kappa, args.backend, args.path)
        _warn_unreachable(model, vd, tab["alpha"], f, args.batch)
        write_table(args.output, tab, overwrite=args.force)
        say(f"wrote {args.output}: {len(vd)} headings ({args.method})")
        return 0
    vd = np.asarray([args.vd], dtype=float)
    if not np.all(np.isfinite(vd)) or np.any(np.abs(vd) > 1e5):
        raise UsageError("--vd must be finite numbers within ±1e5 µm/s")
    if args.free_f:
        alpha, f = _free_f_solver(model, args).solve(vd)
    else:
        f = np.asarray([args.f if args.f is not None else model.f_fixed_hz])
        _check_f(f, "--f")
        alpha = solve_batch(model, vd, f, args.method, args.kappa, args.backend, args.path)
    _warn_unreachable(model, vd, alpha, np.asarray(f, float), "--vd")
    v, sd = model.predict_velocity(alpha, f, return_std=True)
    say(json.dumps({
        "alpha_rad": float(alpha[0]), "f_hz": float(f[0]), "method": args.method,
        "v_pred_um_s": [float(v[0, 0]), float(v[0, 1])], "sigma_um_s": [float(sd[0, 0]), float(sd[0, 1])],
        "v_des_um_s": [float(vd[0, 0]), float(vd[0, 1])],
    }))
    return 0


def cmd_predict(args) -> int:
    from ..io.files import check_outputs
    from ..io.table import write_table
    from ..learn.model import MismatchModel

    check_outputs([args.output], args.force)
    model = MismatchModel.load(args.model)
    required = ("alpha", "f") if model.f_is_input else ("alpha",)
    tab = _read_batch(args.batch, required)
    f = tab["f"] if "f" in tab else np.full(len(tab["alpha"]), model.f_fixed_hz)
    v, sd = model.predict_velocity(tab["alpha"], f, return_std=True)
    tab.update(vx_pred=v[:, 0], vy_pred=v[:, 1], vx_sigma=sd[:, 0], vy_sigma=sd[:, 1])
    write_table(args.output, tab, overwrite=args.force)
    say(f"wrote {args.output}: {len(f)} predictions")
    return 0


# ------------------------------------------------------------------ parser

def _lag_arg(s: str):
    import argparse
    import math

    if s == "auto":
        return s
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of frames or 'auto': {s!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"lag must be >= 0 frames: {s!r}")
    return v


def add_commands(sub) -> None:
    from ..control.references import HEADING_REFERENCES

    d = sub.add_parser("demo", help="the paper's in-silico experiment, with a report folder",
                       description="Idle + learning sweep on a mismatched simulated rig, GP training, then baseline "
                                   "and corrected runs over many trials; writes figures, metrics.json and report.html.")
    d.add_argument("--out", default="reports/demo", help="report folder (default: %(default)s)")
    d.add_argument("--seed", type=int, default=0, help="noise seed (default: %(default)s)")
    d.add_argument("--trials", type=int, default=None,
                   help="trials per controller (default: 100; with --bots 2, cases: 50)")
    d.add_argument("--idle-steps", type=int, default=100, help="idle frames (default: %(default)s)")
    d.add_argument("--learn-steps", type=int, default=1800, help="learning frames (default: %(default)s)")
    d.add_argument("--run-steps", type=int, default=300, help="frames of the reference run (default: %(default)s)")
    d.add_argument("--f", type=float, default=10.0, help="rolling frequency, Hz (default: %(default)s)")
    d.add_argument("--reference", default="circle", choices=HEADING_REFERENCES, help="reference trajectory")
    d.add_argument("--rig-seed", type=int, default=None, help="draw a random mismatched rig from this seed")
    d.add_argument("--kappa", type=float, default=0.0, help="uncertainty penalty κ on σ² in eq. 14 (default 0)")
    d.add_argument("--free-f", action="store_true",
                   help="future work of the paper: learn at 0.5, 0.625, … 1.25 × f (7 levels) and solve for (α, f) (C++ core)")
    d.add_argument("--twin", action="store_true",
                   help="also run the experiment through the whole chain: the firmware in simavr drives a simulated "
                        "rig filmed by a synthetic microscope, tracked, controlled by the C++ core (ubot run --twin)")
    d.add_argument("--twin-trials", type=int, default=3, help="trials per controller in the twin (default: %(default)s)")
    d.add_argument("--learner", default="both", choices=["both", "structured", "paper"],
                   help="Table I with the structured learner, the paper's, or both side by side (default: both, "
                        "same learning log and seeds; the first drives the report)")
    d.add_argument("--planner", choices=["mpc"], default=None,
                   help="also every controller (eq. 7, eq. 14, feedback, MPC) on a figure-8 and an obstacle course "
                        "(planner.png; docs/planner.md)")
    d.add_argument("--bots", type=int, default=1,
                   help="2: two bots under one field, each to its own goal (docs/multibot.md): multibot.json and "
                        "multibot.png; with --twin also through the firmware (ubot run goals --twin)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=cmd_demo)

    s = sub.add_parser("simulate", help="run the simulator and write a run log",
                       description="Play the paper's idle + learning protocol (or a command CSV with columns "
                                   "alpha,f[,gamma,vx_des,vy_des]) on the simulated rig; writes a run log.")
    s.add_argument("-o", "--output", required=True, help="run log CSV to write")
    s.add_argument("--commands", help="command CSV, one row per frame (alpha rad, f Hz[, gamma rad])")
    s.add_argument("--phase", default="run", help="phase word for --commands rows (default: %(default)s)")
    s.add_argument("--idle-steps", type=int, default=100, help="idle frames (default: %(default)s)")
    s.add_argument("--learn-steps", type=int, default=1800, help="learning frames (default: %(default)s)")
    s.add_argument("--sweeps", type=int, default=3, help="α sweeps over the learning frames (default: %(default)s)")
    s.add_argument("--f", type=float, default=10.0, help="learning frequency, Hz (default: %(default)s)")
    s.add_argument("--f-values", type=float, nargs="+", help="learn at each of these frequencies in turn (Hz)")
    s.add_argument("--seed", type=int, default=0, help="noise seed")
    s.add_argument("--rig-seed", type=int, default=None, help="random mismatched rig from this seed")
    s.add_argument("--no-mismatch", action="store_true", help="the exact nominal model, no noise")
    s.add_argument("--force", action="store_true", help="replace the output file if it exists")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_simulate)

    t = sub.add_parser("train", help="train the mismatch model on a run log",
                       description="D̂ from the idle rows, â0, and the GP of the velocity error; writes the JSON model file. "
                                   "The structured learner (default) uses every row with tracking + process noise and the "
                                   "command lag, all by marginal likelihood; --learner paper is the paper's method.")
    t.add_argument("log", help="run log CSV")
    t.add_argument("-o", "--output", required=True,
                   help="model JSON to write (a multi-bot log, with x_robot1, y_robot1, ...: one per bot, "
                        "OUT_robot0.json, OUT_robot1.json, ... or {robot} in the name replaced by the bot id)")
    t.add_argument("--learner", default="structured", choices=["structured", "paper"],
                   help="structured GP (file version 3, default) or the paper's scikit-learn GP (version 1)")
    t.add_argument("--lag", type=_lag_arg, default="auto",
                   help="command-to-motion lag in frames, or 'auto' to estimate it (structured; default: %(default)s)")
    t.add_argument("--no-restarts", action="store_true", help="structured: one optimiser start only")
    t.add_argument("--threads", type=int, default=None, help="BLAS threads (threadpoolctl; default 1, fastest here)")
    t.add_argument("--no-stepout-mean", action="store_true",
                   help="structured: no grey-box step-out mean (fixed f) or rolling mean (f as input); by default "
                        "it is tried and kept when it pays: docs/learning.md")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--span", type=int, default=1, help="paper: velocity difference span, odd (default: %(default)s)")
    t.add_argument("--restarts", type=int, default=0, help="paper: GP optimiser restarts (default: %(default)s)")
    t.add_argument("--seed", type=int, default=0, help="paper: random state of the GP optimiser")
    t.add_argument("--force", action="store_true", help="replace the model file if it exists")
    t.set_defaults(func=cmd_train)

    so = sub.add_parser("solve", help="headings for desired velocities",
                        description="Baseline (eq. 7) or corrected (eq. 14, global minimum) heading for a desired velocity.")
    so.add_argument("model", help="model JSON")
    so.add_argument("--vd", type=float, nargs=2, metavar=("VX", "VY"), help="desired velocity, µm/s")
    so.add_argument("--batch", help="CSV with vx_des,vy_des[,f]")
    so.add_argument("-o", "--output", help="output CSV for --batch (input columns + alpha)")
    so.add_argument("--f", type=float, help="rolling frequency, Hz (default: the model's)")
    so.add_argument("--method", default="corrected", choices=["baseline", "corrected"])
    so.add_argument("--kappa", type=float, default=0.0, help="uncertainty penalty κ (default 0)")
    so.add_argument("--free-f", action="store_true", help="solve for (α, f) jointly (model with f as input); writes alpha and f")
    so.add_argument("--f-min", type=float, help="lowest f for --free-f, Hz (default: the model's learning range)")
    so.add_argument("--f-max", type=float, help="highest f for --free-f, Hz (default: the model's learning range)")
    so.add_argument("--force", action="store_true", help="replace the output file if it exists")
    so.add_argument("--backend", default="auto", choices=["auto", "core", "python"],
                    help="C++ core (auto: when built) or the pure-Python reference")
    so.add_argument("--path", default="auto", choices=["auto", "exact", "fast"],
                    help="C++ core: the exact GP sums, their Fourier series (fast), or auto: the series when its "
                         "error, measured when the solver is built, is below 1e-9 µm/s (default)")
    so.set_defaults(func=cmd_solve)

    pr = sub.add_parser("predict", help="predicted velocities for commands",
                        description="Learned-model velocity (µm/s) and its latent σ for each row of alpha[,f].")
    pr.add_argument("model", help="model JSON")
    pr.add_argument("--batch", required=True, help="CSV with alpha[,f]")
    pr.add_argument("-o", "--output", required=True, help="output CSV (input + vx_pred,vy_pred,vx_sigma,vy_sigma)")
    pr.add_argument("--force", action="store_true", help="replace the output file if it exists")
    pr.set_defaults(func=cmd_predict)
