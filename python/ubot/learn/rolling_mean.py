"""The grey-box rolling mean of a model with f as an input (learning sweeps at several f).

``stepout`` fits the physics of ``ubot.rolling`` to a sweep at one f.  With f as an input
the mean must hold at every f, and between the learned levels is where the GP alone does
worst: a step-out dip moves and deepens with f, and a kernel over f interpolates it away.
So the physics is fitted to every level at once, and the model keeps it as the rig's
numbers of ``rolling.rolling_velocity``, which Python and the C++ core both evaluate at any
(α, f) (docs/model_format.md, the ``rolling`` kind of ``prior_mean``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import rolling
from . import stepout
from .errors import ModelFileError
from .jsonfields import array, number
from .prior_mean import rolling_share

LEVEL_TOL_HZ = 1e-6  # learn rows' f closer than this are one level


@dataclass
class RollingMean:
    """The rolling velocity (µm/s, camera frame) of a fitted rig: ``rolling.rolling_velocity``
    at attitude ``gamma_rad`` with these numbers (a µm per turn, the circular-field step-out
    Hz, the coil gains, the coil frame's rotation into the slide's, the camera's).  The
    ``rolling`` kind of ``prior_mean.PriorMean``: it adds no variance."""

    a_um: float
    f_stepout_hz: float
    coil_gain: np.ndarray         # (3,)
    slide_from_coil: np.ndarray   # (3, 3)
    camera_from_slide: np.ndarray  # (2, 2)
    gamma_rad: float
    rms_um_s: float = 0.0  # the fit's residual per heading bin (µm/s)

    kind = "rolling"
    n_params = stepout.N_PARAMS
    same_f_rows = True

    @classmethod
    def fit(cls, alpha_rad, v_um_s, f_hz, gamma_rad: float, a0_um: float) -> "RollingMean | None":
        """``fit`` (the module's)."""
        return fit(alpha_rad, v_um_s, f_hz, gamma_rad, a0_um)

    def uncertainty(self, alpha_rad, f_hz) -> np.ndarray:
        """No columns: (N, 2, 0)."""
        return np.zeros(np.shape(np.atleast_1d(alpha_rad)) + (2, 0))

    @classmethod
    def from_params(cls, params, gamma_rad: float, rms_um_s: float = 0.0) -> "RollingMean":
        """From ``stepout``'s seven parameters."""
        a, f_so, gain, tilt, camera = (np.asarray(v, float) for v in stepout.rig_numbers(np.asarray(params, float)[None]))
        return cls(float(a.ravel()[0]), float(f_so.ravel()[0]), gain.reshape(3), tilt.reshape(3, 3),
                   camera.reshape(2, 2), float(gamma_rad), float(rms_um_s))

    def velocity(self, alpha_rad, f_hz) -> np.ndarray:
        """(N, 2) µm/s at commands (α, f) (f = 0: the field off, no rolling)."""
        a, f = np.broadcast_arrays(np.atleast_1d(np.asarray(alpha_rad, float)), np.asarray(f_hz, float))
        numbers = rolling.RigNumbers(self.a_um, self.f_stepout_hz, self.coil_gain, self.slide_from_coil,
                                     self.camera_from_slide)
        return rolling.rolling_velocity(a, self.gamma_rad, f, numbers)

    def error(self, alpha_rad, f_hz, a0_hat_um: float) -> np.ndarray:
        """Its share of μ (``prior_mean.rolling_share``)."""
        return rolling_share(self.velocity, alpha_rad, f_hz, a0_hat_um)

    def to_json(self) -> dict:
        return {"kind": self.kind, "a_um": self.a_um, "f_stepout_hz": self.f_stepout_hz, "coil_gain": self.coil_gain.tolist(),
                "slide_from_coil": self.slide_from_coil.tolist(), "camera_from_slide": self.camera_from_slide.tolist(),
                "gamma_rad": self.gamma_rad, "fit_rms_um_s": self.rms_um_s}

    @classmethod
    def from_json(cls, d, where: str) -> "RollingMean":
        if not isinstance(d, dict):
            raise ModelFileError(f"{where}: expected an object")
        a, f_so = number(d, "a_um", where), number(d, "f_stepout_hz", where)
        if not (a > 0 and f_so > 0):
            raise ModelFileError(f"{where}: a_um and f_stepout_hz must be positive")
        shapes = {"coil_gain": (3,), "slide_from_coil": (3, 3), "camera_from_slide": (2, 2)}
        parts = {}
        for key, shape in shapes.items():
            v = array(d, key, where, ndim=len(shape))
            if v.shape != shape:
                raise ModelFileError(f"{where}.{key}: expected shape {shape}, got {v.shape}")
            parts[key] = v
        return cls(a, f_so, gamma_rad=number(d, "gamma_rad", where), rms_um_s=float(d.get("fit_rms_um_s", 0.0)), **parts)


def fit(alpha_rad, v_um_s, f_hz, gamma_rad: float, a0_um: float) -> RollingMean | None:
    """Least squares of the seven ``stepout`` parameters to drift-free velocities ``v_um_s``
    (N, 2) at commands (``alpha_rad``, ``f_hz``) (N,) on two or more frequency levels; None
    if it fails.  Each level's own ``stepout.fit`` (its global search) starts a fit to every
    level's heading bins at once, and the best of these is kept: the levels see one rig, and
    a dip that one level shows fixes the step-out that the others only hint at."""
    from scipy.optimize import least_squares

    alpha_rad, v_um_s, f_hz = (np.asarray(x, float) for x in (alpha_rad, v_um_s, f_hz))
    levels = np.unique(np.round(f_hz / LEVEL_TOL_HZ) * LEVEL_TOL_HZ)
    if levels.size < 2:
        return None
    groups = [np.abs(f_hz - lv) < LEVEL_TOL_HZ for lv in levels]

    def stacked(bins):
        parts = [stepout.binned(alpha_rad[g], v_um_s[g], bins) for g in groups]
        a = np.concatenate([p[0] for p in parts])
        f = np.concatenate([np.full(p[0].size, lv) for p, lv in zip(parts, levels)])
        return a, f, np.concatenate([p[1] for p in parts]), np.sqrt(np.concatenate([p[2] for p in parts]))[:, None]

    starts = [stepout.fit(alpha_rad[g], v_um_s[g], float(lv), gamma_rad, a0_um) for g, lv in zip(groups, levels)]
    starts = [s for s in starts if s is not None]
    if not starts:
        return None
    lo = np.minimum(*[stepout.bounds(float(lv), a0_um, 0.0)[0] for lv in (levels[0], levels[-1])])
    hi = np.maximum(*[stepout.bounds(float(lv), a0_um, 0.0)[1] for lv in (levels[0], levels[-1])])
    scale = np.array([0.1, 0.3, 0.3, 0.3, 0.1, 0.1, 0.05])
    best = None
    for bins, nfev in ((stepout.COARSE_BINS, 60), (stepout.BINS, 100)):
        a, f, v, w = stacked(bins)

        def resid_batch(p):
            return ((stepout._velocities(p, a, gamma_rad, f) - v) * w).reshape(len(p), -1)

        # the camera rotation's bounds follow each start (stepout.bounds: ±0.5 rad of the data's turn)
        fits = []
        for s in ([best.x] if best is not None else [s.params for s in starts]):
            lo_s, hi_s = lo.copy(), hi.copy()
            lo_s[6], hi_s[6] = s[6] - 0.5, s[6] + 0.5
            try:
                fits.append(least_squares(lambda q: resid_batch(q[None])[0], np.clip(s, lo_s, hi_s),
                                          jac=stepout._forward_jacobian(resid_batch, lo_s, hi_s),
                                          bounds=(lo_s, hi_s), x_scale=scale, max_nfev=nfev))
            except (ValueError, np.linalg.LinAlgError):
                continue
        if not fits:
            return None
        best = min(fits, key=lambda r: r.cost)
    if not np.all(np.isfinite(best.x)):
        return None
    return RollingMean.from_params(best.x, gamma_rad, math.sqrt(2.0 * best.cost / float((w**2).sum())))
