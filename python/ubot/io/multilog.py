"""Multi-bot run logs: one CSV for several bots under one field.

Bot 0 is in the usual ``x, y`` columns; bot k ≥ 1 in ``x_robot<k>, y_robot<k>`` (µm, the
same frame), numbered 1, 2, … as the tracker numbers its identities.  Every other column
(time, the command, the phase) is shared: all bots feel the same field.  A reader that
knows one bot sees bot 0; ``split`` gives one ordinary run log per bot (what ``ubot
train`` trains one model each on), ``combine`` makes one from per-bot logs.
"""
from __future__ import annotations

import re

from . import runlog

_ROBOT = re.compile(r"^x_robot(\d+)$")


def robot_ids(log: runlog.RunLog) -> list:
    """The bot ids in the log: [0] for a single-bot log, [0, 1, …] for a multi-bot one."""
    ids = sorted(int(m.group(1)) for m in map(_ROBOT.match, log.extra) if m)
    if ids != list(range(1, len(ids) + 1)):
        raise runlog.RunLogError(f"{log.source}: robot columns x_robot{ids} are not numbered 1..{len(ids)}")
    for k in ids:
        if f"y_robot{k}" not in log.extra:
            raise runlog.RunLogError(f"{log.source}: column 'x_robot{k}' has no 'y_robot{k}' beside it")
    return [0] + ids


def split(log: runlog.RunLog) -> list:
    """One run log per bot (bot 0 first); a single-bot log gives [log]."""
    ids = robot_ids(log)
    if len(ids) == 1:
        return [log]
    shared = {k: v for k, v in log.extra.items() if not re.match(r"^[xy]_(true_)?robot\d+$", k)
              and k not in ("x_true", "y_true")}
    out = []
    for k in ids:
        cols = {c: getattr(log, c) for c in runlog.REQUIRED_COLUMNS}
        cols.update(shared)
        sx = "" if k == 0 else f"_robot{k}"
        cols.update(x=log.extra.get(f"x{sx}", log.x) if k else log.x, y=log.extra.get(f"y{sx}", log.y) if k else log.y)
        for a in ("x", "y"):
            truth = log.extra.get(f"{a}_true" if k == 0 else f"{a}_true_robot{k}")
            if truth is not None:
                cols[f"{a}_true"] = truth
        out.append(runlog.from_columns(source=f"{log.source} (robot {k})" if k else log.source, **cols))
    return out


def combine(logs: list, source: str | None = None) -> runlog.RunLog:
    """One multi-bot log from per-bot logs that share their time and command columns."""
    base = logs[0]
    for k, lg in enumerate(logs[1:], 1):
        if len(lg) != len(base) or (lg.t != base.t).any():
            raise runlog.RunLogError(f"{lg.source}: robot {k}'s rows are not at the times of robot 0's")
    extra = dict(base.extra)
    for k, lg in enumerate(logs[1:], 1):
        extra[f"x_robot{k}"], extra[f"y_robot{k}"] = lg.x, lg.y
        if "x_true" in lg.extra:
            extra[f"x_true_robot{k}"], extra[f"y_true_robot{k}"] = lg.extra["x_true"], lg.extra["y_true"]
    return runlog.from_columns(source=source or base.source, **{k: getattr(base, k) for k in runlog.REQUIRED_COLUMNS},
                               **extra)
