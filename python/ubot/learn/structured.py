"""Marginal likelihood of the structured GP and its gradient, in O(N·M²).

Data: rows i with harmonic features ``Φ_i`` (``spectral.circle_features`` of the command,
already mixed for the lag, zero for field-off commands), a frequency group ``g_i`` (the
index of the row's frequency in ``F``; −1 for no features) and targets ``y_i`` per axis.
The chain of the noise covariance R (``noise.TridiagNoise``) never links rows of two
different groups (``lagged.build`` cuts it there), so ``G = Ψᵀ R⁻¹ Ψ`` in the one-hot
basis ``Ψ_i = Φ_i ⊗ e_{g_i}`` is block-diagonal: one ``G_g`` per frequency.

With ``S = Λ ⊗ K_FF`` (the prior of the feature weights) and a factor ``B = Λ^{1/2} ⊗ B_F``:

    log p(y) = −½ (yᵀR⁻¹y − cᵀA⁻¹c) − ½ log|R| − ½ log|A| − ½ N log 2π,
    A = I + BᵀGB,  c = Bᵀ Ψᵀ R⁻¹ y,

and for any kernel parameter, whose ``∂S = B Ẽ Bᵀ`` (``Ẽ = diag(∂ log λ) ⊗ I_r`` for σ² and
ℓ; ``I ⊗ C``, ``C = Pᵀ ∂K_FF P`` with the factor's projector P, for ℓ_f), with
``u = A⁻¹c``: ``∂ log p = ½ (uᵀẼu − tr(Ẽ (I − A⁻¹)))``, from A⁻¹'s diagonal r×r blocks
(O((m r)³) for A⁻¹, which the noise gradient needs too).  For a noise
variance θ_j (R = Σ θ_j R_j): ``½ aᵀR_j a − ½ tr(R⁻¹R_j) + ½ tr(A⁻¹ VᵀR_jV)`` with
``a = R⁻¹(y − Ψβ̂)`` and ``V = R⁻¹ΨB`` — all band or O(N·M²) operations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from .. import _core
from . import lapack, spectral
from .noise import Factored, TridiagNoise


@dataclass
class Design:
    """Features of the training rows: ``phi`` (N, 2K_max + 1), ``group`` (N,) in
    [−1, n_f), ``f_points`` (n_f,) scaled frequencies (one 0 for a fixed-f model), and
    ``chain_group`` (N,): the group of the noise chain each row is on (−1: no features on
    it), so that whitened rows can be summed per group.

    ``phi`` may be None with ``mixed`` = (source, ia, ca, ib, cb) instead: row i's features
    are ``ca[i] source[ia[i]] + cb[i] source[ib[i]]``, never formed (``noise_stats`` takes
    them so; a lag search needs nothing else)."""

    phi: np.ndarray | None
    group: np.ndarray
    f_points: np.ndarray
    chain_group: np.ndarray | None = None
    mixed: tuple | None = None

    def __post_init__(self):
        if self.chain_group is None:
            self.chain_group = self.group.copy() if self.n_groups > 1 else np.where(self.group >= 0, 0, -1)
            if self.n_groups == 1:
                self.chain_group[:] = 0
        self.chain_group = np.ascontiguousarray(self.chain_group, dtype=np.int32)  # as the core takes it

    @property
    def n(self) -> int:
        return self.group.shape[0]

    @property
    def n_columns(self) -> int:
        return (self.phi if self.phi is not None else self.mixed[0]).shape[1]

    @property
    def n_groups(self) -> int:
        return self.f_points.size

    @property
    def max_harmonics(self) -> int:
        return (self.n_columns - 1) // 2


def chain_groups(group: np.ndarray, adjacent: np.ndarray) -> np.ndarray:
    """The feature group of each row's noise chain (runs of adjacent rows), −1 if none."""
    starts = np.concatenate([[0], np.flatnonzero(~adjacent) + 1])
    chain = np.repeat(np.arange(starts.size), np.diff(np.concatenate([starts, [group.size]])))
    cg = np.full(starts.size, -1)
    on = group >= 0
    cg[chain[on]] = group[on]
    return cg[chain]


