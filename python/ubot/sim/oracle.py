"""The true plant's best command: what no controller can beat (the simulator knows the rig).

For each desired velocity, the command whose true mean velocity (``true_velocity``: the
rig's rolling and drift, without noise) comes closest to it: over the heading at a fixed
frequency (the paper's setting), or over heading and frequency within a range.  Report
a controller's error beside this ceiling, not only beside the paper's numbers.
"""
from __future__ import annotations

import numpy as np

from .physics import RigParams, drift_at, true_velocity

HEADINGS = 4096  # 1.5 mrad apart: at 35 µm/s the grid costs < 0.03 µm/s
FREQUENCIES = 64


def best_commands(v_des_um_s, rig: RigParams, gamma_rad: float, f_hz: float | None = None,
                  f_range_hz: tuple | None = None) -> tuple:
    """(alpha (N,) rad, f (N,) Hz, miss (N,) µm/s): the true plant's closest command to each
    desired velocity (N, 2) µm/s, at ``f_hz`` or over ``f_range_hz`` = (lo, hi)."""
    vd = np.atleast_2d(np.asarray(v_des_um_s, float))
    alpha = -np.pi + 2 * np.pi * np.arange(HEADINGS) / HEADINGS
    freqs = np.array([f_hz], float) if f_range_hz is None else np.linspace(*f_range_hz, FREQUENCIES)
    a, f = np.meshgrid(alpha, freqs)
    v = true_velocity(a.ravel(), gamma_rad, f.ravel(), rig)  # (G, 2)
    best = np.empty(len(vd), int)
    miss = np.empty(len(vd))
    for i0 in range(0, len(vd), 256):  # bounded memory: 256 × G distances at a time
        d = ((v[None, :, :] - vd[i0:i0 + 256, None, :]) ** 2).sum(-1)
        best[i0:i0 + 256] = np.argmin(d, axis=1)
        miss[i0:i0 + 256] = np.sqrt(d[np.arange(len(d)), best[i0:i0 + 256]])
    return a.ravel()[best], f.ravel()[best], miss


class BestCommand:
    """``best_commands`` one frame at a time, for a loop (the twin's ceiling): the rig's rolling
    velocities over the heading grid at ``f_hz`` are tabled once; a call adds the drift at
    rig time ``t_s`` (the moment the command rolls) and returns the closest heading."""

    def __init__(self, rig: RigParams, gamma_rad: float, f_hz: float):
        self.rig, self.f_hz = rig, float(f_hz)
        self.alpha = -np.pi + 2 * np.pi * np.arange(HEADINGS) / HEADINGS
        self._roll = true_velocity(self.alpha, gamma_rad, np.full(HEADINGS, self.f_hz), rig) - drift_at(rig, 0.0)

    def __call__(self, t_s: float, v_des_um_s) -> tuple:
        """(alpha rad, f Hz): the true plant's closest command to ``v_des_um_s`` (2,) µm/s at ``t_s``."""
        v = self._roll + drift_at(self.rig, t_s)
        k = int(np.argmin(((v - np.asarray(v_des_um_s, float)) ** 2).sum(1)))
        return float(self.alpha[k]), self.f_hz


def reach_um_s(rig: RigParams, gamma_rad: float, f_range_hz: tuple, directions: int = 180) -> float:
    """The true plant's top speed (µm/s) in its weakest direction, f within ``f_range_hz``:
    a reference faster than this leaves every controller behind somewhere, whatever its model."""
    alpha = -np.pi + 2 * np.pi * np.arange(HEADINGS // 4) / (HEADINGS // 4)
    a, f = np.meshgrid(alpha, np.linspace(*f_range_hz, FREQUENCIES // 4))
    v = true_velocity(a.ravel(), gamma_rad, f.ravel(), rig)
    # directions of the velocities, binned; a bin's top speed is what that direction allows
    b = np.floor((np.arctan2(v[:, 1], v[:, 0]) + np.pi) / (2 * np.pi) * directions).astype(int) % directions
    top = np.zeros(directions)
    np.maximum.at(top, b, np.hypot(v[:, 0], v[:, 1]))
    return float(top.min())


def tracking_floor_um(rig: RigParams, dt_s: float) -> float:
    """The rms path error (µm, 2-D) no causal controller can beat on this rig, even one that
    knows the plant exactly: Brownian motion (q = 2·D·dt per axis per frame) seen through
    the tracking noise (r = σ²), the Kalman filter's steady one-step prediction variance
    P = (q + √(q² + 4qr)) / 2 per axis, plus the diffusion over the command lag's frames
    (a command acts that late).  Zero for a rig without noise."""
    q = 2.0 * rig.diffusion_um2_s * dt_s if rig.brownian else 0.0
    r = rig.tracking_noise_um ** 2
    p = 0.5 * (q + np.sqrt(q * q + 4.0 * q * r)) + q * rig.command_lag_s / dt_s
    return float(np.sqrt(2.0 * p))
