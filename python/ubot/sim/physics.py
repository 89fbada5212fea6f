"""Rig physics of a magnetic sphere rolling under a rotating field: pure functions.

Frames (written down once, used everywhere):

* **coil frame**: the axes of the three Helmholtz pairs; eq. 1 of the paper gives the
  commanded field there.
* **slide frame**: the glass slide's plane is z = 0 with z up; on a perfect rig it is the
  coil frame.
* **camera frame**: what positions and velocities are reported in: right-handed, y up,
  µm.  The paper's rig films through an inverted microscope, i.e. from below the slide,
  which mirrors the image; with that mirror (x, y) -> (y, x), heading ``alpha`` of eq. 1
  rolls the bot along ``[cos alpha, sin alpha]`` as eq. 2 says.

The bot is a magnetic dipole following the field in the field's plane of rotation and
rolls without slipping about that plane's normal, scaled by a near-wall rolling
efficiency ``slip`` (translation per turn over 2π·radius), so speed and direction come out
of the field.  Above its step-out frequency the dipole can no longer follow and its mean
rotation rate drops (Adler: ``f - sqrt(f² - f_so²)``).  In an elliptic field the dipole
is weakest where the field is smallest and turns fastest, so the step-out frequency
scales as ``b_min² / b_max`` of the ellipse's semi-axes (exact for a circle; for an
ellipse it is the first-order condition of the overdamped dipole at the minor axis).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import nominal, rolling
from ..rolling import field_basis  # noqa: F401  (part of this module's interface)

BOLTZMANN_J_K = 1.380649e-23


def field_eq1(alpha_rad, gamma_rad, f_hz, t_s):
    """Commanded field of eq. 1 (unit amplitude, coil frame), shape (..., 3)."""
    alpha, gamma, f, t = np.broadcast_arrays(
        np.asarray(alpha_rad, float), np.asarray(gamma_rad, float), np.asarray(f_hz, float), np.asarray(t_s, float)
    )
    c, s = np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)
    return np.stack(
        [
            np.cos(gamma) * np.cos(alpha) * c + np.sin(alpha) * s,
            -np.cos(gamma) * np.sin(alpha) * c + np.cos(alpha) * s,
            np.sin(gamma) * c,
        ],
        axis=-1,
    )


def rotation_matrix(axis, angle_rad) -> np.ndarray:
    """3×3 right-handed rotation about ``axis`` by ``angle_rad``."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1 - math.cos(angle_rad)) * (k @ k)


@dataclass(frozen=True)
class RigParams:
    """Everything that makes one rig and bot roll as they do.

    Lengths µm, velocities µm/s, angles rad, frequencies Hz.  ``nominal()`` is the model
    the controller assumes; ``mismatched()`` a rig that is off from it as real rigs are.
    """

    radius_um: float = nominal.RADIUS_UM
    slip: float = nominal.SLIP  # translation per turn / (2π radius); near-wall rolling is lossy
    f_stepout_hz: float = nominal.F_STEPOUT_HZ  # step-out frequency in a circular unit-amplitude field
    coil_gain: tuple = (1.0, 1.0, 1.0)  # field per commanded unit on the x, y, z pairs
    coil_tilt_rad: float = 0.0  # coil frame tilted from the slide plane ...
    coil_tilt_axis: tuple = (1.0, 0.0, 0.0)  # ... about this axis (slide frame)
    camera_rotation_rad: float = 0.0  # camera frame rotated from the mirrored coil frame
    drift_um_s: tuple = (0.0, 0.0)  # steady flow/drift in the camera frame
    brownian: bool = False
    viscosity_pa_s: float = 1.0e-3  # water at ~20 °C
    temperature_k: float = 293.15
    tracking_noise_um: float = 0.0  # std of the camera's position error per axis
    command_lag_s: float = 0.0  # a command moves the bot this long after it is given (s)
    # drift that changes during a run: from drift_change_at_s (s, rig time) the drift is
    # drift_um_s + drift_step_um_s + drift_ramp_um_s2 * (t - drift_change_at_s)
    drift_change_at_s: float = math.inf
    drift_step_um_s: tuple = (0.0, 0.0)
    drift_ramp_um_s2: tuple = (0.0, 0.0)

    @staticmethod
    def nominal() -> "RigParams":
        return RigParams()

    @staticmethod
    def mismatched() -> "RigParams":
        """The default off-model rig of the simulator (fixed values, documented in docs/simulator.md)."""
        return RigParams(
            slip=0.047,
            f_stepout_hz=21.0,
            coil_gain=(1.0, 0.7, 0.9),
            coil_tilt_rad=0.25,
            coil_tilt_axis=(1.0, 1.0, 0.0),
            camera_rotation_rad=0.12,
            drift_um_s=(1.5, -1.0),
            brownian=True,
            tracking_noise_um=0.1,
        )

    @staticmethod
    def sample(rng: np.random.Generator, scale: float = 1.0) -> "RigParams":
        """A random off-model rig; ``scale`` scales every deviation from nominal."""
        nom = RigParams.nominal()
        g = np.clip(1.0 + scale * rng.normal(0.0, 0.15, 3), 0.4, 1.6)
        g = g / g.max()
        phi = rng.uniform(0, 2 * np.pi)
        return replace(
            nom,
            slip=nom.slip * float(np.clip(1 + scale * rng.normal(0, 0.15), 0.5, 1.5)),
            f_stepout_hz=nom.f_stepout_hz * float(np.clip(1 + scale * rng.normal(0, 0.1), 0.6, 1.4)),
            coil_gain=tuple(float(v) for v in g),
            coil_tilt_rad=float(abs(scale * rng.normal(0, 0.15))),
            coil_tilt_axis=(math.cos(phi), math.sin(phi), 0.0),
            camera_rotation_rad=float(scale * rng.normal(0, 0.1)),
            drift_um_s=tuple(float(v) for v in scale * rng.normal(0, 1.5, 2)),
            brownian=True,
            tracking_noise_um=0.1,
        )

    @property
    def a0_um(self) -> float:
        """Eq. 2's a0 (µm per turn) for an exactly vertical rotating field (γ = π/2)."""
        return 2 * np.pi * self.radius_um * self.slip

    @property
    def diffusion_um2_s(self) -> float:
        """Stokes–Einstein translational diffusion coefficient, µm²/s."""
        d_m2_s = BOLTZMANN_J_K * self.temperature_k / (6 * np.pi * self.viscosity_pa_s * self.radius_um * 1e-6)
        return d_m2_s * 1e12


