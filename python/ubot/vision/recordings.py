"""Import the Excel workbooks of the lab's MagScope / MicroRoboScope tracking software.

A workbook holds one sheet ``Magnetic Field Actions`` (one row per camera frame: the
commanded ``Alpha`` rad, ``Gamma`` rad, ``Rolling Frequency`` Hz, ...) and one sheet per
robot, ``Robot 1`` … ``Robot N`` (``Frame``, ``Times``, ``Pos X``, ``Pos Y``, ``Vel X``,
``Vel Y``, ``Stuck?``, ...).  Newer versions of that software label columns with units
(``Pos X (px)``, ``Vel X (um/s)``, ``Time(s)``) and add ``um2pixel``; both styles are read.

Conversion to a run log (see ``docs/recordings.md``):

* time: ``Times`` is the duration of each frame (s), so ``t`` is its running sum, shifted
  to start at 0.  A time column that rises at (nearly) every row and never falls is
  read as time stamps instead (the unit-labelled ``Time(s)`` may be either).
* position: ``x = Pos X / s``, ``y = -Pos Y / s`` (image y points down; the run log's
  y points up), with ``s`` px/µm.
* pixel scale ``s``: ``--um-per-px`` / ``--objective`` (``s = 0.28985 × objective``) when
  given, else the ``um2pixel`` column, else inferred from the ratio of position
  differences to the software's ``Vel`` columns (a 15-frame difference); the inferred
  value is snapped to ``0.28985 × objective`` for a standard objective when within 5 %.
* rows with a missing or non-finite position or time are dropped (a run log needs
  finite numbers and strictly increasing ``t``); the count is reported.
* phase: ``f = 0`` → ``idle``; ``f > 0`` → ``learn``; a row the software flagged
  ``Stuck? = 1`` gets phase ``stuck`` (kept as data, excluded from training) unless
  ``keep_stuck`` is set.
"""
from __future__ import annotations

import math
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io import runlog
from ..io.files import check_outputs, per_robot_path
from .calibration import PX_PER_UM_PER_X
#: objectives the inferred scale may snap to.
STANDARD_OBJECTIVES = (1, 2, 2.5, 4, 5, 10, 20, 40, 50, 60, 63, 100)
FIELD_SHEET = "Magnetic Field Actions"
#: the software's velocity columns are a difference over this many frames.
VEL_LAG_FRAMES = 15


class RecordingError(runlog.RunLogError):
    """A workbook that cannot be imported; the message names file, sheet, column and row."""


@dataclass
class ImportResult:
    """One imported robot: the run log plus what was decided on the way."""

    log: runlog.RunLog
    robot: int
    px_per_um: float
    scale_source: str  # "given", "um2pixel column", "inferred from Vel"
    px_per_um_raw: float | None = None  # the inferred value before snapping
    rows_total: int = 0
    rows_dropped: int = 0
    rows_stuck: int = 0
    notes: list = field(default_factory=list)

    @property
    def um_per_px(self) -> float:
        return 1.0 / self.px_per_um


# Column aliases: canonical name -> accepted headers (compared after normalisation).
_ALIASES = {
    "frame": ("frame",),
    "times": ("times", "time(s)", "time (s)", "time", "times(s)", "times (s)"),
    "pos_x": ("pos x", "pos x (px)", "posx"),
    "pos_y": ("pos y", "pos y (px)", "posy"),
    "vel_x": ("vel x", "vel x (um/s)", "vel x (µm/s)", "velx"),
    "vel_y": ("vel y", "vel y (um/s)", "vel y (µm/s)", "vely"),
    "stuck": ("stuck?", "stuck"),
    "um2pixel": ("um2pixel", "um2pixel (px/um)"),
    "alpha": ("alpha", "alpha (rad)"),
    "gamma": ("gamma", "gamma (rad)"),
    "freq": ("rolling frequency", "rolling frequency (hz)", "frequency", "freq"),
}


def _norm(h) -> str:
    return re.sub(r"\s+", " ", str(h).strip().lower())


def _find(df, key: str, src: str, sheet: str, required: bool = True):
    cols = {_norm(c): c for c in df.columns}
    for alias in _ALIASES[key]:
        if alias in cols:
            return cols[alias]
    if required:
        raise RecordingError(
            f"{src}: sheet '{sheet}': missing column '{_ALIASES[key][0].title() if key != 'freq' else 'Rolling Frequency'}'"
            f" (accepted: {', '.join(repr(a) for a in _ALIASES[key])})"
        )
    return None


def _numeric(df, col, src: str, sheet: str) -> np.ndarray:
    """Column as floats; text that is not a number raises naming the first bad row."""
    import pandas as pd

    raw = df[col]
    vals = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(np.isnan(vals) & raw.notna().to_numpy())
    if bad.size:
        # Excel row = header row 1 + 1-based data index.
        raise RecordingError(
            f"{src}: sheet '{sheet}': row {bad[0] + 2}: column '{col}' is not a number ({raw.iloc[bad[0]]!r})"
        )
    return vals


