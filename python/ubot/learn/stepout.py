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

In the model file the mean is its seven parameters and their covariance factor
(``prior_mean``, kind ``stepout``: docs/model_format.md): Python and the C++ core evaluate
the physics itself at the learned f, and its Laplace uncertainty by central differences;
the C++ core's Fourier fast path fits the series it needs at load time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import rolling
from .prior_mean import rolling_share

N_PARAMS = 7
PARAM_NAMES = ("log_a_um", "log_f_stepout_hz", "log_gain_y", "log_gain_z", "tilt_x_rad", "tilt_y_rad",
               "camera_rotation_rad")
BINS = 360  # heading bins of the least-squares fit (1°): its cost does not grow with N
UNCERTAINTY_STEP = 1e-4  # central-difference step of ∂v/∂p for the mean's uncertainty (parameter units)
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
    """A fitted grey-box rolling velocity (µm/s, camera frame) at attitude ``gamma_rad``: the
    ``stepout`` kind of ``prior_mean.PriorMean``, fitted to a sweep at ``f_hz``."""

    params: np.ndarray  # the seven parameters of the module docstring
    gamma_rad: float
    rms_um_s: float  # rms of the fit's residual per bin (µm/s)
    cov_factor: np.ndarray | None = None  # (7, r) L with L Lᵀ the parameters' covariance (Laplace: s² (JᵀJ)⁺)
    f_hz: float = 0.0  # the sweep's frequency

    kind = "stepout"
    n_params = N_PARAMS
    same_f_rows = False

    @classmethod
    def fit(cls, alpha_rad, v_um_s, f_hz, gamma_rad: float, a0_um: float) -> "StepoutMean | None":
        """``fit`` (the module's) at the rows' one frequency."""
        return fit(alpha_rad, v_um_s, float(np.median(np.asarray(f_hz, float))), gamma_rad, a0_um)

    @property
    def f_stepout_hz(self) -> float:
        return float(math.exp(self.params[1]))

    def velocity(self, alpha_rad, f_hz) -> np.ndarray:
        return velocity(self.params, alpha_rad, self.gamma_rad, f_hz)

    def error(self, alpha_rad, f_hz, a0_hat_um: float) -> np.ndarray:
        """Its share of μ (``prior_mean.rolling_share``)."""
        return rolling_share(self.velocity, alpha_rad, f_hz, a0_hat_um)

    def uncertainty(self, alpha_rad, f_hz) -> np.ndarray:
        """(N, 2, r): ``∂v/∂p · L`` by central differences; its squares summed over r are the
        mean's variance (µm²/s²), 0 at f = 0."""
        a, f = np.broadcast_arrays(np.atleast_1d(np.asarray(alpha_rad, float)), np.asarray(f_hz, float))
        factor = np.zeros((N_PARAMS, 0)) if self.cov_factor is None else self.cov_factor
        if factor.shape[1] == 0:
            return np.zeros(a.shape + (2, 0))
        h = UNCERTAINTY_STEP
        steps = np.vstack([self.params + h * np.eye(N_PARAMS), self.params - h * np.eye(N_PARAMS)])
        v = _velocities(steps, a.ravel(), np.full(a.size, self.gamma_rad), f.ravel())  # (14, N, 2)
        d = (v[:N_PARAMS] - v[N_PARAMS:]) / (2 * h)  # (7, N, 2)
        out = np.einsum("pnk,pr->nkr", d, factor)
        return np.where((f.ravel() > 0)[:, None, None], out, 0.0).reshape(a.shape + (2, factor.shape[1]))

    def to_json(self) -> dict:
        factor = np.zeros((N_PARAMS, 0)) if self.cov_factor is None else self.cov_factor
        return {"kind": self.kind, "params": dict(zip(PARAM_NAMES, (float(v) for v in self.params))),
                "gamma_rad": float(self.gamma_rad), "f_hz": float(self.f_hz), "fit_rms_um_s": float(self.rms_um_s),
                "params_cov_factor": factor.tolist()}

    @classmethod
    def from_json(cls, d: dict, where: str) -> "StepoutMean":
        from .errors import ModelFileError
        from .jsonfields import number, required

        p = required(d, "params", dict, where)
        params = np.array([number(p, k, where + ".params") for k in PARAM_NAMES])
        f_hz = number(d, "f_hz", where)
        if not f_hz > 0:
            raise ModelFileError(f"{where}.f_hz: must be positive")
        rows = required(d, "params_cov_factor", list, where)
        try:
            factor = np.asarray(rows, float).reshape(N_PARAMS, -1) if len(rows) else np.zeros((N_PARAMS, 0))
        except (TypeError, ValueError):
            raise ModelFileError(f"{where}.params_cov_factor: expected {N_PARAMS} rows of numbers") from None
        if len(rows) not in (0, N_PARAMS) or not np.all(np.isfinite(factor)):
            raise ModelFileError(f"{where}.params_cov_factor: expected {N_PARAMS} rows of finite numbers")
        return cls(params, number(d, "gamma_rad", where), float(d.get("fit_rms_um_s", 0.0)), factor, f_hz)

    def info(self) -> dict:
        """What ``ubot train`` reports of the fit (training info)."""
        return {"params": dict(zip(PARAM_NAMES, (float(v) for v in self.params))), "gamma_rad": self.gamma_rad,
                "fit_rms_um_s": self.rms_um_s}


def velocity(params, alpha_rad, gamma_rad, f_hz) -> np.ndarray:
    """The grey-box rolling velocity (µm/s), shape (..., 2): ``_velocities`` of one point."""
    a, g, f = np.broadcast_arrays(np.asarray(alpha_rad, float), np.asarray(gamma_rad, float), np.asarray(f_hz, float))
    v = _velocities(np.asarray(params, float)[None], a.ravel(), g.ravel(), f.ravel())[0]
    return v.reshape(a.shape + (2,))


def _velocities(params, alpha_rad, gamma_rad, f_hz) -> np.ndarray:
    """``velocity`` of a batch of parameter vectors (P, 7) at headings (B,): (P, B, 2), in
    one call of ``rolling`` (a least-squares Jacobian's P + 1 points at once)."""
    return rolling.rolling_velocity(alpha_rad, gamma_rad, f_hz, rig_numbers(params))


def rig_numbers(params) -> rolling.RigNumbers:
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
    return rolling.RigNumbers(np.exp(col[0]), np.exp(col[1]), gain, tilt, camera)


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
    return StepoutMean(r.x, float(gamma_rad), math.sqrt(2.0 * r.cost / n.sum()), cov_factor(0.5 * (cov + cov.T)),
                       float(f_hz))


def cov_factor(cov: np.ndarray) -> np.ndarray:
    """(7, r) L with L Lᵀ = ``cov``, on the directions of eigenvalues above round-off."""
    w, v = np.linalg.eigh(cov)
    keep = w > 1e-12 * max(float(w.max()), 1e-300)
    return v[:, keep] * np.sqrt(w[keep])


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
