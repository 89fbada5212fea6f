"""Thin LAPACK calls for the structured learner's hot loop (scipy's high-level wrappers
cost ~0.2 ms each in argument checks, more than the work at these sizes)."""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


class NotPositiveDefinite(np.linalg.LinAlgError):
    pass


def chol(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive definite matrix."""
    c, info = lapack.dpotrf(a, lower=1, clean=1)
    if info != 0:
        raise NotPositiveDefinite(f"matrix is not positive definite (dpotrf info {info})")
    return c


def chol_solve(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    x, info = lapack.dpotrs(c, b, lower=1)
    return x


def chol_inverse_lower(c: np.ndarray) -> np.ndarray:
    """The lower triangle of A⁻¹ (the rest zero) from the lower Cholesky factor of A."""
    x, info = lapack.dpotri(c, lower=1)
    if info != 0:
        raise NotPositiveDefinite(f"Cholesky factor is singular (dpotri info {info})")
    return np.tril(x)


def trace_inverse_product(a_inv_lower: np.ndarray, h: np.ndarray) -> float:
    """tr(A⁻¹ H) for symmetric H, from the lower triangle of A⁻¹ (``chol_inverse_lower``)."""
    return 2.0 * float(np.vdot(a_inv_lower, h)) - float(np.diagonal(a_inv_lower) @ np.diagonal(h))


def band_chol(ab: np.ndarray) -> np.ndarray:
    """Lower banded Cholesky of an SPD band matrix in LAPACK lower band layout."""
    c, info = lapack.dpbtrf(ab, lower=1)
    if info != 0:
        raise NotPositiveDefinite(f"noise covariance is not positive definite (dpbtrf info {info})")
    return c
