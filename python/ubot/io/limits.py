"""Physical ranges of the columns ubot reads: a value outside is a broken file, not data.

Each limit is far beyond any rig (a microscope's field is millimetres, rolling
frequencies are tens of Hz, the firmware takes angles within ±100 rad), so a real
recording never meets one; what does is a corrupt cell or a unit slip, which then gets a
one-line error naming the row instead of overflow warnings or a silent fit.
"""
from __future__ import annotations

import numpy as np

#: column: (low, high, unit, why the bound is safe)
LIMITS = {
    "t": (-1e9, 1e9, "s", "about 30 years"),
    "t_s": (-1e9, 1e9, "s", "about 30 years"),
    "x": (-1e6, 1e6, "µm", "a microscope's field is millimetres"),
    "y": (-1e6, 1e6, "µm", "a microscope's field is millimetres"),
    "x_um": (-1e6, 1e6, "µm", "a microscope's field is millimetres"),
    "y_um": (-1e6, 1e6, "µm", "a microscope's field is millimetres"),
    "alpha": (-100.0, 100.0, "rad", "the firmware's angle limit"),
    "gamma": (-100.0, 100.0, "rad", "the firmware's angle limit"),
    "f": (0.0, 1000.0, "Hz", "rolling frequencies are tens of Hz"),
    "vx_des": (-1e5, 1e5, "µm/s", "0.1 m/s, 1000 times a rolling bot"),
    "vy_des": (-1e5, 1e5, "µm/s", "0.1 m/s, 1000 times a rolling bot"),
}


def check_limits(cols: dict, src: str, error=ValueError, first_row: int = 2) -> None:
    """Raise ``error`` naming the first row (header is row 1) whose value in a column of
    ``LIMITS`` lies outside its range."""
    for name, values in cols.items():
        if name not in LIMITS:
            continue
        lo, hi, unit, why = LIMITS[name]
        v = np.asarray(values, dtype=float)
        bad = np.flatnonzero(~((v >= lo) & (v <= hi)))
        if bad.size:
            i = int(bad[0])
            raise error(f"{src}: row {i + first_row}: column '{name}' = {v[i]:g} {unit} is outside "
                        f"[{lo:g}, {hi:g}] {unit} ({why})")
