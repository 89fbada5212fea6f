"""The grey-box step-out mean of the structured learner (fixed-f sweeps).

A stationary kernel on α cannot follow a step-out dip: where the field ellipse of eq. 1 is
thin (a weak coil pair, a tilted coil frame) the dipole steps out at a lower frequency, so
at the sweep's f the speed drops over a band of headings some 20–40° wide, with edges as
sharp as Adler's ``f − sqrt(f² − f_so²)``.  A short length scale follows the dip and
ripples elsewhere; a long one smooths it away (docs/learning.md).  So the physics goes into
the prior mean: the rolling velocity of ``ubot.rolling`` with seven parameters

    log a (µm/turn), log f_so (Hz), log g_y/g_x, log g_z/g_x, tilt vector (t_x, t_y) (rad),
    camera rotation φ (rad),

fitted by least squares to the sweep's velocities, and the GP learns what remains.  The
mean is kept only when it raises the marginal likelihood by more than a BIC penalty for
its parameters (``learner``); on a rig without a dip it is smooth and the GP's part small.

In the model file the mean is a truncated Fourier series in α (``prior_mean``: raw
coefficients on ``[1, cos α, sin α, …]``, ``MEAN_HARMONICS_MAX`` harmonics at most), so
the C++ core's fixed-f paths (the heading solver's Fourier series, the MPC's derivatives)
take it as they take the GP's own harmonics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import rolling

N_PARAMS = 7
BINS = 360  # heading bins of the least-squares fit (1°): its cost does not grow with N
MEAN_HARMONICS_MAX = 128
MEAN_TAIL_TOL_UM_S = 0.01  # rms of the dropped harmonics of the mean (µm/s)
FFT_POINTS = 4096
_SQRT_EPS = math.sqrt(np.finfo(float).eps)
COARSE_BINS = 180  # (2°) where the starts run
TILT_STARTS = ((0.0, 0.0), (0.3, 0.0), (-0.3, 0.0), (0.0, 0.3), (0.0, -0.3),
               (0.35, 0.35), (0.35, -0.35), (-0.35, 0.35), (-0.35, -0.35))  # rad
DIRECTIONS_KEPT = 3
GRID_F, GRID_GZ = 48, 25  # stage 2's grid over the circular-field step-out and log g_z/g_x
SPEED_STARTS = 8  # per direction: the grid's best local minima, ranked on the whole velocity
SCREENED, SCREEN_NFEV = 8, 12  # of all directions' minima, the best, fitted briefly in all seven
REFINED = 2  # of those, refined in all seven on the coarse bins


@dataclass
class StepoutMean:
    """A fitted grey-box rolling velocity (µm/s, camera frame) at attitude ``gamma_rad``."""

    params: np.ndarray  # the seven parameters of the module docstring
    gamma_rad: float
    rms_um_s: float  # rms of the fit's residual per bin (µm/s)
    cov: np.ndarray | None = None  # (7, 7) the parameters' covariance (Laplace: s² (JᵀJ)⁺)

    @property
    def f_stepout_hz(self) -> float:
        return float(math.exp(self.params[1]))

    def velocity(self, alpha_rad, f_hz) -> np.ndarray:
        return velocity(self.params, alpha_rad, self.gamma_rad, f_hz)

    def to_json(self) -> dict:
        names = ("log_a_um", "log_f_stepout_hz", "log_gain_y", "log_gain_z", "tilt_x_rad", "tilt_y_rad",
                 "camera_rotation_rad")
        return {"params": dict(zip(names, (float(v) for v in self.params))), "gamma_rad": self.gamma_rad,
                "fit_rms_um_s": self.rms_um_s}


def velocity(params, alpha_rad, gamma_rad, f_hz) -> np.ndarray:
    """The grey-box rolling velocity (µm/s), shape (..., 2): ``_velocities`` of one point."""
    a, g, f = np.broadcast_arrays(np.asarray(alpha_rad, float), np.asarray(gamma_rad, float), np.asarray(f_hz, float))
    v = _velocities(np.asarray(params, float)[None], a.ravel(), g.ravel(), f.ravel())[0]
    return v.reshape(a.shape + (2,))


def _velocities(params, alpha_rad, gamma_rad, f_hz) -> np.ndarray:
    """``velocity`` of a batch of parameter vectors (P, 7) at headings (B,): (P, B, 2), in
    one call of ``rolling`` (a least-squares Jacobian's P + 1 points at once)."""
    return rolling.rolling_velocity(alpha_rad, gamma_rad, f_hz, *rig_numbers(params))


def rig_numbers(params) -> tuple:
    """The rig's numbers of ``rolling.rolling_velocity`` for a batch of parameter vectors
    (P, 7): a (P, 1) µm, f_so (P, 1) Hz, coil gains (P, 1, 3), the coil frame's rotation
    (P, 1, 3, 3), the camera's (P, 1, 2, 2)."""
    p = np.asarray(params, float)
    col = [p[:, k, None] for k in range(N_PARAMS)]  # each (P, 1): broadcast against the headings
    one = np.ones_like(col[0])
    gain = np.stack([one, np.exp(col[2]), np.exp(col[3])], axis=-1)
    ang = np.hypot(col[4], col[5])
    x, y = col[4] / np.maximum(ang, 1e-300), col[5] / np.maximum(ang, 1e-300)  # the axis (0 at ang = 0)
    s, c1 = np.sin(ang), 1.0 - np.cos(ang)
    tilt = np.stack([np.stack([1.0 - c1 * y * y, c1 * x * y, s * y], -1),
                     np.stack([c1 * x * y, 1.0 - c1 * x * x, -s * x], -1),
                     np.stack([-s * y, s * x, 1.0 - c1], -1)], -2)  # Rodrigues: the rotation by (t_x, t_y, 0)
    c, s = np.cos(col[6]), np.sin(col[6])
    camera = np.stack([np.stack([-s, c], -1), np.stack([c, s], -1)], -2)  # rotation by φ after the mirror
    return np.exp(col[0]), np.exp(col[1]), gain, tilt, camera


def _forward_jacobian(resid_batch, lo, hi):
    """A least-squares Jacobian by forward differences, scipy's '2-point' steps (√ε·max(1,
    |x|), flipped at a bound), with every point of it in one ``resid_batch`` call."""
    def jac(x):
        h = _SQRT_EPS * np.where(x >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(x))
        h = np.where((x + h > hi) | (x + h < lo), -h, h)
        dx = (x + h) - x
        r = resid_batch(np.vstack([x, x + np.diag(dx)]))
        return ((r[1:] - r[0]) / dx[:, None]).T
    return jac


def binned(alpha_rad: np.ndarray, v_um_s: np.ndarray, bins: int = BINS):
    """Circular-mean heading, mean velocity and count of each non-empty heading bin."""
    idx = np.floor((np.mod(alpha_rad + math.pi, 2 * math.pi)) / (2 * math.pi) * bins).astype(int) % bins
    n = np.bincount(idx, minlength=bins).astype(float)
    cs = np.bincount(idx, np.cos(alpha_rad), bins), np.bincount(idx, np.sin(alpha_rad), bins)
    vs = [np.bincount(idx, v_um_s[:, j], bins) for j in range(2)]
    on = n > 0
    return np.arctan2(cs[1][on], cs[0][on]), np.column_stack([vs[0][on], vs[1][on]]) / n[on, None], n[on]


def fit(alpha_rad: np.ndarray, v_um_s: np.ndarray, f_hz: float, gamma_rad: float, a0_um: float) -> StepoutMean | None:
    """Least-squares fit to rows of heading ``alpha_rad`` (the command in force, lag
    applied) and drift-free velocity ``v_um_s`` (N, 2) at one frequency; None if it fails.

    In three stages, because the parameters split.  The direction of motion is the field
    plane's normal: g_y/g_x, the tilt and the camera rotation set it, and the step-out
    does not.  The field ellipse (g_y, g_z; the tilt rotates it rigidly) and f_so set
    where and how deep the speed dips.
    1. direction: (g_y, tilt, camera) from each bin's velocity against its measured speed
       times the model's direction, from ``TILT_STARTS``;
    2. speed: for each of the ``DIRECTIONS_KEPT`` best directions, every (f_so, g_z) of a
       ``GRID_F`` × ``GRID_GZ`` grid with its best a in closed form (the speed is linear in
       a; the ellipse does not depend on the tilt): a global search, no start to miss; its
       ``SPEED_STARTS`` best local minima (distinct basins, not neighbouring cells) go on;
    3. all seven: the ``SCREENED`` best basins fitted briefly (``SCREEN_NFEV``), since their
       order can change once the direction moves too; the ``REFINED`` best of those on the
       coarse bins, and the best of them on ``BINS`` bins.  Bounds keep the parameters
       physical (``bounds``).
    """
    from scipy.optimize import least_squares

    alpha_rad, v_um_s = np.asarray(alpha_rad, float), np.asarray(v_um_s, float)
    a, v, n = binned(alpha_rad, v_um_s, COARSE_BINS)
    if a.size < 2 * N_PARAMS:
        return None
    w = np.sqrt(n)[:, None]
    speed = np.hypot(v[:, 0], v[:, 1])
    # the camera rotation: the mean angle from the command to the motion
    phi0 = float(np.angle(np.sum(n * (v[:, 0] + 1j * v[:, 1]) * np.exp(-1j * a))))
    lo, hi = bounds(f_hz, a0_um, phi0)
    scale = np.array([0.1, 0.3, 0.3, 0.3, 0.1, 0.1, 0.05])

    def full(part, idx, base):
        p = np.broadcast_to(base, part.shape[:-1] + base.shape).copy()
        p[..., idx] = part
        return p

    def lsq(resid_batch, p0, idx, nfev):
        # the residuals are written for a batch of points: one for the value, P + 1 for the Jacobian
        return least_squares(lambda q: resid_batch(q[None])[0], np.clip(p0, lo[idx], hi[idx]),
                             jac=_forward_jacobian(resid_batch, lo[idx], hi[idx]), bounds=(lo[idx], hi[idx]),
                             x_scale=scale[idx], max_nfev=nfev)

    try:
        # 1. direction, synchronous everywhere (f_so at its upper bound)
        base = np.array([0.0, hi[1], 0.0, 0.0, 0.0, 0.0, phi0])
        i_dir = np.array([2, 4, 5, 6])

        def dir_resid(q):
            u = _velocities(full(q, i_dir, base), a, gamma_rad, f_hz)
            u = u / np.maximum(np.hypot(u[..., 0], u[..., 1]), 1e-12)[..., None]
            return ((speed[:, None] * u - v) * w).reshape(len(q), -1)

        fits = sorted((lsq(dir_resid, np.array([0.0, tx, ty, phi0]), i_dir, 40) for tx, ty in TILT_STARTS),
                      key=lambda r: r.cost)
        directions = []  # the best few distinct ones: the tilt's sign is weakly seen in the direction
        for r in fits:
            if len(directions) < DIRECTIONS_KEPT and all(np.abs(r.x - d).max() > 0.05 for d in directions):
                directions.append(r.x)
        # 2. speed, by brute force: for each direction, every (f_so, g_z) of a grid with
        # the best a in closed form (the speed is linear in a)
        cands = []
        for d in directions:
            b0 = full(d, i_dir, base)
            unit = np.hypot(*velocity(b0, a, gamma_rad, f_hz).T) / f_hz  # synchronous speed per a and Hz
            gzs = np.linspace(lo[3], hi[3], GRID_GZ)
            ratios = np.array([rolling.stepout_ratio(*rolling.field_plane(a, gamma_rad, (1.0, math.exp(b0[2]),
                                                                                       math.exp(g)), np.eye(3)))
                               for g in gzs])  # (G, B)
            fso_circ = np.geomspace(math.exp(lo[1]), math.exp(hi[1]), GRID_F)
            fso = fso_circ[:, None, None] * ratios[None]  # (F, G, B)
            rot = np.where(f_hz <= fso, f_hz, f_hz - np.sqrt(np.maximum(f_hz**2 - fso**2, 0.0)))
            shape = rot * unit  # speed per unit a
            a_best = np.clip((shape * (n * speed)).sum(-1) / np.maximum((shape**2 * n).sum(-1), 1e-30),
                             math.exp(lo[0]), math.exp(hi[0]))
            cost = (n * (speed - a_best[..., None] * shape) ** 2).sum(-1)
            for i_f, i_g in _grid_minima(cost)[:SPEED_STARTS]:
                p = b0.copy()
                p[1], p[3] = math.log(fso_circ[i_f]), gzs[i_g]
                # ranked by the whole velocity's cost, a in closed form again: the speed
                # alone ranks the basins of one direction wrongly when the direction is off
                u = velocity(np.concatenate([[0.0], p[1:]]), a, gamma_rad, f_hz)  # a = 1
                a_v = float(np.clip((n[:, None] * u * v).sum() / max((n[:, None] * u * u).sum(), 1e-30),
                                    math.exp(lo[0]), math.exp(hi[0])))
                p[0] = math.log(a_v)
                cands.append((float((n[:, None] * (a_v * u - v) ** 2).sum()), p))
        i_all = np.arange(N_PARAMS)

        def all_resid(p):
            return ((_velocities(p, a, gamma_rad, f_hz) - v) * w).reshape(len(p), -1)

        # the basins' order changes once all seven move (the direction was fitted synchronous):
        # a short fit of each screens them, and the best go on
        screened = sorted((lsq(all_resid, p0, i_all, SCREEN_NFEV) for _, p0 in sorted(cands, key=lambda t: t[0])[:SCREENED]),
                          key=lambda r: r.cost)
        fits = [lsq(all_resid, r.x, i_all, 60) for r in screened[:REFINED]]
        base = min(fits, key=lambda r: r.cost).x
        # 3. all seven, on the fine bins (all_resid reads the rebound a, v, w)
        a, v, n = binned(alpha_rad, v_um_s, BINS)
        w = np.sqrt(n)[:, None]
        r = lsq(all_resid, base, i_all, 100)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(r.x)):
        return None
    # Laplace: the weighted residuals have the velocity noise's variance; the pseudo-inverse
    # leaves out directions the function does not depend on (f_so·g_z² where g_z is the minor axis)
    s2 = 2.0 * r.cost / max(r.fun.size - N_PARAMS, 1)
    cov = s2 * np.linalg.pinv(r.jac.T @ r.jac, rcond=1e-10)
    return StepoutMean(r.x, float(gamma_rad), math.sqrt(2.0 * r.cost / n.sum()), 0.5 * (cov + cov.T))


