"""One fitted GP axis in exported form (the model file's ``axes[i]``), and the checks that
read it back.  Predictions are exact to scikit-learn's ``GaussianProcessRegressor`` that
was exported (kernel ``constant * RBF + white``, ``normalize_y``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ModelFileError
from .jsonfields import array, number, required

GPR_JITTER = 1e-10  # scikit-learn's GaussianProcessRegressor(alpha=...) default


@dataclass
class GpAxisParams:
    """One fitted GP axis in exported form; predictions are exact to scikit-learn's."""

    inputs: np.ndarray  # (N, d) features
    dual_weights: np.ndarray  # (N,) alpha_ of sklearn, normalised target units
    length_scale: np.ndarray  # (d,)
    constant: float
    noise_level: float
    y_mean: float
    y_std: float
    jitter: float = GPR_JITTER
    _chol: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_sklearn(cls, gpr) -> "GpAxisParams":
        """From a fitted ``sklearn.gaussian_process.GaussianProcessRegressor``."""
        k = gpr.kernel_
        prod, white = k.k1, k.k2
        const, rbf = prod.k1, prod.k2
        d = gpr.X_train_.shape[1]
        ls = np.broadcast_to(np.asarray(rbf.length_scale, dtype=float), (d,)).copy()
        return cls(
            inputs=np.array(gpr.X_train_, dtype=float),
            dual_weights=np.array(gpr.alpha_, dtype=float).ravel(),
            length_scale=ls,
            constant=float(const.constant_value),
            noise_level=float(white.noise_level),
            y_mean=float(np.ravel(gpr._y_train_mean)[0]),
            y_std=float(np.ravel(gpr._y_train_std)[0]),
            jitter=float(gpr.alpha),
        )

    def _k(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = a / self.length_scale
        b = b / self.length_scale
        sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
        return self.constant * np.exp(-0.5 * np.maximum(sq, 0.0))

    def _cholesky(self) -> np.ndarray:
        if self._chol is None:
            kxx = self._k(self.inputs, self.inputs)
            kxx[np.diag_indices_from(kxx)] += self.noise_level + self.jitter
            from scipy.linalg import cholesky

            self._chol = cholesky(kxx, lower=True, check_finite=False)
        return self._chol

    def predict(self, feats: np.ndarray, return_std: bool = False, include_noise: bool = True):
        """Posterior mean (µm/s) and, if asked, std (µm/s).

        ``include_noise=True`` gives scikit-learn's std (it includes the WhiteKernel noise:
        the spread of a *measured* velocity error); ``False`` the latent function's std.
        """
        ks = self._k(feats, self.inputs)
        mean = self.y_mean + self.y_std * (ks @ self.dual_weights)
        if not return_std:
            return mean
        from scipy.linalg import solve_triangular

        v = solve_triangular(self._cholesky(), ks.T, lower=True, check_finite=False)
        var = self.constant + (self.noise_level if include_noise else 0.0) - (v * v).sum(0)
        return mean, self.y_std * np.sqrt(np.maximum(var, 0.0))

    def noise_std(self) -> float:
        """Std of the WhiteKernel noise, µm/s (what scikit-learn adds to the latent std)."""
        return float(self.y_std * np.sqrt(self.noise_level))

    @property
    def n_terms(self) -> int:
        return int(self.inputs.shape[0])

    def to_json(self, name: str) -> dict:
        return {
            "name": name,
            "kernel": {
                "type": "constant*rbf+white",
                "constant": self.constant,
                "length_scale": self.length_scale.tolist(),
                "noise_level": self.noise_level,
            },
            "jitter": self.jitter,
            "y_mean": self.y_mean,
            "y_std": self.y_std,
            "inputs": self.inputs.tolist(),
            "dual_weights": self.dual_weights.tolist(),
        }

    @classmethod
    def from_json(cls, d: dict, where: str, n_features: int) -> "GpAxisParams":
        k = required(d, "kernel", dict, where)
        if k.get("type") != "constant*rbf+white":
            raise ModelFileError(f"{where}.kernel.type: unsupported kernel {k.get('type')!r}")
        inputs = array(d, "inputs", where, ndim=2)
        dual = array(d, "dual_weights", where, ndim=1)
        ls = array(k, "length_scale", where + ".kernel", ndim=1)
        if inputs.shape[1] != n_features or ls.shape[0] != n_features:
            raise ModelFileError(f"{where}: inputs/length_scale have {inputs.shape[1]}/{ls.shape[0]} features, expected {n_features}")
        if inputs.shape[0] != dual.shape[0] or inputs.shape[0] == 0:
            raise ModelFileError(f"{where}: {inputs.shape[0]} inputs but {dual.shape[0]} dual weights")
        params = {}
        for key, src in (("constant", k), ("noise_level", k), ("y_mean", d), ("y_std", d), ("jitter", d)):
            params[key] = number(src, key, where)
        for key in ("constant", "y_std"):
            if params[key] <= 0:
                raise ModelFileError(f"{where}: {key} must be positive, got {params[key]}")
        if params["noise_level"] < 0 or params["jitter"] < 0 or np.any(ls <= 0):
            raise ModelFileError(f"{where}: hyperparameters must be positive")
        return cls(inputs=inputs, dual_weights=dual, length_scale=ls, **params)

