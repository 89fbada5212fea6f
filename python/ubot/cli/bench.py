"""Commands that measure: ``bench tracking`` (the controllers over many sampled rigs) and
``bench multibot`` (two bots, one field, their own goals)."""
from __future__ import annotations

from .common import UsageError, positive_int


def cmd_bench_tracking(args) -> int:
    from ..experiment import tracking

    kwargs = {"rigs": args.rigs, "seed": args.seed, "jobs": args.jobs, "feedback_gain_per_s": args.feedback_gain,
              "learn_steps": args.learn_steps, "lag_frames": args.lag_frames}
    for key in ("references", "controllers", "bots"):
        if getattr(args, key):
            kwargs[key] = tuple(getattr(args, key).split(","))
    if args.scales:
        kwargs["scales"] = tuple(float(s) for s in args.scales.split(","))
    tracking.run(out_dir=args.out, force=args.force, progress=not args.quiet, **kwargs)
    return 0


def cmd_bench_multibot(args) -> int:
    from ..experiment import multibot

    if args.learn_steps < 400:
        raise UsageError(f"--learn-steps must be >= 400, got {args.learn_steps}")
    try:
        f = tuple(float(v) for v in args.learn_f.split(","))
    except ValueError:
        raise UsageError(f"--learn-f: need a comma list of frequencies (Hz), got {args.learn_f!r}") from None
    if len(f) < 2 or min(f) <= 0:
        raise UsageError(f"--learn-f: need at least two frequencies > 0 Hz, got {args.learn_f!r}")
    if not (0 < args.stepout_scale and 0 < args.radius_scale):
        raise UsageError("--stepout-scale and --radius-scale must be > 0")
    from ..sim.multi import default_pair

    settings = multibot.BenchSettings(cases=args.cases, seed=args.seed, learn_steps=args.learn_steps, learn_f_hz=f,
                                      bots=default_pair(args.radius_scale, args.stepout_scale), rig_seed=args.rig_seed)
    multibot.run(settings, out_dir=args.out, force=args.force, progress=not args.quiet)
    return 0


def add_commands(sub) -> None:
    from ..experiment.tracking import BOTS, CONTROLLERS, REFERENCES

    b = sub.add_parser("bench", help="benchmarks: bench tracking, bench multibot", description="Benchmarks that print numbers.")
    bs = b.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    t = bs.add_parser("tracking", help="controllers over sampled rigs, references and Brownian motion",
                      description="Sampled rigs (scales 1 and 2) x references (circle, figure8, square, an obstacle "
                                  "course) x controllers (eq. 7, eq. 14, feedback, MPC) after one learning phase per "
                                  "rig, Brownian motion of a 24 um and a 2 um bot; Table-I metrics, rms path error, "
                                  "collisions, minimum clearance; printed and written as JSON.")
    t.add_argument("--rigs", type=positive_int, default=2, help="rigs per scale (default: %(default)s)")
    t.add_argument("--seed", type=int, default=0, help="seed of the rigs and the noise (default: %(default)s)")
    t.add_argument("--lag-frames", type=float, default=0.0,
                   help="command-to-motion lag of every rig, frames (the shared workbooks' rigs: ~2.8; default: %(default)s)")
    t.add_argument("-o", "--out", default=None, help="folder for tracking.json (default: print only)")
    t.add_argument("--force", action="store_true", help="replace an existing tracking.json")
    t.add_argument("--jobs", type=positive_int, default=2, help="parallel rigs (joblib; default: %(default)s)")
    t.add_argument("--feedback-gain", type=float, default=15.0, help="feedback's K, 1/s (default: %(default)s)")
    t.add_argument("--learn-steps", type=int, default=1800, help="learning frames per rig (default: %(default)s)")
    t.add_argument("--references", default="", help=f"comma list of {', '.join(REFERENCES)} (default: all)")
    t.add_argument("--controllers", default="", help=f"comma list of {', '.join(CONTROLLERS)} (default: all)")
    t.add_argument("--bots", default="", help=f"comma list of {', '.join(BOTS)} (default: all)")
    t.add_argument("--scales", default="", help="comma list of RigParams.sample scales (default: 1,2)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=cmd_bench_tracking)
    m = bs.add_parser("multibot", help="two bots under one field, each to its own goal",
                      description="Two bots on one simulated rig (30 %% larger, half the step-out frequency) learn "
                                  "their models from one sweep, then the C++ planner steers both to random goals "
                                  "within 200 um, cases in a row; success rate, time to goal beside the true plant's "
                                  "minimum time, final errors (docs/multibot.md).")
    m.add_argument("--cases", type=positive_int, default=50, help="cases (default: %(default)s)")
    m.add_argument("--seed", type=int, default=0, help="seed of the noise and the goals (default: %(default)s)")
    m.add_argument("--learn-steps", type=int, default=2400, help="learning frames (default: %(default)s)")
    m.add_argument("--learn-f", default="4,12", help="learning frequencies, Hz (default: %(default)s)")
    m.add_argument("--radius-scale", type=float, default=1.3, help="second bot's radius / first's (default: %(default)s)")
    m.add_argument("--stepout-scale", type=float, default=0.5,
                   help="second bot's step-out frequency / first's (default: %(default)s; 1: the pair is refused)")
    m.add_argument("--rig-seed", type=int, default=None, help="a random shared rig from this seed (default: the "
                                                                 "simulator's mismatched rig)")
    m.add_argument("-o", "--out", default=None, help="folder for multibot.json and multibot.png (default: print only)")
    m.add_argument("--force", action="store_true", help="replace existing outputs")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    m.set_defaults(func=cmd_bench_multibot)