@dataclass
class NoiseStats:
    """What the kernel likelihood needs from the data for one noise setting."""

    theta: np.ndarray
    factor: Factored
    gram: np.ndarray  # (n_f, M, M): G_g
    proj: np.ndarray  # (n_f, M, n_axes): Ψ_gᵀ R⁻¹ y
    yry: np.ndarray  # (n_axes,)
    ry: object  # unused
    n: int


def noise_stats(design: Design, noise: TridiagNoise, theta_noise, y: np.ndarray, n_harmonics=None) -> NoiseStats:
    """G_g, Ψ_gᵀR⁻¹y and yᵀR⁻¹y by one whitening pass (``L⁻¹[Φ | y]``, R = L Lᵀ), for the
    first ``n_harmonics`` harmonics (all of the design's by default)."""
    fac = noise.factor(theta_noise)
    m = design.n_columns if n_harmonics is None else min(2 * n_harmonics + 1, design.n_columns)
    y = np.ascontiguousarray(y, dtype=float)
    if design.phi is None:
        gram, proj, yry = _core.whitened_moments_mixed(fac.chol, *design.mixed, m, y, design.chain_group,
                                                       design.n_groups)
    else:
        gram, proj, yry = _core.whitened_moments(fac.chol, design.phi, m, y, design.chain_group, design.n_groups)
    return NoiseStats(np.asarray(theta_noise, float), fac, gram, proj, yry, None, design.n)


@dataclass
class AxisPosterior:
    """The posterior of one axis' feature weights at its kernel parameters."""

    theta: np.ndarray  # log σ², log ℓ[, log ℓ_f]
    lml: float
    grad: np.ndarray
    n_harmonics: int
    sqrt_lam: np.ndarray  # (m,)
    fbasis: spectral.FrequencyBasis
    chol: np.ndarray  # L of A = L Lᵀ, (m r, m r)
    mean_u: np.ndarray  # A⁻¹ c, (m r,)
    beta: np.ndarray = field(repr=False, default=None)  # (n_f, m): one-hot posterior mean of the weights
    inv_lower: np.ndarray = field(repr=False, default=None)  # lower triangle of A⁻¹, if the gradient made it

    @property
    def amplitude(self) -> float:
        return float(math.exp(self.theta[0]))

    @property
    def length_scale(self) -> float:
        return float(math.exp(self.theta[1]))

    @property
    def length_scale_f(self):
        return float(math.exp(self.theta[2])) if self.theta.size > 2 else None

    def reduced_features(self, phi: np.ndarray, group: np.ndarray) -> np.ndarray:
        """(N, m r) rows ``(√λ ∘ Φ_i) ⊗ B_F[g_i]`` (zero for group −1)."""
        m, r = self.n_harmonics * 2 + 1, self.fbasis.rank
        a = phi[:, :m] * self.sqrt_lam
        bf = np.vstack([self.fbasis.factor, np.zeros((1, r))])[np.where(group < 0, -1, group)]
        return (a[:, :, None] * bf[:, None, :]).reshape(len(phi), m * r)