def robot_sheets(sheet_names) -> dict[int, str]:
    """Map robot number -> sheet name for sheets called ``Robot N``."""
    out = {}
    for s in sheet_names:
        m = re.fullmatch(r"\s*robot\s*(\d+)\s*", str(s), flags=re.I)
        if m:
            out[int(m.group(1))] = s
    return dict(sorted(out.items()))


def read_workbook(path) -> dict:
    """All sheets of a workbook as pandas DataFrames; a corrupt file raises RecordingError."""
    import pandas as pd

    path = Path(path)
    src = str(path)
    if not path.exists():
        raise RecordingError(f"{src}: no such file")
    if path.is_dir():
        raise RecordingError(f"{src}: is a folder, expected an .xlsx workbook")
    try:
        sheets = pd.read_excel(path, sheet_name=None, engine="openpyxl")
    except (zipfile.BadZipFile, KeyError, OSError, ValueError, TypeError) as e:
        raise RecordingError(f"{src}: not a readable .xlsx workbook ({type(e).__name__}: {e})") from None
    except Exception as e:  # openpyxl raises assorted errors on damaged XML
        raise RecordingError(f"{src}: not a readable .xlsx workbook ({type(e).__name__}: {e})") from None
    return sheets


def infer_px_per_um(t, pos_x, pos_y, vel_x, vel_y, lag: int = VEL_LAG_FRAMES) -> float:
    """Pixel scale (px/µm) from the software's velocities: |Δpos_px/Δt| / |Vel| over ``lag`` frames.

    Uses the median ratio over rows moving faster than the median speed (and > 1 µm/s),
    where tracking noise matters least.  Returns NaN when too few rows move.
    """
    t, pos_x, pos_y, vel_x, vel_y = map(np.asarray, (t, pos_x, pos_y, vel_x, vel_y))
    if len(t) <= lag + 5:
        return math.nan
    dt = t[lag:] - t[:-lag]
    sp_px = np.hypot(pos_x[lag:] - pos_x[:-lag], pos_y[lag:] - pos_y[:-lag]) / np.where(dt > 0, dt, np.nan)
    vm = np.hypot(vel_x[lag:], vel_y[lag:])
    ok = np.isfinite(sp_px) & np.isfinite(vm) & (vm > 1.0)
    if ok.sum() < 10:
        return math.nan
    ok &= vm >= np.median(vm[ok])
    return float(np.median(sp_px[ok] / vm[ok]))


def snap_scale(px_per_um: float, tol: float = 0.05) -> tuple[float, float | None]:
    """Snap to ``0.28985 × objective`` for the nearest standard objective within ``tol``.

    Returns (scale, objective or None).
    """
    if not math.isfinite(px_per_um):
        return px_per_um, None
    best = min(STANDARD_OBJECTIVES, key=lambda k: abs(math.log(px_per_um / (PX_PER_UM_PER_X * k))))
    nominal = PX_PER_UM_PER_X * best
    if abs(px_per_um / nominal - 1.0) <= tol:
        return nominal, best
    return px_per_um, None


def _times_to_t(times: np.ndarray) -> tuple[np.ndarray, str]:
    """Per-frame durations -> time stamps; a column that already is a time stamp is kept."""
    fin = times[np.isfinite(times)]
    # Durations jitter up and down; time stamps rise at (nearly) every row.  Constant
    # durations (exact frame rate) never rise, so they stay durations.
    if fin.size > 2 and np.all(np.diff(fin) >= 0) and np.mean(np.diff(fin) > 0) > 0.9:
        return times - fin[0], "time stamps"
    d = np.where(np.isfinite(times), times, 0.0)
    t = np.cumsum(d)
    return t - t[0], "frame durations"