RIG_KINDS = ("mismatched", "nominal")


def make_rig(kind: str = "mismatched", seed: int | None = None, scale: float = 1.0) -> RigParams:
    """The rig of a simulation or twin: ``RigParams.sample`` from ``seed`` (at ``scale``)
    when a seed is given, else the named fixed rig (``mismatched`` or ``nominal``)."""
    if seed is not None:
        return RigParams.sample(np.random.default_rng(seed), scale)
    if kind == "mismatched":
        return RigParams.mismatched()
    if kind == "nominal":
        return RigParams.nominal()
    raise ValueError(f"unknown rig {kind!r}: choose one of {', '.join(RIG_KINDS)}")


def camera_from_slide(rig: RigParams) -> np.ndarray:
    """2×2 map of slide-plane vectors to the camera frame: mirror, then camera rotation."""
    c, s = math.cos(rig.camera_rotation_rad), math.sin(rig.camera_rotation_rad)
    mirror = np.array([[0.0, 1.0], [1.0, 0.0]])
    return np.array([[c, -s], [s, c]]) @ mirror


def rolling_velocity(alpha_rad, gamma_rad, f_hz, rig: RigParams, amplitude: float = 1.0) -> np.ndarray:
    """Mean rolling velocity (µm/s, camera frame), shape (..., 2), excluding drift and noise.

    Averaged over a field period: the dipole turns once per period about the normal of
    the field's plane while synchronous, slower above step-out.
    """
    tilt = rotation_matrix(rig.coil_tilt_axis, rig.coil_tilt_rad)
    numbers = rolling.RigNumbers(rig.a0_um, rig.f_stepout_hz, rig.coil_gain, tilt, camera_from_slide(rig))
    return rolling.rolling_velocity(alpha_rad, gamma_rad, f_hz, numbers, amplitude)


def nominal_velocity(alpha_rad, f_hz, a0_um: float, drift_um_s=(0.0, 0.0)) -> np.ndarray:
    """Eq. 2: ``a0·f·[cos α, sin α] + D`` (µm/s), shape (..., 2)."""
    alpha, f = np.broadcast_arrays(np.asarray(alpha_rad, float), np.asarray(f_hz, float))
    return a0_um * f[..., None] * np.stack([np.cos(alpha), np.sin(alpha)], axis=-1) + np.asarray(drift_um_s, float)


def drift_at(rig: RigParams, t_s=0.0) -> np.ndarray:
    """The rig's drift (µm/s) at rig time ``t_s`` (s): constant, or stepping then ramping
    from ``drift_change_at_s``; shape (..., 2)."""
    t = np.asarray(t_s, float)
    base = np.broadcast_to(np.asarray(rig.drift_um_s, float), t.shape + (2,))
    if not math.isfinite(rig.drift_change_at_s):
        return base.copy()
    after = (t >= rig.drift_change_at_s)[..., None]
    change = np.asarray(rig.drift_step_um_s, float) + np.asarray(rig.drift_ramp_um_s2, float) * (
        np.maximum(t - rig.drift_change_at_s, 0.0)[..., None])
    return base + np.where(after, change, 0.0)


def true_velocity(alpha_rad, gamma_rad, f_hz, rig: RigParams, t_s=None) -> np.ndarray:
    """Expected velocity of the bot (µm/s): rolling plus drift (at rig time ``t_s`` when the
    drift changes), without Brownian motion and without the command lag."""
    drift = np.asarray(rig.drift_um_s, float) if t_s is None else drift_at(rig, t_s)
    return rolling_velocity(alpha_rad, gamma_rad, f_hz, rig) + drift
