"""The ``ubot`` command line: one entry point, ``--help`` on every command.

Every command's work is a plain function (``demo.run``, ``learn.fit_from_log`` …); this
module only parses arguments, prints, and turns known errors into one line on stderr and
exit status 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ERROR_EXIT = 2


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _known_errors():
    from . import csvio, learn, runlog

    return (CliError, runlog.RunLogError, learn.TrainingError, learn.ModelFileError, csvio.TableError, ValueError, OSError)


# ------------------------------------------------------------------ commands

def cmd_demo(args) -> int:
    from . import demo

    metrics = demo.run(
        out_dir=args.out, seed=args.seed, trials=args.trials, idle_steps=args.idle_steps,
        learn_steps=args.learn_steps, run_steps=args.run_steps, f_hz=args.f, reference=args.reference,
        rig_seed=args.rig_seed, kappa=args.kappa, free_f=args.free_f, progress=not args.quiet,
        twin=args.twin, twin_trials=args.twin_trials,
    )
    print(demo.format_table(metrics))
    if args.twin:
        if "error" in metrics["twin"]:
            print(f"ubot demo: error: twin: {metrics['twin']['error']}", file=sys.stderr)
            return 1
        print(demo.format_twin(metrics))
    print(f"report: {Path(args.out) / 'report.html'}  (training {metrics['timings']['train_s']:.1f} s, "
          f"total {metrics['timings']['total_s']:.1f} s)")
    return 0


def cmd_simulate(args) -> int:
    from . import experiment, runlog
    from .sim import RollingUbotEnv

    env = RollingUbotEnv(model_mismatch=not args.no_mismatch, rig_seed=args.rig_seed)
    if args.commands:
        from . import csvio

        tab = csvio.read_table(args.commands, required=("alpha", "f"))
        n = len(tab["alpha"])
        gamma = tab.get("gamma", np.full(n, experiment.GAMMA_VERTICAL_RAD))
        sched = {"alpha": tab["alpha"], "f": tab["f"], "gamma": gamma, "phase": np.full(n, args.phase, dtype=object)}
        for k in ("vx_des", "vy_des"):
            if k in tab:
                sched[k] = tab[k]
        if np.any(tab["f"] < 0):
            raise CliError(f"{args.commands}: row {int(np.argmax(tab['f'] < 0)) + 2}: column 'f' is negative")
    else:
        parts = []
        if args.idle_steps:
            parts.append(experiment.idle_schedule(args.idle_steps))
        if args.learn_steps:
            if args.f_values:
                parts.append(experiment.learn_schedule_multi_f(args.learn_steps, args.f_values))
            else:
                parts.append(experiment.learn_schedule(args.learn_steps, args.f, args.sweeps))
        if not parts:
            raise CliError("simulate: nothing to run (give --idle-steps, --learn-steps or --commands)")
        sched = experiment.concat(*parts)
    log = experiment.rollout(env, sched, seed=args.seed, source=args.output)
    runlog.write(args.output, log)
    print(f"wrote {args.output}: {len(log)} rows, {log.t[-1]:.2f} s")
    return 0


def cmd_train(args) -> int:
    from . import learn, runlog

    log = runlog.read(args.log)
    model = learn.fit_from_log(log, span=args.span, n_restarts_optimizer=args.restarts, random_state=args.seed)
    model.save(args.output)
    ls = ", ".join("[" + " ".join(f"{v:.3g}" for v in ax.length_scale) + "]" for ax in model.axes)
    f_desc = f"f input over [{model.f_train_hz[0]:g}, {model.f_train_hz[1]:g}] Hz" if model.f_is_input else f"f = {model.f_fixed_hz:g} Hz"
    print(f"wrote {args.output}: a0_hat = {model.a0_hat_um:.4g} µm, D_hat = ({model.drift_hat_um_s[0]:.3g}, "
          f"{model.drift_hat_um_s[1]:.3g}) µm/s, {model.axes[0].inputs.shape[0]} GP points, {f_desc}, length scales {ls}")
    return 0


def _solve_headings(model, vd: np.ndarray, f: np.ndarray, method: str, kappa: float, backend: str = "auto",
                    path: str = "exact") -> np.ndarray:
    from . import control

    if method == "baseline":
        return control.baseline_heading(model, vd)
    out = np.empty(len(vd))
    for fv in np.unique(f):
        rows = f == fv
        out[rows] = control.HeadingSolver(model, fv, kappa=kappa, backend=backend, path=path).solve(vd[rows])
    return out


def _free_f_solver(model, args):
    from . import control

    if args.method != "corrected":
        raise CliError("solve: --free-f solves the corrected problem only (the baseline's f is |v_d − D̂| / â0)")
    if args.kappa:
        raise CliError("solve: --kappa is not supported with --free-f")
    if not model.f_is_input:
        raise CliError(f"{args.model}: --free-f needs a model trained on learning rows at more than one frequency "
                       f"(this one learned at f = {model.f_fixed_hz:g} Hz only)")
    f_min = model.f_train_hz[0] if args.f_min is None else args.f_min
    f_max = model.f_train_hz[1] if args.f_max is None else args.f_max
    return control.FreeFrequencySolver(model, f_min, f_max)


def cmd_solve(args) -> int:
    from . import csvio, learn

    model = learn.MismatchModel.load(args.model)
    if (args.vd is None) == (args.batch is None):
        raise CliError("solve: give exactly one of --vd VX VY or --batch IN.csv")
    if args.batch is not None:
        if not args.output:
            raise CliError("solve: --batch needs -o OUT.csv")
        tab = csvio.read_table(args.batch, required=("vx_des", "vy_des"))
        vd = np.column_stack([tab["vx_des"], tab["vy_des"]])
        if args.free_f:
            tab["alpha"], tab["f"] = _free_f_solver(model, args).solve(vd)
            csvio.write_table(args.output, tab)
            print(f"wrote {args.output}: {len(vd)} headings and frequencies (corrected, free f)")
            return 0
        f = tab["f"] if "f" in tab else np.full(len(vd), args.f if args.f is not None else model.f_fixed_hz)
        _check_f(f, args.batch)
        tab["alpha"] = _solve_headings(model, vd, f, args.method, args.kappa, args.backend, args.path)
        csvio.write_table(args.output, tab)
        print(f"wrote {args.output}: {len(vd)} headings ({args.method})")
        return 0
    vd = np.asarray([args.vd], dtype=float)
    if not np.all(np.isfinite(vd)):
        raise CliError("solve: --vd must be finite numbers (µm/s)")
    if args.free_f:
        a, fr = _free_f_solver(model, args).solve(vd)
        alpha, f = a, fr
    else:
        f = np.asarray([args.f if args.f is not None else model.f_fixed_hz])
        _check_f(f, "--f")
        alpha = _solve_headings(model, vd, f, args.method, args.kappa, args.backend, args.path)
    v, sd = model.predict_velocity(alpha, f, return_std=True)
    print(json.dumps({
        "alpha_rad": float(alpha[0]), "f_hz": float(f[0]), "method": args.method,
        "v_pred_um_s": [float(v[0, 0]), float(v[0, 1])], "sigma_um_s": [float(sd[0, 0]), float(sd[0, 1])],
        "v_des_um_s": [float(vd[0, 0]), float(vd[0, 1])],
    }))
    return 0


def _check_f(f, where):
    bad = np.flatnonzero(~(f > 0))
    if bad.size:
        raise CliError(f"{where}: row {bad[0] + 2}: f must be a positive frequency (Hz), got {f[bad[0]]:g}")


def cmd_predict(args) -> int:
    from . import csvio, learn

    model = learn.MismatchModel.load(args.model)
    required = ("alpha", "f") if model.f_is_input else ("alpha",)
    tab = csvio.read_table(args.batch, required=required)
    f = tab["f"] if "f" in tab else np.full(len(tab["alpha"]), model.f_fixed_hz)
    v, sd = model.predict_velocity(tab["alpha"], f, return_std=True)
    tab.update(vx_pred=v[:, 0], vy_pred=v[:, 1], vx_sigma=sd[:, 0], vy_sigma=sd[:, 1])
    csvio.write_table(args.output, tab)
    print(f"wrote {args.output}: {len(f)} predictions")
    return 0


# ------------------------------------------------------------------ parser

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ubot", description="Learned tracking control for magnetic rolling microrobots.")
    p.add_argument("--version", action="version", version=f"ubot {__import__('ubot').__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    d = sub.add_parser("demo", help="the paper's in-silico experiment, with a report folder",
                       description="Idle + learning sweep on a mismatched simulated rig, GP training, then baseline "
                                   "and corrected runs over many trials; writes figures, metrics.json and report.html.")
    d.add_argument("--out", default="reports/demo", help="report folder (default: %(default)s)")
    d.add_argument("--seed", type=int, default=0, help="noise seed (default: %(default)s)")
    d.add_argument("--trials", type=int, default=100, help="trials per controller (default: %(default)s)")
    d.add_argument("--idle-steps", type=int, default=100, help="idle frames (default: %(default)s)")
    d.add_argument("--learn-steps", type=int, default=1800, help="learning frames (default: %(default)s)")
    d.add_argument("--run-steps", type=int, default=300, help="frames of the reference run (default: %(default)s)")
    d.add_argument("--f", type=float, default=10.0, help="rolling frequency, Hz (default: %(default)s)")
    d.add_argument("--reference", default="circle", choices=["circle", "scurve", "line"], help="reference trajectory")
    d.add_argument("--rig-seed", type=int, default=None, help="draw a random mismatched rig from this seed")
    d.add_argument("--kappa", type=float, default=0.0, help="uncertainty penalty κ on σ² in eq. 14 (default 0)")
    d.add_argument("--free-f", action="store_true",
                   help="future work of the paper: learn at 0.5, 0.75, 1, 1.25 × f and solve for (α, f) (C++ core)")
    d.add_argument("--twin", action="store_true",
                   help="also run the experiment through the whole chain: the firmware in simavr drives a simulated "
                        "rig filmed by a synthetic microscope, tracked, controlled by the C++ core (ubot run --twin)")
    d.add_argument("--twin-trials", type=int, default=3, help="trials per controller in the twin (default: %(default)s)")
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
    s.set_defaults(func=cmd_simulate)

    t = sub.add_parser("train", help="train the mismatch model on a run log",
                       description="D̂ from the idle rows, â0 and one GP per axis from the learn rows; writes the JSON model file.")
    t.add_argument("log", help="run log CSV")
    t.add_argument("-o", "--output", required=True, help="model JSON to write")
    t.add_argument("--span", type=int, default=1, help="velocity difference span, odd (default: %(default)s)")
    t.add_argument("--restarts", type=int, default=0, help="GP optimiser restarts (default: %(default)s)")
    t.add_argument("--seed", type=int, default=0, help="random state of the GP optimiser")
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
    so.add_argument("--backend", default="auto", choices=["auto", "core", "python"],
                    help="C++ core (auto: when built) or the pure-Python reference")
    so.add_argument("--path", default="exact", choices=["exact", "fast"], help="C++ exact GP sums or the Fourier fast path")
    so.set_defaults(func=cmd_solve)

    pr = sub.add_parser("predict", help="predicted velocities for commands",
                        description="Learned-model velocity (µm/s) and its latent σ for each row of alpha[,f].")
    pr.add_argument("model", help="model JSON")
    pr.add_argument("--batch", required=True, help="CSV with alpha[,f]")
    pr.add_argument("-o", "--output", required=True, help="output CSV (input + vx_pred,vy_pred,vx_sigma,vy_sigma)")
    pr.set_defaults(func=cmd_predict)

    for name in ("firmware_cli", "vision_cli", "loop.cli"):
        try:
            mod = __import__(f"ubot.{name}", fromlist=["add_commands"])
        except ImportError:
            continue
        mod.add_commands(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("ubot: interrupted", file=sys.stderr)
        return 130
    except _known_errors() as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"ubot: error: {msg}", file=sys.stderr)
        return ERROR_EXIT


if __name__ == "__main__":
    sys.exit(main())
