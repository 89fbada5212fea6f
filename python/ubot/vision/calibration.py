"""Pixel ↔ µm: the image's pixels (x right, y down, integer pixel centres) to the run log's
frame (µm, y up)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: px per µm per unit of objective magnification (the lab software's 0.28985 × objective).
PX_PER_UM_PER_X = 0.28985


@dataclass(frozen=True)
class Calibration:
    """Pixel → µm mapping: ``x_um = (x_px - ox)·s``, ``y_um = (oy - y_px)·s`` (y flipped up)."""

    um_per_px: float = 1.0
    origin_px: tuple = (0.0, 0.0)

    @classmethod
    def from_objective(cls, objective: float, **kw) -> "Calibration":
        """The lab software's scale: ``0.28985 × objective`` px/µm."""
        return cls(um_per_px=1.0 / (PX_PER_UM_PER_X * objective), **kw)

    def to_um(self, xy_px) -> np.ndarray:
        """(N, 2) image px → (N, 2) µm, y up."""
        p = np.atleast_2d(np.asarray(xy_px, dtype=float))
        ox, oy = self.origin_px
        return np.column_stack([(p[:, 0] - ox) * self.um_per_px, (oy - p[:, 1]) * self.um_per_px])

    def to_px(self, xy_um) -> np.ndarray:
        """(N, 2) µm, y up → (N, 2) image px."""
        p = np.atleast_2d(np.asarray(xy_um, dtype=float))
        ox, oy = self.origin_px
        return np.column_stack([p[:, 0] / self.um_per_px + ox, oy - p[:, 1] / self.um_per_px])
