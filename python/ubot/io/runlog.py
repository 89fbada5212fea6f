"""Run logs: the CSV interchange between simulator, tracker, rig runs and training.

One CSV per run. Required header columns, in any order::

    t,x,y,alpha,f,gamma,phase

optional: ``vx_des,vy_des`` (and any other numeric column, kept as is).
Units: ``t`` s (strictly increasing), ``x,y`` µm (right-handed frame, y up),
``alpha,gamma`` rad, ``f`` Hz, ``vx_des,vy_des`` µm/s.  The command in a row is in force
from that row's time until the next row's.  ``phase`` is one word: ``idle``, ``learn``,
``baseline``, ``corrected``, ``run`` or any other; training reads only ``idle`` and
``learn`` rows.  See ``docs/runlog.md``.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import atomic_write_text
from .limits import check_limits
from .table import format_rows, read_table

REQUIRED_COLUMNS = ("t", "x", "y", "alpha", "f", "gamma", "phase")
OPTIONAL_COLUMNS = ("vx_des", "vy_des")
TRAINING_PHASES = ("idle", "learn")
_PHASE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


class RunLogError(ValueError):
    """A run log that cannot be read; the message names the file, the row and the problem."""


@dataclass
class RunLog:
    """A run log in memory: one numpy array per numeric column, ``phase`` as strings.

    Attributes hold units of the file: ``t`` s, ``x``/``y`` µm, ``alpha``/``gamma`` rad,
    ``f`` Hz.  ``extra`` holds any further numeric columns (e.g. ``vx_des`` µm/s).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    alpha: np.ndarray
    f: np.ndarray
    gamma: np.ndarray
    phase: np.ndarray
    extra: dict = field(default_factory=dict)
    source: str = "<memory>"

    def __len__(self) -> int:
        return len(self.t)

    @property
    def positions_um(self) -> np.ndarray:
        """(N, 2) positions, µm."""
        return np.column_stack([self.x, self.y])

    def select(self, mask: np.ndarray) -> "RunLog":
        """The rows where ``mask`` is true, as a new log."""
        mask = np.asarray(mask, dtype=bool)
        return RunLog(
            **{k: getattr(self, k)[mask] for k in REQUIRED_COLUMNS},
            extra={k: v[mask] for k, v in self.extra.items()},
            source=self.source,
        )

    def phase_mask(self, *phases: str) -> np.ndarray:
        return np.isin(self.phase, list(phases))

    def columns(self) -> dict:
        cols = {k: getattr(self, k) for k in REQUIRED_COLUMNS}
        cols.update(self.extra)
        return cols


def from_columns(source: str = "<memory>", **cols) -> RunLog:
    """Build a log from arrays (``phase`` may be a single string for all rows)."""
    n = len(cols["t"])
    phase = cols.get("phase", "run")
    if isinstance(phase, str):
        phase = np.full(n, phase, dtype=object)
    base = {k: np.asarray(cols[k], dtype=float) for k in REQUIRED_COLUMNS if k != "phase"}
    extra = {k: np.asarray(v, dtype=float) for k, v in cols.items() if k not in REQUIRED_COLUMNS}
    log = RunLog(**base, phase=np.asarray(phase, dtype=object), extra=extra, source=source)
    validate(log)
    return log