def axis_lml(stats: NoiseStats, axis: int, theta, f_points, grad: bool = True) -> AxisPosterior:
    """Log marginal likelihood of one axis (and its gradient in ``theta``).

    At a fixed frequency (one group, no ℓ_f) the core computes it (``_core.circle_axis_lml``):
    the optimiser calls this a few hundred times per fit, and the numpy version below spends
    ~0.6 ms per call on overhead around ~20 µs of O(m³) work."""
    theta = np.asarray(theta, float)
    ell = math.exp(theta[1])
    if stats.gram.shape[0] == 1 and theta.size == 2 and ell < spectral.ELL_BESSEL_SERIES:
        k = min(spectral.harmonics_needed(ell), (stats.gram.shape[1] - 1) // 2)
        ok, lml, g, sq, chol, mean_u = _core.circle_axis_lml(stats.gram[0].T, stats.proj[0, :, axis], stats.yry[axis],
                                                             stats.factor.logdet, stats.n, math.exp(theta[0]), ell, k,
                                                             grad)
        if not ok:
            raise lapack.NotPositiveDefinite("matrix is not positive definite (circle_axis_lml)")
        return AxisPosterior(theta, float(lml), g if grad else np.zeros(2), k, sq,
                             spectral.FrequencyBasis(f_points, None), chol, mean_u, (sq * mean_u)[None, :])
    return axis_lml_numpy(stats, axis, theta, f_points, grad)


def axis_lml_numpy(stats: NoiseStats, axis: int, theta, f_points, grad: bool = True) -> AxisPosterior:
    """``axis_lml`` in numpy, for any number of frequency groups (and the core's reference)."""
    theta = np.asarray(theta, float)
    amp, ell = math.exp(theta[0]), math.exp(theta[1])
    kmax = (stats.gram.shape[1] - 1) // 2
    k = min(spectral.harmonics_needed(ell), kmax)
    m = 2 * k + 1
    lam_u, dlam_u = spectral.spectral_weights(ell, k, with_derivative=True)
    lam = amp * lam_u
    sq = np.sqrt(lam)
    fb = spectral.FrequencyBasis(f_points, math.exp(theta[2]) if theta.size > 2 else None)
    bf = fb.factor  # (n_f, r)
    r = bf.shape[1]
    gs = stats.gram[:, :m, :m]
    ps = stats.proj[:, :m, axis]
    amat = _kron_groups(gs, sq, bf)  # Σ_g (D G_g D) ⊗ b_g b_gᵀ
    amat.flat[:: amat.shape[0] + 1] += 1.0  # + I
    c = ((ps * sq[None, :]).T @ bf).ravel()  # c[(h, s)] = √λ_h Σ_g p_g[h] B_F[g, s]
    chol = lapack.chol(amat)
    mean_u = lapack.chol_solve(chol, c)
    logdet_a = 2.0 * np.log(np.diag(chol)).sum()
    lml = -0.5 * (stats.yry[axis] - c @ mean_u) - 0.5 * (stats.factor.logdet + logdet_a) - 0.5 * stats.n * math.log(2 * math.pi)
    beta = sq[None, :] * (bf @ mean_u.reshape(m, r).T)  # (n_f, m): one-hot posterior mean
    g = np.zeros_like(theta)
    inv_lower = None
    if grad:
        # Every kernel parameter's ∂S is B Ẽ Bᵀ, so its derivative is ½ (uᵀẼu − tr(Ẽ (I − A⁻¹)))
        # with u = A⁻¹c: only A⁻¹'s diagonal r×r blocks (the noise gradient needs A⁻¹ anyway)
        inv_lower = lapack.chol_inverse_lower(chol)
        blocks = inv_lower.reshape(m, r, m, r)[np.arange(m), :, np.arange(m), :]  # (m, r, r), lower
        blocks = blocks + blocks.transpose(0, 2, 1) - blocks * np.eye(r)
        q = np.eye(r) - blocks  # (I − A⁻¹)'s diagonal blocks
        u = mean_u.reshape(m, r)
        per_h = (u * u).sum(1) - np.trace(q, axis1=1, axis2=2)  # Ẽ = diag(e) ⊗ I_r: Σ_h e_h (…)
        g[0] = 0.5 * float(per_h.sum())  # d log λ / d log σ² = 1
        g[1] = 0.5 * float(dlam_u / lam_u @ per_h)
        if theta.size > 2:
            # ∂K_FF projected on the factor's span: B_F C B_Fᵀ (exact to the rank cut's 1e-11)
            cf = fb.projector.T @ fb.gram_derivative() @ fb.projector
            g[2] = 0.5 * float(np.vdot(cf, u.T @ u - q.sum(0)))
    return AxisPosterior(theta, float(lml), g, k, sq, fb, chol, mean_u, beta, inv_lower)


def _kron_groups(mats: np.ndarray, sq: np.ndarray, bf: np.ndarray) -> np.ndarray:
    """``Σ_g (D M_g D) ⊗ b_g b_gᵀ`` (index (h, s), (h', s')) for per-group (m, m) ``mats``,
    D = diag(``sq``) and the frequency factor rows ``b_g`` of ``bf`` (n_f, r)."""
    nf, m, _ = mats.shape
    r = bf.shape[1]
    smats = mats * sq[None, :, None] * sq[None, None, :]
    if r == 1 and nf == 1:
        return smats[0] * (bf[0, 0] ** 2)
    w = (bf[:, :, None] * bf[:, None, :]).reshape(nf, r * r)
    return (smats.reshape(nf, m * m).T @ w).reshape(m, m, r, r).transpose(0, 2, 1, 3).reshape(m * r, m * r)


def noise_gradient(design: Design, noise: TridiagNoise, stats: NoiseStats, y: np.ndarray, posts) -> np.ndarray:
    """d log p / d log θ_j of the noise variances, summed over the axes.

    With ``U = R⁻¹ [Φ | y]`` and its tridiagonal-weighted moments ``T_j = Uᵀ R_j U`` by group
    (``_core.band_weighted_moments``, one O(N·M²) pass for all axes), the three terms are
    ``aᵀR_j a = s_j − 2 β̂ᵀ q_j + β̂ᵀ Q_j β̂`` (a = R⁻¹(y − Ψβ̂)), ``tr(R⁻¹R_j)`` from the band
    of R⁻¹, and ``tr(VᵀR_jV) = tr(A⁻¹ Bᵀ Q_j B)`` (V = R⁻¹ΨB): all small once T_j is known.
    """
    fac = stats.factor
    inv_d, inv_o = fac.inverse_band()
    m_all = stats.gram.shape[1]
    nf = design.n_groups
    t = _core.band_weighted_moments(fac.chol, design.phi, m_all, np.ascontiguousarray(y, dtype=float),
                                    design.chain_group, nf, *noise.basis_columns())
    out = np.zeros(len(noise.basis))
    # once for every noise term's tr(A⁻¹ H); the kernel gradient may have made it already
    a_inv = [lapack.chol_inverse_lower(p.chol) if p.inv_lower is None else p.inv_lower for p in posts]
    for j, (bd, bo) in enumerate(noise.basis):
        tr_r = inv_d @ bd + 2.0 * (inv_o @ bo)
        tj = t[j]
        for axis, post in enumerate(posts):
            m = 2 * post.n_harmonics + 1
            q_mat = tj[:nf, :m, :m]
            q_vec = tj[:nf, :m, m_all + axis]
            s_j = float(tj[:, m_all + axis, m_all + axis].sum())
            beta = post.beta
            quad = s_j - 2.0 * float(np.einsum("gh,gh->", beta, q_vec)) + float(np.einsum("gh,ghk,gk->", beta, q_mat, beta))
            h = _kron_groups(q_mat, post.sqrt_lam, post.fbasis.factor)
            tr_v = lapack.trace_inverse_product(a_inv[axis], h)
            out[j] += stats.theta[j] * 0.5 * (quad - tr_r + tr_v)
    return out


def total_lml(design: Design, noise: TridiagNoise, y: np.ndarray, theta_noise, theta_axes):
    """Sum over axes of log p, and the gradient ``(d/d log θ_noise, [d/d θ_axis, ...])``."""
    stats = noise_stats(design, noise, theta_noise, y)
    posts = [axis_lml(stats, i, th, design.f_points) for i, th in enumerate(theta_axes)]
    return sum(p.lml for p in posts), noise_gradient(design, noise, stats, y, posts), [p.grad for p in posts]