def _grid_minima(cost: np.ndarray) -> list:
    """(i, j) of the grid's local minima (no lower cell among the eight around), best first:
    the best cells of one basin are neighbours, and refining two of them finds one minimum."""
    c = np.pad(cost, 1, constant_values=np.inf)
    core = c[1:-1, 1:-1]
    lowest = np.ones(cost.shape, bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                lowest &= core <= c[1 + di:c.shape[0] - 1 + di, 1 + dj:c.shape[1] - 1 + dj]
    idx = np.flatnonzero(lowest.ravel())
    return [np.unravel_index(k, cost.shape) for k in idx[np.argsort(cost.ravel()[idx])]]


def bounds(f_hz: float, a0_um: float, phi0_rad: float):
    """Lower and upper bounds of the seven parameters: a within 0.5–8× the sweep's â0 (a
    bot stepped out at every heading is far slower than a·f), the
    circular-field step-out within 0.3–10× the sweep's f, gain ratios 0.2–5, tilt below
    0.8 rad, camera rotation within 0.5 rad of the data's mean turn."""
    lo = np.array([math.log(0.5 * a0_um), math.log(0.3 * f_hz), math.log(0.2), math.log(0.2), -0.8, -0.8,
                   phi0_rad - 0.5])
    hi = np.array([math.log(8.0 * a0_um), math.log(10.0 * f_hz), math.log(5.0), math.log(5.0), 0.8, 0.8,
                   phi0_rad + 0.5])
    return lo, hi


def error_harmonics_cov_factor(mean: StepoutMean, f_hz: float, n_harmonics: int, step: float = 1e-5) -> np.ndarray:
    """(2, 2K + 1, r) per axis: the harmonic coefficients of the mean's parameter
    uncertainty, ``D L`` with D the coefficients of ∂v_gb/∂p (central differences) and
    L Lᵀ the parameters' covariance; the mean's variance at α is ``‖φ(α)ᵀ D L‖²`` (µm²/s²)."""
    cov = np.zeros((N_PARAMS, N_PARAMS)) if mean.cov is None else mean.cov
    w, v = np.linalg.eigh(cov)
    keep = w > 1e-12 * max(float(w.max()), 1e-300)
    factor = v[:, keep] * np.sqrt(w[keep])  # (7, r): L
    cols = []
    for j in range(N_PARAMS):
        dp = np.zeros(N_PARAMS)
        dp[j] = step
        up, dn = StepoutMean(mean.params + dp, mean.gamma_rad, 0.0), StepoutMean(mean.params - dp, mean.gamma_rad, 0.0)
        cols.append((_raw(_fourier(up.velocity(_FFT_ALPHA, f_hz)), n_harmonics)
                     - _raw(_fourier(dn.velocity(_FFT_ALPHA, f_hz)), n_harmonics)) / (2 * step))
    d = np.stack(cols, axis=-1)  # (2, 2K + 1, 7)
    return d @ factor


_FFT_ALPHA = -math.pi + 2 * math.pi * np.arange(FFT_POINTS) / FFT_POINTS


def _fourier(values: np.ndarray) -> np.ndarray:
    """Complex coefficients C_k of e^{ikα} (k = 0..FFT_POINTS/2) of (FFT_POINTS, 2) values on
    ``_FFT_ALPHA``; the grid starts at −π, so the phases are shifted to α's origin."""
    return (np.fft.rfft(values, axis=0) / FFT_POINTS
            * np.exp(1j * math.pi * np.arange(FFT_POINTS // 2 + 1))[:, None])


def _raw(c: np.ndarray, k_max: int) -> np.ndarray:
    """(2, 2K + 1) raw coefficients on ``[1, cos α, sin α, …]`` from ``_fourier``'s C_k."""
    out = np.zeros((2, 2 * k_max + 1))
    out[:, 0] = c[0].real
    out[:, 1::2] = 2.0 * c[1:k_max + 1].real.T
    out[:, 2::2] = -2.0 * c[1:k_max + 1].imag.T
    return out


def error_harmonics(mean: StepoutMean, f_hz: float, a0_hat_um: float, y_mean) -> np.ndarray:
    """(2, 2K + 1) raw Fourier coefficients on ``[1, cos α, sin α, …, cos Kα, sin Kα]`` of
    the mean's part of the GP targets, ``v_gb(α) − â0·f·[cos α, sin α] − ȳ`` (µm/s), with
    the fewest harmonics whose dropped tail is ≤ ``MEAN_TAIL_TOL_UM_S`` rms (at most
    ``MEAN_HARMONICS_MAX``)."""
    al = _FFT_ALPHA
    c = _fourier(mean.velocity(al, f_hz) - a0_hat_um * f_hz * np.column_stack([np.cos(al), np.sin(al)])
                 - np.asarray(y_mean))
    power = (np.abs(c) ** 2).sum(1)
    power[1:] *= 2.0
    tail = np.sqrt(np.maximum(np.cumsum(power[::-1])[::-1], 0.0))  # tail[k]: rms of harmonics ≥ k
    below = np.flatnonzero(tail[1:] <= MEAN_TAIL_TOL_UM_S)
    return _raw(c, min(int(below[0]) if below.size else MEAN_HARMONICS_MAX, MEAN_HARMONICS_MAX))
