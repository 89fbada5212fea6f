"""``ubot run MODE [--config FILE] [--twin] [flags]``: every key of ``loop.config.KEYS`` is
also a flag (``--learn-steps 600``, ``--twin``/``--no-twin``); flags beat the file."""
from __future__ import annotations

import argparse
import sys
from ..loop.config import KEYS, MODES
from ..loop.dashboard import DEFAULT_ADDRESS
from .common import EXIT_INTERRUPTED, CommandFailed


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _metavar(name: str) -> str:
    for suffix, unit in (("_per_s", "1/S"), ("_um", "UM"), ("_hz", "HZ"), ("_ms", "MS"), ("_s", "S"), ("_rad", "RAD")):
        if name.endswith(suffix):
            return unit
    return name.split("_")[-1].upper()


def add_commands(sub) -> None:
    r = sub.add_parser(
        "run", help="the control loop on the rig or its digital twin (experiment or path following)",
        description="Frame source -> tracker -> controller (C++ core) -> link -> firmware, one row per frame in "
                    "run_log.csv. On the rig give --port and --camera; --twin runs the emulated firmware on a "
                    "simulated rig filmed by a synthetic microscope. Settings: --config FILE (TOML or JSON) and "
                    "flags; the resolved ones are written to config.json beside the log (docs/run.md).")
    r.add_argument("mode", choices=MODES, help="experiment: the paper's protocol; follow: trace --path; goals: "
                                               "several bots to their own goals (--bots, --goals)")
    r.add_argument("--config", help="settings file (.toml or .json)")
    for key in KEYS.values():
        if key.name in ("mode", "out_dir"):
            continue
        default = key.default
        text = f"{key.help} (default: {default!r})".replace("%", "%%")
        if key.name == "dashboard":
            r.add_argument("--dashboard", dest="dashboard", nargs="?", const=DEFAULT_ADDRESS, default=argparse.SUPPRESS,
                           metavar="[HOST:]PORT", help=text)
        elif key.name == "online_tau_s":
            r.add_argument("--online", dest="online_tau_s", nargs="?", const=0.0, type=float, default=argparse.SUPPRESS,
                           metavar="TAU_S", help=text)
        elif isinstance(default, bool):
            r.add_argument(_flag(key.name), dest=key.name, action=argparse.BooleanOptionalAction,
                           default=argparse.SUPPRESS, help=text)
        else:
            r.add_argument(_flag(key.name), dest=key.name, type=type(default), default=argparse.SUPPRESS,
                           metavar=_metavar(key.name), help=text)
    r.add_argument("--out", dest="out_dir", default=argparse.SUPPRESS, help="output folder (default: runs/MODE-DATE-TIME)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)


def cmd_run(args) -> int:
    from ..loop.config import resolve
    from ..loop.run import Interrupted, RunError, Stopped, format_summary, run

    overrides = {k: v for k, v in vars(args).items() if k not in ("func", "command", "config", "quiet")}
    if args.quiet:
        overrides["progress"] = False
    cfg = resolve(args.config, overrides)  # a ConfigError is a usage error: one line, exit 2
    try:
        report = run(cfg, say=lambda m: print(m, file=sys.stderr))
    except Stopped as exc:
        print("ubot run: stopped from the dashboard; " + ("coils off" if exc.coils_off.get("by") else
                                                          "could not turn the coils off: the firmware's command "
                                                          "watchdog does"), file=sys.stderr)
        return EXIT_INTERRUPTED
    except Interrupted as exc:
        how = exc.coils_off.get("by")
        print("ubot run: interrupted; " + ("coils off" if how else "could not turn the coils off: the firmware's "
                                           "command watchdog does"), file=sys.stderr)
        return EXIT_INTERRUPTED
    except RunError as exc:
        from ..policies.multibot import NotSeparable

        # the learned models show the bots cannot be separated: a refusal, not a failure
        raise CommandFailed(str(exc), exit_code=2 if isinstance(exc.__cause__, NotSeparable) else 1) from None
    print(format_summary(report))
    return 0


__all__ = ["add_commands", "cmd_run"]
