"""A bot's motion between frames: a constant-velocity Kalman filter with a command input.

State ``[x, y, bx, by]`` in px and px per frame.  Between two frames the bot moves by
the commanded velocity ``u`` (px per frame; zero when the command is not known, as in a
plain video) plus ``b``, the part of its velocity the command does not explain (drift,
the rig's mismatch, or, without a command, the whole velocity)::

    p[k+1] = p[k] + u[k] + b[k] + w_p        b[k+1] = b[k] + w_b

with ``w_p`` the centroid's wobble (a lobed bot's centroid moves as it rolls) and ``w_b``
how fast the velocity may change.  A measured centre ``z`` updates it with noise ``r_px``.

The gate a candidate must pass is the innovation's Mahalanobis distance *and* the
physical bound: a bot cannot roll farther than ``max_step_px`` per frame (plus the
centroid's wobble), however uncertain the filter is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np



@dataclass(frozen=True)
class MotionConfig:
    """Noise and bounds of the motion model (px, px per frame).

    r_px: measurement noise of a centre (localisation and wobble), std.
    q_pos_px: per-frame random displacement (wobble), std.
    q_vel_px: per-frame change of the unexplained velocity, std.
    max_step_px: the farthest the bot can roll in one frame (physical bound).
    margin_px: added once to the bound (noise, a lobed bot's centroid wobble).
    gate_sigma: Mahalanobis gate of a candidate, in standard deviations.
    """

    r_px: float = 1.0
    q_pos_px: float = 1.0
    q_vel_px: float = 1.0
    max_step_px: float = 20.0
    margin_px: float = 8.0
    gate_sigma: float = 5.0


class MotionModel:
    """One bot's filter; ``predict(u)`` once per frame, then ``update(z)`` if it was seen.

    The two axes are independent with the same noise, so each is a 2-state filter
    ``(p, b)`` with the same covariance ``[[pp, pb], [pb, bb]]``: plain floats, no matrices
    (this runs for every bot in every frame).
    """

    def __init__(self, xy_px, cfg: MotionConfig):
        self.cfg = cfg
        self.p = [float(xy_px[0]), float(xy_px[1])]
        self.b = [0.0, 0.0]
        v0 = cfg.max_step_px / 2.0  # velocity unknown at first: anything up to the bound
        self.pp, self.pb, self.bb = cfg.r_px**2, 0.0, v0**2
        self.frames_unseen = 0  # predictions since the last update
        self.anchor = np.array(self.p)  # the last measured centre

    @property
    def xy(self) -> np.ndarray:
        return np.array(self.p)

    @property
    def velocity_px(self) -> np.ndarray:
        """The unexplained velocity b (px per frame)."""
        return np.array(self.b)

    def predict(self, u_px=None) -> None:
        """Advance one frame with commanded displacement ``u_px`` (px; None: no command)."""
        ux, uy = (0.0, 0.0) if u_px is None else (float(u_px[0]), float(u_px[1]))
        self.p = [self.p[0] + self.b[0] + ux, self.p[1] + self.b[1] + uy]
        c = self.cfg
        self.pp, self.pb = self.pp + 2.0 * self.pb + self.bb + c.q_pos_px**2, self.pb + self.bb
        self.bb += c.q_vel_px**2
        self.frames_unseen += 1

    def innovation_var(self) -> float:
        """Variance of a measured centre about the prediction, per axis (px²)."""
        return self.pp + self.cfg.r_px**2

    def bound_px(self) -> float:
        """Physical bound on the distance from the last measured centre after
        ``frames_unseen`` frames: ``max_step_px × frames + margin_px``."""
        return self.cfg.max_step_px * max(self.frames_unseen, 1) + self.cfg.margin_px

    def search_radius_px(self) -> float:
        """How far from the prediction a candidate can be and still pass the gate."""
        ahead = math.hypot(self.p[0] - self.anchor[0], self.p[1] - self.anchor[1])
        return min(self.cfg.gate_sigma * math.sqrt(self.innovation_var()), self.bound_px() + ahead)

    def gate(self, z_px) -> tuple[bool, float]:
        """(passes, squared Mahalanobis distance) of a candidate centre."""
        zx, zy = float(z_px[0]), float(z_px[1])
        d2 = ((zx - self.p[0]) ** 2 + (zy - self.p[1]) ** 2) / self.innovation_var()
        physical = math.hypot(zx - self.anchor[0], zy - self.anchor[1]) <= self.bound_px()
        return (d2 <= self.cfg.gate_sigma**2 and physical), d2

    def update(self, z_px) -> None:
        zx, zy = float(z_px[0]), float(z_px[1])
        s = self.innovation_var()
        kp, kb = self.pp / s, self.pb / s
        for i, z in ((0, zx), (1, zy)):
            y = z - self.p[i]
            self.p[i] += kp * y
            self.b[i] += kb * y
        self.pp, self.pb, self.bb = (1.0 - kp) * self.pp, (1.0 - kp) * self.pb, self.bb - kb * self.pb
        # The unexplained velocity cannot exceed what the bot can roll.
        v = math.hypot(*self.b)
        if v > self.cfg.max_step_px:
            self.b = [bi * self.cfg.max_step_px / v for bi in self.b]
        self.frames_unseen = 0
        self.anchor = np.array([zx, zy])

    def hold(self, xy_px) -> None:
        """Stop at ``xy_px`` with no velocity (a bot that left the frame: where it left)."""
        self.p = [float(xy_px[0]), float(xy_px[1])]
        self.b = [0.0, 0.0]
        self.pb, self.bb = 0.0, (self.cfg.max_step_px / 2.0) ** 2
