"""What every command module shares: the one-line parser, the error classes, argument types."""
from __future__ import annotations

import argparse
import math

EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class UsageError(ValueError):
    """The command cannot run with what it was given (exit 2)."""

    exit_code = EXIT_USAGE


class CommandFailed(RuntimeError):
    """The command ran and failed part way (exit 1 unless ``exit_code`` says otherwise)."""

    def __init__(self, message: str, exit_code: int = EXIT_FAILED):
        super().__init__(message)
        self.exit_code = exit_code


def known_usage_errors() -> tuple:
    """Errors that mean bad input, reported in one line with exit 2 (not a traceback).

    The library's input errors are ``ValueError``s that name file, row and problem
    (run logs, tables, models, training data, settings, videos, workbooks); ``OSError``
    is a file or device that cannot be opened.
    """
    return (ValueError, OSError)


class OneLineParser(argparse.ArgumentParser):
    """Bad arguments: one line on stderr and exit status 2 (no usage dump)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def positive_float(s: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number: {s!r}")
    return v


def positive_int(s: str) -> int:
    """argparse type: a whole number ≥ 1."""
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more: {s!r}")
    return v


def say(msg: str) -> None:
    print(msg, flush=True)
