"""The mean rolling velocity of a magnetic sphere under eq. 1's rotating field: one pure
function of the rig's physical numbers, shared by the simulator (``sim.physics``, which
holds the frames and ``RigParams``) and the learner's grey-box mean (``learn.stepout``).

The dipole follows the field in the field's plane of rotation and rolls about that
plane's normal; above the step-out frequency its mean rotation rate drops (Adler:
``f − sqrt(f² − f_so²)``), and in an elliptic field the step-out frequency scales as
``b_min² / b_max`` of the ellipse's semi-axes (docs/simulator.md).
"""
from __future__ import annotations

import numpy as np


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
    half_tr, det = 0.5 * (uu + ww), uu * ww - uw**2
    disc = np.sqrt(np.maximum(half_tr**2 - det, 0.0))
    b_max = np.sqrt(np.maximum(half_tr + disc, 0.0))
    b_min = np.sqrt(np.maximum(half_tr - disc, 0.0))
    return np.where(b_max > 0, b_min**2 / np.where(b_max > 0, b_max, 1.0), 0.0)


def rolling_velocity(alpha_rad, gamma_rad, f_hz, a_um: float, f_stepout_hz: float, coil_gain, slide_from_coil,
                     camera_from_slide, amplitude: float = 1.0) -> np.ndarray:
    """Mean rolling velocity (µm/s, camera frame), shape (..., 2), without drift or noise.

    ``a_um``: translation per turn of a synchronous dipole (2π·radius·slip, µm);
    ``f_stepout_hz``: the step-out frequency in a circular unit field; ``coil_gain`` (3,):
    field per commanded unit of each pair; ``slide_from_coil`` (3, 3): the coil frame's
    rotation into the slide's; ``camera_from_slide`` (2, 2): slide-plane vectors to the
    camera frame.  Averaged over a field period.
    """
    alpha, gamma, f = np.broadcast_arrays(
        np.asarray(alpha_rad, float), np.asarray(gamma_rad, float), np.asarray(f_hz, float)
    )
    u, w = field_plane(alpha, gamma, coil_gain, slide_from_coil, amplitude)
    normal = np.cross(u, w)
    nnorm = np.linalg.norm(normal, axis=-1)
    safe = np.where(nnorm > 0, nnorm, 1.0)
    n_hat = normal / safe[..., None]
    f_so = f_stepout_hz * stepout_ratio(u, w)
    f_abs = np.abs(f)
    f_rot = np.where(f_abs <= f_so, f_abs, f_abs - np.sqrt(np.maximum(f_abs**2 - f_so**2, 0.0)))
    f_rot = np.sign(f) * f_rot
    # No-slip rolling about axis n on the floor: v = r·Ω (n × z).
    v_slide = np.stack([n_hat[..., 1], -n_hat[..., 0]], axis=-1)
    v = (a_um * f_rot * (nnorm > 0))[..., None] * v_slide
    return v @ np.asarray(camera_from_slide, float).T