def import_robot(
    path,
    robot: int = 1,
    *,
    objective: float | None = None,
    um_per_px: float | None = None,
    keep_stuck: bool = False,
    sheets: dict | None = None,
) -> ImportResult:
    """Import one robot of a workbook as a run log (µm, s, rad, Hz; y up).

    ``objective`` (e.g. 4 or 10) or ``um_per_px`` fix the pixel scale; otherwise it comes
    from a ``um2pixel`` column or is inferred from the ``Vel`` columns.
    """
    src = str(path)
    if sheets is None:
        sheets = read_workbook(path)
    robots = robot_sheets(sheets)
    if FIELD_SHEET not in sheets:
        raise RecordingError(f"{src}: missing sheet '{FIELD_SHEET}' (sheets: {', '.join(map(str, sheets))})")
    if robot not in robots:
        have = ", ".join(f"'{s}'" for s in robots.values()) or "none"
        raise RecordingError(f"{src}: missing sheet 'Robot {robot}' (robot sheets: {have})")
    rsheet = robots[robot]
    rdf, fdf = sheets[rsheet], sheets[FIELD_SHEET]
    if len(rdf) == 0:
        raise RecordingError(f"{src}: sheet '{rsheet}': no data rows")

    # Field commands, joined to robot rows by frame number when both have one.
    alpha = _numeric(fdf, _find(fdf, "alpha", src, FIELD_SHEET), src, FIELD_SHEET)
    gamma = _numeric(fdf, _find(fdf, "gamma", src, FIELD_SHEET), src, FIELD_SHEET)
    freq = _numeric(fdf, _find(fdf, "freq", src, FIELD_SHEET), src, FIELD_SHEET)
    times = _numeric(rdf, _find(rdf, "times", src, rsheet), src, rsheet)
    px = _numeric(rdf, _find(rdf, "pos_x", src, rsheet), src, rsheet)
    py = _numeric(rdf, _find(rdf, "pos_y", src, rsheet), src, rsheet)
    vcol_x, vcol_y = _find(rdf, "vel_x", src, rsheet, False), _find(rdf, "vel_y", src, rsheet, False)
    scol = _find(rdf, "stuck", src, rsheet, False)
    stuck = _numeric(rdf, scol, src, rsheet) if scol is not None else np.zeros(len(rdf))
    fcol_r, fcol_f = _find(rdf, "frame", src, rsheet, False), _find(fdf, "frame", src, FIELD_SHEET, False)
    n = len(rdf)
    if fcol_r is not None and fcol_f is not None:
        fr = _numeric(rdf, fcol_r, src, rsheet)
        ff = _numeric(fdf, fcol_f, src, FIELD_SHEET)
        order = {int(v): i for i, v in enumerate(ff) if np.isfinite(v)}
        idx = np.array([order.get(int(v), -1) if np.isfinite(v) else -1 for v in fr])
        if np.any(idx < 0):
            i = int(np.flatnonzero(idx < 0)[0])
            raise RecordingError(
                f"{src}: sheet '{rsheet}': row {i + 2}: frame {fr[i]:g} has no row in sheet '{FIELD_SHEET}'"
            )
        frame = fr
    else:
        if len(fdf) != n:
            raise RecordingError(
                f"{src}: sheets '{rsheet}' ({n} rows) and '{FIELD_SHEET}' ({len(fdf)} rows) differ and have no 'Frame' column"
            )
        idx = np.arange(n)
        frame = np.arange(n, dtype=float)
    alpha, gamma, freq = alpha[idx], gamma[idx], freq[idx]

    t, time_kind = _times_to_t(times)
    notes = [f"time from '{_find(rdf, 'times', src, rsheet)}' read as {time_kind}"]

    # Pixel scale.
    raw = None
    if um_per_px is not None:
        if not (um_per_px > 0 and math.isfinite(um_per_px)):
            raise RecordingError(f"{src}: pixel scale {um_per_px!r} µm/px must be a positive number")
        s, how = 1.0 / um_per_px, "given"
    elif objective is not None:
        if not (objective > 0 and math.isfinite(objective)):
            raise RecordingError(f"{src}: objective {objective!r} must be a positive number")
        s, how = PX_PER_UM_PER_X * objective, "given"
    else:
        ucol = _find(rdf, "um2pixel", src, rsheet, False)
        u = _numeric(rdf, ucol, src, rsheet) if ucol is not None else np.array([])
        u = u[np.isfinite(u) & (u > 0)]
        if u.size:
            s, how = float(np.median(u)), "um2pixel column"
        else:
            if vcol_x is None or vcol_y is None:
                raise RecordingError(
                    f"{src}: sheet '{rsheet}': no 'Vel X'/'Vel Y' or 'um2pixel' column to infer the pixel scale; pass --objective or --um-per-px"
                )
            vx = _numeric(rdf, vcol_x, src, rsheet)
            vy = _numeric(rdf, vcol_y, src, rsheet)
            ok = np.isfinite(px) & np.isfinite(py) & np.isfinite(times)
            raw = infer_px_per_um(t[ok], px[ok], py[ok], vx[ok], vy[ok])
            if not math.isfinite(raw) or raw <= 0:
                raise RecordingError(
                    f"{src}: sheet '{rsheet}': cannot infer the pixel scale from the 'Vel' columns (robot barely moves); pass --objective or --um-per-px"
                )
            s, obj = snap_scale(raw)
            how = "inferred from Vel" + (f" (snapped to {obj:g}x objective)" if obj else "")

    keep = np.isfinite(px) & np.isfinite(py) & np.isfinite(times)
    keep &= np.isfinite(alpha) & np.isfinite(gamma) & np.isfinite(freq)
    negative_f = keep & (freq < 0)  # a run log takes f >= 0; a reversed field is another command
    keep &= ~negative_f
    # Strictly increasing time: drop zero-duration (duplicate) frames after the first.
    tk = t[keep]
    dup = np.zeros(tk.size, dtype=bool)
    if tk.size > 1:
        last = tk[0]
        for i in range(1, tk.size):
            if tk[i] <= last:
                dup[i] = True
            else:
                last = tk[i]
    ki = np.flatnonzero(keep)
    keep[ki[dup]] = False
    if not keep.any():
        if negative_f.any():
            i = int(np.flatnonzero(negative_f)[0])
            raise RecordingError(f"{src}: sheet '{FIELD_SHEET}': row {idx[i] + 2}: 'Rolling Frequency' is negative "
                                 f"({freq[i]:g} Hz), as in every row with a position: run logs take f >= 0 Hz")
        raise RecordingError(f"{src}: sheet '{rsheet}': no row has a finite position and time")
    if negative_f.any():
        notes.append(f"{int(negative_f.sum())} rows with a negative 'Rolling Frequency' dropped (run logs take f >= 0)")

    is_stuck = (np.nan_to_num(stuck) != 0) & keep
    phase = np.where(freq > 0, "learn", "idle").astype(object)
    if not keep_stuck:
        phase[is_stuck] = "stuck"
    log = runlog.from_columns(
        source=f"{src}:{rsheet}",
        t=t[keep],
        x=px[keep] / s,
        y=-py[keep] / s,
        alpha=alpha[keep],
        f=freq[keep],
        gamma=gamma[keep],
        phase=phase[keep],
        frame=frame[keep],
        stuck=is_stuck[keep].astype(float),
    )
    return ImportResult(
        log=log,
        robot=robot,
        px_per_um=s,
        scale_source=how,
        px_per_um_raw=raw,
        rows_total=n,
        rows_dropped=int(n - keep.sum()),
        rows_stuck=int(is_stuck.sum()),
        notes=notes,
    )


