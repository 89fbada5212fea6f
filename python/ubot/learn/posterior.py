"""One fitted axis of the structured GP in exported form (model file versions 2 and 3).

With ``a(α) = √λ ∘ φ(α)`` (``spectral``: the Bessel weights of the circular RBF times
``[1, cos α, sin α, …]``) and ``b(f) = Pᵀ k_f(F, f)`` (``spectral.FrequencyBasis``; 1 when
f is fixed), the query feature is ``t = a(α) ⊗ b(f)`` (index ``h·r + s``) and

* mean (µm/s): ``y_mean + tᵀ m``  — O(M);
* latent variance (µm²/s²): ``σ² − tᵀt + tᵀ P t``  — O(M²);

where ``m`` and ``P`` are the posterior mean and covariance of the whitened feature weights.
A grey-box prior mean, if the model has one, is the model's (``prior_mean``), not an axis'.
Only numpy is needed (no scikit-learn): loading and solving stay cheap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ModelFileError

KERNEL_TYPE = "circular-rbf*rbf-f"


@dataclass
class SpectralAxis:
    """One axis of the structured GP: what the file holds and what predicting needs."""

    amplitude: float  # σ², (µm/s)²
    length_scale_rad: float  # ℓ on the unit circle
    length_scale_f: float | None  # ℓ_f on the scaled frequency (None: f fixed)
    sqrt_weights: np.ndarray  # (2K + 1,) √λ per harmonic feature
    f_points: np.ndarray  # (n_f,) scaled training frequencies
    f_projector: np.ndarray  # (n_f, r)
    mean_weights: np.ndarray  # (M,) m
    posterior_cov: np.ndarray  # (M, M) P
    y_mean: float
    observation_var: float = 0.0  # variance of one measured velocity row's noise, (µm/s)²
    _terms: int = field(default=0, repr=False)

    @property
    def n_harmonics(self) -> int:
        return (self.sqrt_weights.size - 1) // 2

    @property
    def rank_f(self) -> int:
        return self.f_projector.shape[1]

    @property
    def length_scale(self) -> np.ndarray:
        """[ℓ] or [ℓ, ℓ_f] (feature units), as printed by ``ubot train``."""
        return np.array([self.length_scale_rad] + ([self.length_scale_f] if self.length_scale_f else []))

    @property
    def n_terms(self) -> int:
        return self.mean_weights.size

    @classmethod
    def from_posterior(cls, post, observation_var: float, y_mean: float) -> "SpectralAxis":
        """From a fitted ``structured.AxisPosterior``."""
        from .lapack import chol_solve

        n = post.mean_u.size
        cov = chol_solve(post.chol, np.eye(n))
        return cls(post.amplitude, post.length_scale, post.length_scale_f, post.sqrt_lam.copy(),
                   np.array(post.fbasis.points, float), post.fbasis.projector.copy(), post.mean_u.copy(),
                   0.5 * (cov + cov.T), float(y_mean), float(observation_var))

    def query_features(self, alpha_rad, f_scaled=None) -> np.ndarray:
        """(N, M) query features ``a(α) ⊗ b(f)``."""
        from .spectral import circle_features, f_gram

        a = circle_features(alpha_rad, self.n_harmonics) * self.sqrt_weights
        if self.length_scale_f is None:
            return a
        b = f_gram(np.atleast_1d(np.asarray(f_scaled, float)), self.f_points, self.length_scale_f) @ self.f_projector
        return (a[:, :, None] * b[:, None, :]).reshape(len(a), -1)

    def predict(self, feats: np.ndarray, return_std: bool = False, include_noise: bool = True):
        """Mean (µm/s) and, if asked, std (µm/s) at feature rows ``[cos α, sin α(, f_scaled)]``."""
        alpha = np.arctan2(feats[:, 1], feats[:, 0])
        t = self.query_features(alpha, feats[:, 2] if feats.shape[1] > 2 else None)
        mean = self.y_mean + t @ self.mean_weights
        if not return_std:
            return mean
        var = self.amplitude - np.einsum("ij,ij->i", t, t) + np.einsum("ij,jk,ik->i", t, self.posterior_cov, t)
        var = np.maximum(var, 0.0) + (self.observation_var if include_noise else 0.0)
        return mean, np.sqrt(var)

    def noise_std(self) -> float:
        return math.sqrt(self.observation_var)

    def to_json(self, name: str) -> dict:
        d = {
            "name": name,
            "kernel": {
                "type": KERNEL_TYPE,
                "amplitude": self.amplitude,
                "length_scale_rad": self.length_scale_rad,
                "length_scale_f": self.length_scale_f,
                "harmonics": self.n_harmonics,
            },
            "y_mean": self.y_mean,
            "observation_var": self.observation_var,
            "sqrt_weights": self.sqrt_weights.tolist(),
            "f_points": self.f_points.tolist(),
            "f_projector": self.f_projector.tolist(),
            "mean_weights": self.mean_weights.tolist(),
            "posterior_cov": self.posterior_cov.tolist(),
        }
        return d

    @classmethod
    def from_json(cls, d: dict, where: str, use_f: bool) -> "SpectralAxis":
        from .jsonfields import array, number, required

        k = required(d, "kernel", dict, where)
        if k.get("type") != KERNEL_TYPE:
            raise ModelFileError(f"{where}.kernel.type: unsupported kernel {k.get('type')!r} (expected {KERNEL_TYPE!r})")
        amp = number(k, "amplitude", where + ".kernel")
        ell = number(k, "length_scale_rad", where + ".kernel")
        ellf = None if k.get("length_scale_f") is None else number(k, "length_scale_f", where + ".kernel")
        if amp <= 0 or ell <= 0 or (ellf is not None and ellf <= 0):
            raise ModelFileError(f"{where}.kernel: amplitude and length scales must be positive")
        if use_f != (ellf is not None):
            raise ModelFileError(f"{where}.kernel.length_scale_f: must be given exactly when f is an input")
        sw = array(d, "sqrt_weights", where, ndim=1)
        fp = array(d, "f_points", where, ndim=1)
        proj = array(d, "f_projector", where, ndim=2)
        mean = array(d, "mean_weights", where, ndim=1)
        cov = array(d, "posterior_cov", where, ndim=2)
        if sw.size % 2 != 1 or np.any(sw < 0):
            raise ModelFileError(f"{where}.sqrt_weights: expected 2K+1 non-negative numbers")
        if proj.shape[0] != fp.size:
            raise ModelFileError(f"{where}.f_projector: {proj.shape[0]} rows for {fp.size} f_points")
        n = sw.size * proj.shape[1]
        if mean.size != n or cov.shape != (n, n):
            raise ModelFileError(f"{where}: mean_weights/posterior_cov must have {n} / {n}x{n} entries "
                                 f"for {sw.size} harmonic features x {proj.shape[1]} frequency features")
        obs = number(d, "observation_var", where)
        if obs < 0:
            raise ModelFileError(f"{where}.observation_var: must be >= 0")
        return cls(amp, ell, ellf, sw, fp, proj, mean, cov, number(d, "y_mean", where), obs)


def v2_series_prior(axes: list, where: str, use_f: bool):
    """A version 2 file's step-out mean, kept per axis (``prior_mean``,
    ``prior_mean_cov_factor``), as a ``fourier_mean.FourierSeriesMean``; None without one."""
    from .fourier_mean import FourierSeriesMean, check_series
    from .jsonfields import array

    if not any(isinstance(a, dict) and a.get("prior_mean") is not None for a in axes):
        return None
    coef, cov = [], []
    for i, a in enumerate(axes):
        w = f"{where}.axes[{i}]"
        if a.get("prior_mean") is None:
            raise ModelFileError(f"{w}.prior_mean: missing (the other axis has one)")
        if use_f:
            raise ModelFileError(f"{w}.prior_mean: only a fixed-f model has a step-out prior mean")
        c = array(a, "prior_mean", w, ndim=1)
        e = None if a.get("prior_mean_cov_factor") is None else array(a, "prior_mean_cov_factor", w, ndim=2)
        check_series(c, e, w, "prior_mean", "prior_mean_cov_factor")
        coef.append(c)
        cov.append(e)
    return FourierSeriesMean(coef, cov)
