"""References: what the bot should do, by name or from a file.

Two kinds, each named in one place here:

* **heading references** (``HEADING_REFERENCES``: the experiments of ``ubot demo`` and
  ``ubot run experiment``): one heading per frame, driven open loop at the rig's
  nominal speed, as in the paper (Sec. V);
* **paths** (``PATH_SHAPES``, or a CSV ``t_s, x_um, y_um``: ``ubot run follow``): where
  the bot should be at time t.

A path ``Reference`` gives ``position(t)`` (µm, relative to the start) and ``velocity(t)``
(µm/s), for t in [0, duration_s].  Built-in shapes start at the origin and are traced at
``speed_um_s``; a CSV reference (columns ``t_s, x_um, y_um``) is interpolated linearly,
its velocity being the slope of the segment t lies in.
"""
from __future__ import annotations

import math

import numpy as np

from ..io.limits import check_limits
from ..io.table import read_table
from .headings import wrap_angle

HEADING_REFERENCES = ("circle", "scurve", "line")
PATH_SHAPES = ("line", "circle", "figure8", "square")


class ReferenceInputError(ValueError):
    """A reference that cannot be used; the message names it and the problem."""


def reference_headings(kind: str, n_steps: int) -> np.ndarray:
    """Headings (rad) of the built-in heading references, one per frame."""
    k = np.arange(n_steps) / n_steps
    if kind == "circle":
        return wrap_angle(2 * np.pi * k)
    if kind == "scurve":
        return 0.5 * np.pi * np.sin(2 * np.pi * k)
    if kind == "line":
        return np.full(n_steps, np.pi / 4)
    raise ReferenceInputError(f"unknown reference {kind!r}: choose one of {', '.join(HEADING_REFERENCES)}")


class Reference:
    """Piecewise-linear path through ``points_um`` at times ``t_s`` (starts at the origin)."""

    def __init__(self, t_s, points_um, name: str):
        self.t_s = np.asarray(t_s, float)
        self.points_um = np.asarray(points_um, float) - np.asarray(points_um, float)[0]
        self.name = name
        self.duration_s = float(self.t_s[-1] - self.t_s[0])

    def _segment(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.t_s, self.t_s[0] + t, side="right") - 1, 0, len(self.t_s) - 2))

    def position(self, t: float) -> np.ndarray:
        t = min(max(t, 0.0), self.duration_s) + self.t_s[0]
        return np.array([np.interp(t, self.t_s, self.points_um[:, 0]), np.interp(t, self.t_s, self.points_um[:, 1])])

    def velocity(self, t: float) -> np.ndarray:
        if t >= self.duration_s:
            return np.zeros(2)
        i = self._segment(t)
        return (self.points_um[i + 1] - self.points_um[i]) / (self.t_s[i + 1] - self.t_s[i])


def shape(kind: str, size_um: float, speed_um_s: float, n: int = 2000) -> Reference:
    """A built-in path: ``line`` (length ``size_um`` at 45°), ``circle`` (diameter),
    ``figure8`` (a lemniscate ``size_um`` wide) or ``square`` (side), at ``speed_um_s``."""
    u = np.linspace(0.0, 1.0, n + 1)
    if kind == "line":
        p = np.column_stack([u, u]) * size_um / math.sqrt(2)
    elif kind == "circle":
        r = size_um / 2
        p = np.column_stack([r * np.sin(2 * np.pi * u), r * (1 - np.cos(2 * np.pi * u))])
    elif kind == "figure8":
        a = size_um / 2
        p = np.column_stack([a * np.sin(2 * np.pi * u), a * np.sin(2 * np.pi * u) * np.cos(2 * np.pi * u)])
    elif kind == "square":
        corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float) * size_um
        p = np.concatenate([np.linspace(corners[i], corners[i + 1], n // 4, endpoint=False) for i in range(4)]
                           + [corners[-1:]])
    else:
        raise ReferenceInputError(f"unknown path shape {kind!r}: choose one of {', '.join(PATH_SHAPES)}")
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return Reference(arc / speed_um_s, p, kind)


def from_csv(path) -> Reference:
    """A reference from a CSV file with columns ``t_s, x_um, y_um`` (t increasing)."""
    tab = read_table(path, required=("t_s", "x_um", "y_um"), error=ReferenceInputError)
    check_limits(tab, str(path), ReferenceInputError)
    t = tab["t_s"]
    if len(t) < 2:
        raise ReferenceInputError(f"{path}: a reference needs at least 2 rows")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise ReferenceInputError(f"{path}: row {bad[0] + 3}: t_s does not increase")
    return Reference(t, np.column_stack([tab["x_um"], tab["y_um"]]), str(path))


def load(path_or_shape: str, size_um: float, speed_um_s: float) -> Reference:
    if path_or_shape in PATH_SHAPES:
        return shape(path_or_shape, size_um, speed_um_s)
    return from_csv(path_or_shape)