def import_workbook(path, **kw) -> list[ImportResult]:
    """Import every ``Robot N`` sheet of a workbook (same keywords as ``import_robot``)."""
    sheets = read_workbook(path)
    robots = robot_sheets(sheets)
    if not robots:
        raise RecordingError(f"{path}: no sheet named 'Robot N'")
    return [import_robot(path, r, sheets=sheets, **kw) for r in robots]


def import_to_logs(path, output, robot: int | None = 1, objective: float | None = None,
                   um_per_px: float | None = None, keep_stuck: bool = False, force: bool = False,
                   say=lambda msg: None) -> list:
    """Import robot ``robot`` (None: every robot) of a workbook to run log file(s) (``ubot import-xlsx``).

    ``output`` may hold ``{robot}``; with several robots and no ``{robot}`` the files are
    ``<stem>_robot<N>.csv``.  Returns the ``ImportResult`` list.
    """
    if robot is None:
        results = import_workbook(path, objective=objective, um_per_px=um_per_px, keep_stuck=keep_stuck)
    else:
        results = [import_robot(path, int(robot), objective=objective, um_per_px=um_per_px, keep_stuck=keep_stuck)]
    outs = [per_robot_path(str(output), r.robot, len(results) > 1) for r in results]
    check_outputs(outs, force)
    for r, out in zip(results, outs):
        runlog.write(out, r.log, overwrite=force)
        raw = f" (raw {r.px_per_um_raw:.4f})" if r.px_per_um_raw is not None else ""
        n_idle = int(np.sum(r.log.phase == "idle"))
        n_learn = int(np.sum(r.log.phase == "learn"))
        say(f"robot {r.robot}: {len(r.log)} rows -> {out}; pixel scale {r.px_per_um:.4f} px/um = "
            f"{r.um_per_px:.4f} um/px, {r.scale_source}{raw}; {n_idle} idle, {n_learn} learn, "
            f"{r.rows_stuck} stuck rows, {r.rows_dropped} dropped (no finite position/time)")
    return results


def load_logs(path, robot: int | None = None, objective: float | None = None,
              um_per_px: float | None = None) -> list:
    """``(name, RunLog)`` pairs from a run log CSV, or from an ``.xlsx`` workbook (robot
    ``robot``, or every robot), imported on the fly."""
    path = Path(path)
    if path.suffix.lower() not in (".xlsx", ".xlsm"):
        return [(path.name, runlog.read(path))]
    if robot is None:
        res = import_workbook(path, objective=objective, um_per_px=um_per_px)
    else:
        res = [import_robot(path, int(robot), objective=objective, um_per_px=um_per_px)]
    return [(f"{path.name} robot {r.robot} ({r.px_per_um:.4f} px/um, {r.scale_source})", r.log) for r in res]
