"""The noise of differenced velocities: a tridiagonal covariance, O(N) to factor and solve.

A velocity row is ``v_i = (y_{i+1} − y_i) / Δ_i`` with tracked positions ``y = p + e``:

* **tracking noise** ``e ~ N(0, σ_p²)``, white on positions, gives ``2σ_p²/Δ_i²`` on the
  diagonal and ``−σ_p²/(Δ_i Δ_{i+1})`` between consecutive rows that share a position
  (MA(1): its low-frequency part telescopes away);
* **process noise** (Brownian motion, ``q = 2D`` µm²/s per axis) gives ``q/Δ_i`` on the
  diagonal;
* **white** noise (``s`` (µm/s)², the paper's WhiteKernel) gives ``s`` on the diagonal.

``R(θ) = Σ_j θ_j R_j`` over the chosen terms, each ``R_j`` a fixed tridiagonal basis
matrix; ``θ_j`` are the learned variances.  Rows that are not consecutive share no
position: ``adjacent[i]`` says whether rows i and i+1 do.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from . import lapack

TERMS = ("white", "tracking", "process")


class TridiagNoise:
    """Basis ``R_j`` of the chosen ``terms`` for rows with intervals ``dt_s`` (N,) and
    ``adjacent`` (N − 1,) bools; ``jitter`` is added to the diagonal (scikit-learn's alpha)."""

    def __init__(self, dt_s, adjacent, terms=("tracking", "process"), jitter: float = 0.0):
        dt = np.asarray(dt_s, dtype=float)
        adj = np.asarray(adjacent, dtype=bool)
        if adj.shape != (max(dt.size - 1, 0),):
            raise ValueError("TridiagNoise: adjacent must have one entry per consecutive pair of rows")
        unknown = [t for t in terms if t not in TERMS]
        if unknown:
            raise ValueError(f"TridiagNoise: unknown noise terms {unknown}: use {TERMS}")
        self.terms = tuple(terms)
        self.n = dt.size
        self.dt = dt
        self.adjacent = adj
        self.jitter = float(jitter)
        self.basis = []  # (diag (N,), off (N-1,)) per term
        self._columns = None
        for t in self.terms:
            if t == "white":
                self.basis.append((np.ones(self.n), np.zeros(self.n - 1)))
            elif t == "process":
                self.basis.append((1.0 / dt, np.zeros(self.n - 1)))
            else:
                self.basis.append((2.0 / dt**2, np.where(adj, -1.0 / (dt[:-1] * dt[1:]), 0.0)))

    def basis_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """The bases as Fortran-order columns, diagonals (N, terms) and off-diagonals
        (N − 1, terms), as the core takes them (built once)."""
        if self._columns is None:
            self._columns = tuple(np.asfortranarray(np.column_stack(band)) for band in zip(*self.basis))
        return self._columns

    def bands(self, theta) -> tuple[np.ndarray, np.ndarray]:
        d = np.full(self.n, self.jitter)
        o = np.zeros(self.n - 1)
        for th, (bd, bo) in zip(theta, self.basis):
            d = d + th * bd
            o = o + th * bo
        return d, o

    def factor(self, theta) -> "Factored":
        return Factored(*self.bands(theta))


class Factored:
    """A tridiagonal SPD matrix from its diagonal and off-diagonal, Cholesky-factored."""

    def __init__(self, diag, off):
        self.n = diag.size
        ab = np.zeros((2, self.n))
        ab[0] = diag
        ab[1, :-1] = off
        self.chol = lapack.band_chol(ab)  # [L_ii; L_{i+1,i}]
        self._logdet = None

    @property
    def logdet(self) -> float:
        if self._logdet is None:  # read once per kernel evaluation: an O(N) sum, so kept
            self._logdet = float(2.0 * np.log(self.chol[0]).sum())
        return self._logdet

    def inverse_band(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal and first off-diagonal of R⁻¹ in O(N) (selected inversion).

        With L bidiagonal (a_i on the diagonal, b_i below), ``Σ = R⁻¹`` satisfies
        ``Σ_ii = 1/a_i² + (b_i/a_i)² Σ_{i+1,i+1}`` and ``Σ_{i+1,i} = −(b_i/a_i) Σ_{i+1,i+1}``:
        a bidiagonal system, solved by LAPACK.
        """
        a = self.chol[0]
        b = self.chol[1, :-1]
        r = b / a[:-1]
        ab = np.zeros((2, self.n))
        ab[0, 1:] = -(r**2)  # superdiagonal (LAPACK band layout)
        ab[1] = 1.0
        diag = solve_banded((0, 1), ab, 1.0 / a**2, check_finite=False)
        off = -r * diag[1:]
        return diag, off


def band_quadratic(diag, off, u: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
    """``uᵀ T v`` for the tridiagonal T (diag, off), u (N,) or (N, k): (k, k) or scalar."""
    v = u if v is None else v
    if u.ndim == 1:
        return float(u @ (diag * v) + u[:-1] @ (off * v[1:]) + u[1:] @ (off * v[:-1]))
    out = u.T @ (diag[:, None] * v)
    cross = u[:-1].T @ (off[:, None] * v[1:])
    return out + cross + cross.T if v is u else out + cross + (v[:-1].T @ (off[:, None] * u[1:])).T


def initial_noise(v_um_s: np.ndarray, dt_s: np.ndarray, adjacent: np.ndarray) -> tuple[float, float]:
    """Data-driven starting values (σ_p² µm², q µm²/s) from the row-to-row velocity changes.

    Consecutive differences ``d_i = v_{i+1} − v_i`` remove the slowly varying signal:
    ``Var d ≈ 6σ_p²/Δ² + 2q/Δ`` and ``Cov(d_i, d_{i+1}) ≈ −4σ_p²/Δ² − q/Δ``.
    """
    v = np.asarray(v_um_s, float)
    v = v.reshape(len(v), -1)
    dt = float(np.median(dt_s))
    ok = adjacent
    d = (v[1:] - v[:-1])[ok]
    if len(d) < 4:
        s = float(np.var(v)) * dt**2 / 2
        return max(s, 1e-8), max(1e-3 * s / dt, 1e-10)
    var_d = float(np.mean(d**2))
    both = ok[:-1] & ok[1:]
    cov_d = float(np.mean((v[1:-1] - v[:-2])[both] * (v[2:] - v[1:-1])[both])) if both.any() else -0.66 * var_d
    # solve 6a + 2b = var_d, 4a + b = −cov_d for a = σ_p²/Δ², b = q/Δ
    a = (-2.0 * cov_d - var_d) / 2.0
    b = -cov_d - 4.0 * a
    a = max(a, 0.05 * var_d / 6.0)
    b = max(b, 0.02 * var_d / 2.0)
    return a * dt**2, b * dt
