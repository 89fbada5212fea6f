"""A version 2 file's step-out prior mean, kept as it was written: per axis a truncated
Fourier series in α (raw coefficients on ``[1, cos α, sin α, …]``, µm/s) and its
uncertainty's series (``(2K + 1, r)``).  The ``fourier_series`` kind of
``prior_mean.PriorMean``: it is read, evaluated and written again, never fitted (the
structured learner fits ``stepout.StepoutMean``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ModelFileError
from .spectral import series_value


@dataclass
class FourierSeriesMean:
    coefficients: list  # [x, y]: (2K + 1,) each; part of the GP's targets centring included
    cov_factors: list   # [x, y]: (2K + 1, r) each, or None

    kind = "fourier_series"
    n_params = 0
    same_f_rows = False

    def error(self, alpha_rad, f_hz, a0_hat_um: float) -> np.ndarray:
        """(N, 2) the series at α (µm/s), 0 where f = 0."""
        a, f = np.broadcast_arrays(np.atleast_1d(np.asarray(alpha_rad, float)), np.asarray(f_hz, float))
        v = np.column_stack([series_value(c, a) for c in self.coefficients])
        return np.where((f > 0)[:, None], v, 0.0)

    def uncertainty(self, alpha_rad, f_hz) -> np.ndarray:
        """(N, 2, r): each axis' uncertainty series at α (an axis with fewer columns is
        padded with zeros), 0 where f = 0."""
        a, f = np.broadcast_arrays(np.atleast_1d(np.asarray(alpha_rad, float)), np.asarray(f_hz, float))
        r = max((0 if e is None else e.shape[1]) for e in self.cov_factors)
        out = np.zeros((a.size, 2, r))
        for k, e in enumerate(self.cov_factors):
            for j in range(0 if e is None else e.shape[1]):
                out[:, k, j] = series_value(e[:, j], a)
        return np.where((f > 0)[:, None, None], out, 0.0)

    def to_json(self) -> dict:
        return {"kind": self.kind, "axes": [
            {"coefficients": np.asarray(c).tolist(), "cov_factor": None if e is None else np.asarray(e).tolist()}
            for c, e in zip(self.coefficients, self.cov_factors)]}

    @classmethod
    def from_json(cls, d: dict, where: str) -> "FourierSeriesMean":
        from .jsonfields import array, required

        axes = required(d, "axes", list, where)
        if len(axes) != 2:
            raise ModelFileError(f"{where}.axes: expected one series per axis (2)")
        coef, cov = [], []
        for i, ax in enumerate(axes):
            w = f"{where}.axes[{i}]"
            c = array(ax, "coefficients", w, ndim=1)
            e = None if not isinstance(ax, dict) or ax.get("cov_factor") is None else array(ax, "cov_factor", w, ndim=2)
            check_series(c, e, w, "coefficients", "cov_factor")
            coef.append(c)
            cov.append(e)
        return cls(coef, cov)


def check_series(c, e, where: str, c_name: str, e_name: str) -> None:
    """A series of 2K + 1 coefficients and an uncertainty factor of one row per coefficient."""
    if c.size % 2 != 1:
        raise ModelFileError(f"{where}.{c_name}: expected 2K+1 numbers")
    if e is not None and e.shape[0] != c.size:
        raise ModelFileError(f"{where}.{e_name}: needs one row per {c_name} entry")
