"""Run logs back out: to the lab's workbook layout (what ``ubot import-xlsx`` reads) and to
Parquet (a columnar file for pandas, Polars, Arrow, DuckDB, ...).

The workbook has the MagScope / MicroRoboScope sheets ``Magnetic Field Actions`` and
``Robot 1`` with their column names (docs/recordings.md):

* ``Times`` is each frame's duration, ``Pos X``/``Pos Y`` image pixels (y down, shifted so
  the path lies in the image: the smallest coordinate at ``margin_px``), ``Vel X``/``Vel Y``
  the lab software's 15-frame difference in µm/s of image coordinates;
* ``Bx, By, Bz``: eq. 1's field at the frame's time (unit amplitude; 0 with the field
  off), ``Psi`` the attitude, ``Stuck?`` from a ``stuck`` column or phase;
* what ubot does not measure (area, crop, sensors) is left empty.

Importing the exported workbook at the same scale gives the log back (positions up to the
shift, to ~1e-12 µm).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..io import runlog
from ..io.files import check_outputs, publish, temp_beside
from .calibration import PX_PER_UM_PER_X
from .recordings import FIELD_SHEET, VEL_LAG_FRAMES

UNITS = {"t": "s", "x": "um", "y": "um", "alpha": "rad", "f": "Hz", "gamma": "rad", "vx_des": "um/s",
         "vy_des": "um/s", "x_true": "um", "y_true": "um", "x_ref": "um", "y_ref": "um", "latency_ms": "ms"}


class ExportError(ValueError):
    """A log that cannot be exported as asked; the message names it and why."""


def _field_eq1(alpha, gamma, f, t):
    c, s = np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)
    b = np.stack([np.cos(gamma) * np.cos(alpha) * c + np.sin(alpha) * s,
                  -np.cos(gamma) * np.sin(alpha) * c + np.cos(alpha) * s, np.sin(gamma) * c], axis=1)
    return np.where((f > 0)[:, None], b, 0.0)


def workbook_sheets(log: runlog.RunLog, px_per_um: float, margin_px: float = 50.0) -> dict:
    """The two sheets as pandas DataFrames."""
    import pandas as pd

    n = len(log)
    t = log.t - log.t[0]
    dt = np.diff(t)
    times = np.concatenate([[dt[0] if n > 1 else 1 / 30], dt])  # import-xlsx sums them from the second
    px = log.x * px_per_um
    py = -log.y * px_per_um  # image y points down
    px, py = px - px.min() + margin_px, py - py.min() + margin_px
    lag = VEL_LAG_FRAMES
    vel = np.full((n, 2), np.nan)
    if n > lag:
        d = np.column_stack([px[lag:] - px[:-lag], py[lag:] - py[:-lag]]) / px_per_um
        vel[lag:] = d / (t[lag:] - t[:-lag])[:, None]
    frame = log.extra.get("frame", np.arange(n, dtype=float)).astype(int)
    stuck = log.extra.get("stuck", (log.phase == "stuck").astype(float))
    b = _field_eq1(log.alpha, log.gamma, log.f, t)
    empty = np.full(n, np.nan)
    field = pd.DataFrame({"Frame": frame, "Bx": b[:, 0], "By": b[:, 1], "Bz": b[:, 2], "Alpha": log.alpha,
                          "Gamma": log.gamma, "Rolling Frequency": log.f, "Psi": log.gamma, "Gradient?": 0,
                          "Acoustic Frequency": 0, "Sensor Bx": empty, "Sensor By": empty, "Sensor Bz": empty})
    robot = pd.DataFrame({"Frame": frame, "Times": times, "Pos X": px, "Pos Y": py, "Vel X": vel[:, 0],
                          "Vel Y": vel[:, 1], "Vel Mag": np.hypot(vel[:, 0], vel[:, 1]),
                          "Blur": log.extra.get("blur_px", empty), "Area": empty, "Avg Area": empty,
                          "Cropped X": empty, "Cropped Y": empty, "Cropped W": empty, "Cropped H": empty,
                          "Stuck?": (np.asarray(stuck) != 0).astype(int), "Path X": empty, "Path Y": empty})
    return {FIELD_SHEET: field, "Robot 1": robot}


def export_log(log_path, output, objective: float | None = None, um_per_px: float | None = None,
               force: bool = False, say=lambda msg: None) -> Path:
    """Write ``log_path`` as ``output``: a workbook (``.xlsx``, the lab's layout; the pixel
    scale from ``objective`` or ``um_per_px``) or ``.parquet``. Never replaces a file
    unless ``force``."""
    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in (".xlsx", ".parquet"):
        raise ExportError(f"{output}: export writes .xlsx (the lab's workbook) or .parquet, not '{output.suffix}'")
    check_outputs([output], force)
    log = runlog.read(log_path)
    fd, tmp = temp_beside(output, keep_suffix=True)
    os.close(fd)
    try:
        if suffix == ".xlsx":
            if (objective is None) == (um_per_px is None):
                raise ExportError(f"{output}: a workbook holds pixels: give --objective or --um-per-px")
            s = PX_PER_UM_PER_X * objective if objective is not None else 1.0 / um_per_px
            if not (s > 0 and math.isfinite(s)):
                raise ExportError(f"{output}: the pixel scale must be positive")
            import pandas as pd

            with pd.ExcelWriter(tmp, engine="openpyxl") as xw:
                for name, df in workbook_sheets(log, s).items():
                    df.to_excel(xw, sheet_name=name, index=False)
            what = f"workbook at {s:.4f} px/um"
        else:
            _write_parquet(log, tmp)
            what = "Parquet"
        publish(tmp, output, overwrite=force)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    say(f"wrote {output}: {len(log)} rows ({what})")
    return output


def _write_parquet(log: runlog.RunLog, path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError("Parquet needs pyarrow: pip install 'ubot[parquet]'") from None
    cols = log.columns()
    table = pa.table({k: pa.array(np.asarray(v, dtype=object if k == "phase" else float).tolist()) for k, v in cols.items()})
    meta = {b"ubot.units": str({k: UNITS.get(k, "") for k in cols}).encode(), b"ubot.source": str(log.source).encode()}
    pq.write_table(table.replace_schema_metadata({**(table.schema.metadata or {}), **meta}), path)