def validate(log: RunLog) -> None:
    """Raise RunLogError naming the first bad row (1-based data row, header is row 1)."""
    n = len(log.t)
    for k in REQUIRED_COLUMNS:
        if len(getattr(log, k)) != n:
            raise RunLogError(f"{log.source}: column '{k}' has {len(getattr(log, k))} rows, expected {n}")
    for k in ("t", "x", "y", "alpha", "f", "gamma", *log.extra):
        col = getattr(log, k) if k in REQUIRED_COLUMNS else log.extra[k]
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise RunLogError(f"{log.source}: row {bad[0] + 2}: column '{k}' is not a finite number")
    if n > 1:
        dt = np.diff(log.t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            i = bad[0] + 1
            raise RunLogError(
                f"{log.source}: row {i + 2}: time {log.t[i]:g} s does not increase (previous row {log.t[i - 1]:g} s)"
            )
    bad = np.flatnonzero(log.f < 0)
    if bad.size:
        raise RunLogError(f"{log.source}: row {bad[0] + 2}: column 'f' is negative ({log.f[bad[0]]:g} Hz)")
    check_limits({k: getattr(log, k) for k in REQUIRED_COLUMNS if k != "phase"} | log.extra, log.source, RunLogError)
    for i, p in enumerate(log.phase):
        if not isinstance(p, str) or not _PHASE_RE.match(p):
            raise RunLogError(f"{log.source}: row {i + 2}: phase {p!r} is not one word")


def read(path: str | os.PathLike) -> RunLog:
    """Read and validate a run log; every problem raises RunLogError naming file and row."""
    src = str(path)
    cols = read_table(path, required=REQUIRED_COLUMNS, text_columns=("phase",), error=RunLogError,
                      expected="header")
    log = RunLog(
        **{k: cols[k] for k in REQUIRED_COLUMNS},
        extra={h: v for h, v in cols.items() if h not in REQUIRED_COLUMNS},
        source=src,
    )
    validate(log)
    return log


def write(path: str | os.PathLike, log: RunLog, overwrite: bool = True) -> None:
    """Write atomically (a temporary file in the same folder, fsync, then rename);
    ``overwrite=False`` refuses an existing file."""
    validate(log)
    cols = log.columns()
    names = list(REQUIRED_COLUMNS) + [k for k in OPTIONAL_COLUMNS if k in cols]
    names += [k for k in cols if k not in names]
    atomic_write_text(path, format_rows(names, cols), overwrite)


class RunLogAppender:
    """Append rows to a run log as they happen, so a crash loses at most ~1 s of them.

    Each row is written and flushed to the OS at once; ``fsync`` runs at least every
    ``fsync_interval_s`` (and on close), so a power cut loses at most that much.  The file
    is readable by ``read`` at every moment: the header is written and synced first, and a
    row is one ``write`` of one line.  Columns: ``REQUIRED_COLUMNS`` plus ``extra``.
    """

    def __init__(self, path, extra=(), fsync_interval_s: float = 1.0):
        import time as _time

        self._time = _time
        self.path = Path(path)
        self.columns = list(REQUIRED_COLUMNS) + [c for c in extra if c not in REQUIRED_COLUMNS]
        self.fsync_interval_s = float(fsync_interval_s)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "x", newline="")  # never overwrite a recording
        self._fh.write(",".join(self.columns) + "\n")
        self._sync()
        self._last_t = -math.inf
        self.rows = 0

    def _sync(self):
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._last_sync = self._time.monotonic()

    def append(self, **row) -> None:
        """One row: every required column, numbers finite, t increasing, phase one word."""
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise RunLogError(f"{self.path}: row {self.rows + 2}: missing column(s) {', '.join(missing)}")
        cells = []
        for c in self.columns:
            v = row[c]
            if c == "phase":
                if not isinstance(v, str) or not _PHASE_RE.match(v):
                    raise RunLogError(f"{self.path}: row {self.rows + 2}: phase {v!r} is not one word")
                cells.append(v)
                continue
            v = float(v)
            if not math.isfinite(v):
                raise RunLogError(f"{self.path}: row {self.rows + 2}: column '{c}' is not a finite number")
            cells.append(repr(v))
        if not float(row["t"]) > self._last_t:
            raise RunLogError(f"{self.path}: row {self.rows + 2}: time {row['t']} s does not increase")
        self._last_t = float(row["t"])
        self._fh.write(",".join(cells) + "\n")
        self._fh.flush()
        self.rows += 1
        if self._time.monotonic() - self._last_sync >= self.fsync_interval_s:
            self._sync()

    def close(self) -> None:
        if not self._fh.closed:
            self._sync()
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
