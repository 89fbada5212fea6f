"""Velocities of a run log's rows: the difference of positions over each command interval."""
from __future__ import annotations

import numpy as np

from ..io import runlog


def estimate_velocity(log: runlog.RunLog, span: int = 1) -> np.ndarray:
    """(N, 2) velocity in µm/s of each row's command interval; NaN where undefined.

    ``span`` = 1 uses rows k and k+1; an odd ``span`` = 2h+1 uses rows k−h and k+1+h, a
    window centred on the same interval (less noise, no lag, correlated neighbours).
    """
    if span < 1 or span % 2 == 0:
        raise ValueError(f"estimate_velocity: span must be a positive odd number, got {span}")
    h = (span - 1) // 2
    p = log.positions_um
    t = log.t
    n = len(t)
    v = np.full((n, 2), np.nan)
    lo = np.arange(n) - h
    hi = np.arange(n) + 1 + h
    ok = (lo >= 0) & (hi < n)
    v[ok] = (p[hi[ok]] - p[lo[ok]]) / (t[hi[ok]] - t[lo[ok]])[:, None]
    return v
