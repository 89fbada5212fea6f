"""The ``ubot`` command line: argparse only; every command's work is a library call.

Each command module registers its sub-commands with ``add_commands(subparsers)``; every
module is registered here by name (a broken one fails loudly).  One error policy for all:

* exit 0: done;
* exit 2: the command could not run with what it was given (bad flags, files, settings,
  a port or emulator that is not there): one line ``ubot CMD: error: …`` on stderr;
* exit 1: it ran and failed part way (a run that lost its link or its bot);
* exit 130: interrupted (Ctrl-C, SIGTERM).
"""
from __future__ import annotations

import sys

from . import bench, core, firmware, run, vision
from .common import EXIT_INTERRUPTED, CommandFailed, OneLineParser, UsageError, known_usage_errors

__all__ = ["build_parser", "main"]

COMMAND_MODULES = (core, vision, firmware, run, bench)


def build_parser() -> OneLineParser:
    from .. import __version__

    p = OneLineParser(prog="ubot", description="Learned tracking control for magnetic rolling microrobots.")
    p.add_argument("--version", action="version", version=f"ubot {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for module in COMMAND_MODULES:
        module.add_commands(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    name = " ".join(["ubot", args.command] + [getattr(args, a) for a in ("firmware_command", "bench_command") if getattr(args, a, None)])
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except CommandFailed as e:
        print(f"{name}: error: {_one_line(e)}", file=sys.stderr)
        return e.exit_code
    except (UsageError,) + known_usage_errors() as e:
        print(f"{name}: error: {_one_line(e)}", file=sys.stderr)
        return UsageError.exit_code


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


if __name__ == "__main__":
    sys.exit(main())
