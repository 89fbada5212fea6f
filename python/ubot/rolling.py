"""The mean rolling velocity of a magnetic sphere under eq. 1's rotating field: one pure
function of the rig's physical numbers, shared by the simulator (``sim.physics``, which
holds the frames and ``RigParams``) and the learner's grey-box mean (``learn.stepout``).

The dipole follows the field in the field's plane of rotation and rolls about that
plane's normal; above the step-out frequency its mean rotation rate drops (Adler:
``f − sqrt(f² − f_so²)``), and in an elliptic field the step-out frequency scales as
``b_min² / b_max`` of the ellipse's semi-axes (docs/simulator.md).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

_TINY = 1e-300  # a divisor's floor where the numerator is 0 too


def field_basis(alpha_rad, gamma_rad):
    """Eq. 1 as ``B(t) = cos(2πft)·u + sin(2πft)·w`` (unit amplitude, coil frame): (u, w),
    each (..., 3)."""
    alpha = np.asarray(alpha_rad, float)
    gamma = np.broadcast_to(np.asarray(gamma_rad, float), alpha.shape)
    u = np.stack([np.cos(gamma) * np.cos(alpha), -np.cos(gamma) * np.sin(alpha), np.sin(gamma)], axis=-1)
    w = np.stack([np.sin(alpha), np.cos(alpha), np.zeros_like(alpha)], axis=-1)
    return u, w


def field_plane(alpha_rad, gamma_rad, coil_gain, slide_from_coil, amplitude: float = 1.0):
    """The field's (u, w) of ``field_basis`` as the coils make it (gains, then the coil
    frame's rotation into the slide's), each (..., 3)."""
    u, w = field_basis(alpha_rad, gamma_rad)
    gain = np.asarray(coil_gain, float)
    tilt = np.asarray(slide_from_coil, float)
    return amplitude * (u * gain) @ tilt.T, amplitude * (w * gain) @ tilt.T


def stepout_ratio(u, w) -> np.ndarray:
    """``b_min² / b_max`` of the field ellipse spanned by (u, w): the step-out frequency
    over a circular unit field's (0 for a degenerate ellipse)."""
    uu, ww, uw = (u * u).sum(-1), (w * w).sum(-1), (u * w).sum(-1)
    return _ellipse_ratio(uu, ww, uw)


def _ellipse_ratio(uu, ww, uw) -> np.ndarray:
    """``stepout_ratio`` from |u|², |w|² and u·w."""
    half_tr = 0.5 * (uu + ww)
    # The eigenvalues' half gap, written so that a circular field gives exactly 0 rather
    # than the rounding of half_tr² − det, which the Adler root amplifies near f = f_so.
    disc = np.hypot(0.5 * (uu - ww), uw)
    b_min_sq = np.maximum(half_tr - disc, 0.0)
    return b_min_sq / np.maximum(np.sqrt(half_tr + disc), _TINY)  # 0 for a degenerate ellipse


class RigNumbers(NamedTuple):
    """The numbers of a rig that ``rolling_velocity`` reads.

    ``a_um``: translation per turn of a synchronous dipole (2π·radius·slip, µm);
    ``f_stepout_hz``: the step-out frequency in a circular unit field; ``coil_gain`` (3,):
    field per commanded unit of each pair; ``slide_from_coil`` (3, 3): the coil frame's
    rotation into the slide's; ``camera_from_slide`` (2, 2): slide-plane vectors to the
    camera frame.  They may carry leading dimensions of their own (a batch of rigs:
    ``a_um`` (P, 1), ``coil_gain`` (P, 1, 3), ...) that broadcast against the headings'.
    """

    a_um: object
    f_stepout_hz: object
    coil_gain: object
    slide_from_coil: object
    camera_from_slide: object


def rolling_velocity(alpha_rad, gamma_rad, f_hz, rig: RigNumbers, amplitude: float = 1.0) -> np.ndarray:
    """Mean rolling velocity (µm/s, camera frame), shape (..., 2), without drift or noise,
    of a rig with the numbers ``rig``, averaged over a field period."""
    a_um, f_stepout_hz, coil_gain, slide_from_coil, camera_from_slide = rig
    # Component by component rather than by (..., 3) stacks, and without np.where: the
    # learner's step-out fit calls this ~1000 times per sweep on ~180 headings, where
    # numpy's per-call overhead dominated.
    alpha, gamma, f = np.asarray(alpha_rad, float), np.asarray(gamma_rad, float), np.asarray(f_hz, float)
    gain = np.asarray(coil_gain, float)[..., None, :]
    m = amplitude * np.asarray(slide_from_coil, float) * gain  # (u·gain) @ tiltᵀ = u @ mᵀ
    m = [[m[..., i, j] for j in range(3)] for i in range(3)]
    ca, sa, cg, sg = np.cos(alpha), np.sin(alpha), np.cos(gamma), np.sin(gamma)
    ucos, usin = cg * ca, cg * sa
    u = [r[0] * ucos - r[1] * usin + r[2] * sg for r in m]
    w = [r[0] * sa + r[1] * ca for r in m]
    nx, ny = u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2]
    nz = u[0] * w[1] - u[1] * w[0]
    nnorm = np.sqrt(nx * nx + ny * ny + nz * nz)
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    uw = u[0] * w[0] + u[1] * w[1] + u[2] * w[2]
    f_so = f_stepout_hz * _ellipse_ratio(uu, ww, uw)
    f_abs = np.abs(f)
    # Adler: synchronous below f_so (the root is 0 there), f − sqrt(f² − f_so²) above
    f_rot = f_abs - np.sqrt(np.maximum(f_abs * f_abs - f_so * f_so, 0.0))
    # No-slip rolling about axis n on the floor: v = r·Ω (n × z); a degenerate field
    # (n = 0) does not roll the bot.
    inv = 1.0 / np.maximum(nnorm, _TINY)
    speed = (a_um * np.sign(f)) * f_rot
    vs_x, vs_y = speed * (ny * inv), -speed * (nx * inv)
    cam = np.asarray(camera_from_slide, float)
    c00, c01, c10, c11 = cam[..., 0, 0], cam[..., 0, 1], cam[..., 1, 0], cam[..., 1, 1]
    return np.stack([c00 * vs_x + c01 * vs_y, c10 * vs_x + c11 * vs_y], axis=-1)
