"""Command -> GP features: ``[cos α, sin α]`` (continuous across ±π) and, when the model
takes the frequency too, ``(f - f_offset) / f_scale``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FeatureMap:
    """Command → GP features: ``[cos α, sin α]`` and, if ``use_f``, ``(f - f_offset) / f_scale``."""

    use_f: bool = False
    f_offset_hz: float = 0.0
    f_scale_hz: float = 1.0

    @property
    def names(self) -> list:
        return ["cos_alpha", "sin_alpha"] + (["f_scaled"] if self.use_f else [])

    def __call__(self, alpha_rad, f_hz=None) -> np.ndarray:
        alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
        cols = [np.cos(alpha), np.sin(alpha)]
        if self.use_f:
            if f_hz is None:
                raise ValueError("this model has f as an input: give f (Hz)")
            f = np.broadcast_to(np.asarray(f_hz, dtype=float), alpha.shape)
            cols.append((f - self.f_offset_hz) / self.f_scale_hz)
        return np.column_stack(cols)
