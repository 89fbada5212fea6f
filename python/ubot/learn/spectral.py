"""The structured kernel in feature space: an RBF on the unit circle as a Bessel series,
times an RBF in the frequency.

On the features ``(cos α, sin α)`` an isotropic RBF of length scale ℓ is

    k(α, α') = σ² exp((cos Δα − 1) / ℓ²) = σ² Σ_k λ̃_k cos kΔα,
    λ̃_0 = e^{−κ} I_0(κ),  λ̃_k = 2 e^{−κ} I_k(κ),  κ = 1/ℓ²,

(the generating function of the modified Bessel functions), and ``cos kΔα = cos kα cos kα'
+ sin kα sin kα'``: the kernel is ``φ(α)ᵀ Λ φ(α')`` with ``φ = [1, cos α, sin α, …, cos Kα,
sin Kα]`` and ``Λ = σ² diag(λ̃_0, λ̃_1, λ̃_1, …)``.  The weights sum to one, so truncating at
K harmonics drops ``Σ_{k>K} λ̃_k`` of the kernel, uniformly in Δα: K is the smallest with
that tail ≤ ``TAIL_TOL`` (1e-15: the kernel is then exact to far below the 1e-10 asked, and its log-ℓ derivative, whose tail is ~100× larger, too).

With f as an input the kernel is the product with ``exp(−(f − f')² / (2 ℓ_f²))`` on the
scaled frequency.  Training rows take only the distinct frequencies ``F`` of the sweep, so
that part is exactly the small Gram matrix ``K_FF``; a query at any f uses ``k_f(F, f)``
(the exact cross-covariance) — see ``FrequencyBasis``.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from .. import _core


def ive(order, x):
    """Exponentially scaled modified Bessel function (scipy's), imported when first needed:
    loading or solving with a model never needs it, and scipy.special costs ~0.5 s to import."""
    from scipy.special import ive as _ive

    return _ive(order, x)

TAIL_TOL = 1e-15
ELL_MIN = 0.08  # rad on the unit circle (~5° of heading): below this a GP fits tracking noise
ELL_MAX = 20.0
# above this ℓ (κ < 1e-3) the weights come from scipy's ``ive``, not Miller's recurrence
ELL_BESSEL_SERIES = 1e3 ** 0.5
ELL_F_MIN = 0.1  # scaled frequency (the sweep's range is 1): ~2 Hz on a 1-22 Hz sweep
ELL_F_MAX = 20.0
F_EIG_TOL = 1e-11  # the smallest eigenvalues of K_FF are dropped while they sum to at most this
F_RANK_MAX = 8  # at most this many f-features: each evaluation costs O((M_alpha r)^3)


def f_length_scale_min(f_points) -> float:
    """Lower bound of ℓ_f: ``ELL_F_MIN``, raised until the f-basis of ``f_points`` has at
    most ``F_RANK_MAX`` terms (only a sweep over more than ``F_RANK_MAX`` frequencies)."""
    pts = np.atleast_1d(np.asarray(f_points, float))
    if pts.size <= F_RANK_MAX:
        return ELL_F_MIN
    return _f_length_scale_min(tuple(pts.tolist()))


@functools.lru_cache(maxsize=64)
def _f_length_scale_min(points: tuple) -> float:
    pts = np.array(points)
    for ell in np.geomspace(ELL_F_MIN, ELL_F_MAX, 200):
        if FrequencyBasis(pts, ell).rank <= F_RANK_MAX:
            return float(ell)
    return ELL_F_MAX


_K_TABLE: dict = {}


def _k_table(tol: float, kappa_max: float) -> np.ndarray:
    """``table[K]``: the largest κ (on a fine geometric grid, rounded down) whose tail
    ``Σ_{k>K} λ̃_k(κ)`` is ≤ ``tol`` (the tail grows with κ)."""
    kcap = int(math.ceil(math.sqrt(2.0 * kappa_max * 40.0) + 12))
    kappa = np.geomspace(1e-4, kappa_max * 1.05, 4000)
    lam = _scaled_bessel_many(kcap + 1, kappa)
    tail = 2.0 * np.cumsum(lam[:, ::-1], axis=1)[:, ::-1]  # tail[:, k] = 2 Σ_{j≥k} λ̃'_j
    table = np.zeros(kcap + 1)
    for k in range(kcap + 1):
        ok = np.flatnonzero(tail[:, k + 1] <= tol)
        table[k] = kappa[ok[-1]] if ok.size and ok[0] == 0 else 0.0
    return np.maximum.accumulate(table)


def _scaled_bessel_many(n_max: int, kappa: np.ndarray) -> np.ndarray:
    """``e^{−κ} I_k(κ)`` (len(κ), n_max + 1) by Miller's backward recurrence run on all κ at
    once (``_core.scaled_bessel`` one κ at a time; scipy's ive per value took ~0.6 s here, on
    the first fit of every process)."""
    kappa = np.asarray(kappa, dtype=float)
    start = n_max + 16 + int(math.sqrt(40.0 * float(kappa.max())))
    vals = np.zeros((start + 2, kappa.size))
    vals[start] = 1e-300
    two_over = 2.0 / kappa
    for k in range(start, 0, -1):
        vals[k - 1] = vals[k + 1] + (k * two_over) * vals[k]
        big = vals[k - 1] > 1e250
        if big.any():  # rescale before overflow
            vals[k - 1:, big] *= 1e-250
    return (vals[: n_max + 1] / (vals[0] + 2.0 * vals[1:].sum(0))).T


def harmonics_needed(length_scale: float, tol: float = TAIL_TOL) -> int:
    """Smallest K whose dropped tail ``Σ_{k>K} λ̃_k`` is ≤ ``tol`` (a table look-up)."""
    kappa = 1.0 / length_scale**2
    table = _K_TABLE.get(tol)
    if table is None or kappa > table[-1]:
        table = _k_table(tol, max(kappa, 1.0 / ELL_MIN**2))
        _K_TABLE[tol] = table
    return int(np.searchsorted(table, kappa, side="left"))


def length_scale_floor(n_harmonics: int, tol: float = TAIL_TOL) -> float:
    """The smallest ℓ that ``n_harmonics`` harmonics represent to ``tol``."""
    harmonics_needed(ELL_MIN, tol)  # builds the table
    table = _K_TABLE[tol]
    if n_harmonics >= len(table):
        return 0.0
    kappa = table[n_harmonics]
    return 1.0 / math.sqrt(kappa) if kappa > 0 else math.inf


def n_features(n_harmonics: int) -> int:
    return 2 * n_harmonics + 1


def circle_features(alpha_rad, n_harmonics: int) -> np.ndarray:
    """``[1, cos α, sin α, …, cos Kα, sin Kα]``, shape (N, 2K + 1)."""
    a = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
    out = np.empty((a.size, 2 * n_harmonics + 1))
    out[:, 0] = 1.0
    if n_harmonics:
        # e^{ikα} = (e^{iα})^k by a running product, harmonic by harmonic on contiguous rows:
        # one cos and sin per row instead of K (at N ~ 1e5, K ~ 100 that is seconds); the
        # rounding grows as k·ε, ~1e-14 at K = 100
        e = np.empty((n_harmonics, a.size), dtype=complex)
        e[0] = np.exp(1j * a)
        for k in range(1, n_harmonics):
            np.multiply(e[k - 1], e[0], out=e[k])
        out[:, 1::2] = e.real.T
        out[:, 2::2] = e.imag.T
    return out


def spectral_weights(length_scale: float, n_harmonics: int, with_derivative: bool = False):
    """λ̃ per feature (2K + 1,) (weights of unit amplitude), and ``dλ̃/d log ℓ`` if asked."""
    kappa = 1.0 / length_scale**2
    # Miller's recurrence in the core (``ubot/circle_gp.hpp``, the one the fixed-f likelihood uses)
    i = (_core.scaled_bessel(n_harmonics + 1, kappa) if length_scale < ELL_BESSEL_SERIES
         else ive(np.arange(n_harmonics + 2), kappa))
    lam_k = np.concatenate([[i[0]], 2.0 * i[1:n_harmonics + 1]])
    lam = np.concatenate([[lam_k[0]], np.repeat(lam_k[1:], 2)])
    if not with_derivative:
        return lam
    # d/dκ [e^{−κ} I_k] = e^{−κ} ((I_{k−1} + I_{k+1}) / 2 − I_k), I_{−1} = I_1;  dκ/dlog ℓ = −2κ
    im1 = np.concatenate([[i[1]], i[:n_harmonics]])
    di = 0.5 * (im1 + i[1:n_harmonics + 2]) - i[:n_harmonics + 1]
    dlam_k = np.concatenate([[di[0]], 2.0 * di[1:]]) * (-2.0 * kappa)
    dlam = np.concatenate([[dlam_k[0]], np.repeat(dlam_k[1:], 2)])
    return lam, dlam


def dense_circle_kernel(alpha_a, alpha_b, amplitude: float, length_scale: float) -> np.ndarray:
    """The dense kernel ``σ² exp((cos Δα − 1)/ℓ²)`` (for checks)."""
    d = np.subtract.outer(np.asarray(alpha_a, float), np.asarray(alpha_b, float))
    return amplitude * np.exp((np.cos(d) - 1.0) / length_scale**2)


def f_gram(f_a, f_b, length_scale_f: float) -> np.ndarray:
    d = np.subtract.outer(np.asarray(f_a, float), np.asarray(f_b, float))
    return np.exp(-0.5 * (d / length_scale_f) ** 2)


class FrequencyBasis:
    """The frequency part of the kernel over the distinct training frequencies ``F``.

    ``K_FF = E μ Eᵀ``; the factor ``B = E_r μ_r^{1/2}`` (n_f × r) drops the smallest
    eigenvalues while they sum to at most ``F_EIG_TOL`` (the kernel's diagonal is 1, so no
    entry changes by more than that: exact to 1e-11).  A training
    row at ``F_g`` has the f-features ``B[g]``; a query at any f has
    ``b(f) = P ᵀ k_f(F, f)`` with ``P = E_r μ_r^{−1/2}``, which equals ``B[g]`` at ``F_g``
    and gives the exact cross-covariance with every training row.
    """

    def __init__(self, f_points, length_scale_f: float | None):
        self.points = np.atleast_1d(np.asarray(f_points, dtype=float))
        self.length_scale_f = length_scale_f
        if self.points.size == 1 or length_scale_f is None:
            self.gram = np.ones((1, 1))
            self.factor = np.ones((1, 1))
            self.projector = np.ones((1, 1))
            return
        self.gram = f_gram(self.points, self.points, length_scale_f)
        mu, e = np.linalg.eigh(self.gram)  # ascending
        keep = np.cumsum(np.maximum(mu, 0.0)) > F_EIG_TOL
        mu, e = mu[keep][::-1], e[:, keep][:, ::-1]
        self.factor = e * np.sqrt(mu)
        self.projector = e / np.sqrt(mu)

    @property
    def rank(self) -> int:
        return self.factor.shape[1]

    def gram_derivative(self) -> np.ndarray:
        """``dK_FF / d log ℓ_f``."""
        d2 = np.subtract.outer(self.points, self.points) ** 2
        return self.gram * d2 / self.length_scale_f**2

    def query(self, f_scaled) -> np.ndarray:
        """(N, r) f-features of query frequencies (scaled)."""
        if self.points.size == 1 or self.length_scale_f is None:
            return np.ones((np.size(f_scaled), 1))
        return f_gram(np.atleast_1d(f_scaled), self.points, self.length_scale_f) @ self.projector


def series_value(coef, alpha_rad) -> np.ndarray:
    """``coef · [1, cos α, sin α, …, cos Kα, sin Kα]`` for raw coefficients ``coef`` (2K + 1,)
    at headings ``alpha_rad`` (N,): Horner's rule in e^{iα}, O(N·K) with no (N, 2K + 1) array;
    for a few headings (online updates: one per frame) the (N, K) angles directly, without
    Horner's K passes of numpy calls."""
    c = np.asarray(coef, float)
    a = np.atleast_1d(np.asarray(alpha_rad, float))
    k_max = (c.size - 1) // 2
    if k_max == 0:
        return np.full(a.shape, c[0])
    if a.size * k_max <= 4096:
        ang = np.multiply.outer(a, np.arange(1, k_max + 1))
        return c[0] + np.cos(ang) @ c[1::2] + np.sin(ang) @ c[2::2]
    z = np.exp(1j * a)
    ck = 0.5 * (c[1::2] - 1j * c[2::2])  # complex coefficient of e^{ikα}, k = 1..K
    acc = np.full(a.shape, ck[-1], dtype=complex)
    for k in range(k_max - 2, -1, -1):
        acc *= z
        acc += ck[k]
    return c[0] + 2.0 * (acc * z).real
