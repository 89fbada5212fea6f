"""The twin's rig: coil drives → coil currents → field B(t) → dipole → rolling.

Where ``ubot.sim.physics`` gives the *mean* velocity of a command, this plant integrates
what the coils actually do, sample by sample, from the duties the firmware outputs:

1. **Bridges and coils**: a coil's drive ``d`` (signed duty, −1…1: mean bridge voltage
   over full scale) drives an R–L coil, ``τ dI/dt = d − I`` (``coil_tau_s``; the 15.6 kHz
   PWM ripple is averaged out by the same inductance).
2. **Helmholtz pairs**: the field along axis a is the mean current of coils 2a and
   2a + 1 (the pair's fields add when it is wired as the firmware build assumes,
   ``UBOT_PAIR_OPPOSED_MASK`` = 0), times the pair's field per current ``rig.coil_gain``;
   the coil frame is tilted from the slide (``rig.coil_tilt_*``).  Field unit: a drive of
   ``unit_drive`` (the amplitude ``ubot run`` commands) gives the unit field in which the
   rig's step-out frequency is ``rig.f_stepout_hz``.
3. **Dipole**: an overdamped magnetic sphere, ``Ω = 2π f_so (m̂ × b)`` (magnetic torque
   over rotational drag, ``b`` in unit fields), ``dm̂/dt = Ω × m̂``.  This is the dynamics
   whose average ``ubot.sim.physics.rolling_velocity`` approximates.  Below step-out
   they agree to 1e-12 µm/s on an ideal field (~0.03 µm/s on the firmware's quantised
   duties).  Above it the free 3-D dipole leaves the field's plane and keeps more speed
   than the planar Adler formula (tests/python/test_twin_plant.py).
4. **Rolling**: no slip on the floor, ``v = slip·r·(Ω × ẑ)``, seen through the inverted
   microscope's mirror and the camera rotation, plus drift and Brownian motion
   (Stokes–Einstein, per frame).

Units: µm, s, rad; positions in the camera frame (y up).  Pure Python floats in the
inner loop: a frame is ~80 samples and numpy's per-call cost would dominate.
"""
from __future__ import annotations

import math

import numpy as np

from ..sim.physics import RigParams, camera_from_slide, drift_at, rotation_matrix

COILS = 6


class CoilPlant:
    """One bot on one rig, advanced through streams of coil drives."""

    def __init__(self, rig: RigParams, unit_drive: float = 0.8, coil_tau_s: float = 1.0e-3,
                 position_um=(0.0, 0.0), seed: int | None = None):
        if not unit_drive > 0:
            raise ValueError("CoilPlant: unit_drive must be > 0")
        if not coil_tau_s > 0:
            raise ValueError("CoilPlant: coil_tau_s must be > 0")
        self.rig = rig
        self.unit_drive = float(unit_drive)
        self.coil_tau_s = float(coil_tau_s)
        self.rng = np.random.default_rng(seed)
        # coil frame → slide frame, with the pair gains and the field unit folded in
        m = rotation_matrix(rig.coil_tilt_axis, rig.coil_tilt_rad) @ np.diag(np.asarray(rig.coil_gain, float))
        self._field_from_axis = (m / self.unit_drive).tolist()
        self._cam = camera_from_slide(rig).tolist()
        self._w_so = 2 * math.pi * rig.f_stepout_hz
        self._roll = rig.radius_um * rig.slip  # µm per rad of rolling
        self.current = [0.0] * COILS
        m0 = self.rng.normal(size=3)
        self.moment = (m0 / np.linalg.norm(m0)).tolist()
        self.position_um = [float(position_um[0]), float(position_um[1])]
        self.t_s: float | None = None  # time of the last sample taken in
        self._last_drive = [0.0] * COILS

    def field(self) -> list:
        """Field now (slide frame, unit fields) from the coil currents."""
        c = self.current
        ax = (0.5 * (c[0] + c[1]), 0.5 * (c[2] + c[3]), 0.5 * (c[4] + c[5]))
        m = self._field_from_axis
        return [m[i][0] * ax[0] + m[i][1] * ax[1] + m[i][2] * ax[2] for i in range(3)]

    def advance(self, t_s, drives) -> None:
        """Take in drive samples: ``t_s`` (n,) sample times, ``drives`` (n, 6).

        Each drive holds from its sample time to the next (the firmware updates the
        compare registers once per synthesis tick); the first sample's interval starts
        at the previous call's last sample.
        """
        t_s = np.asarray(t_s, float).tolist()
        drives = np.asarray(drives, float).tolist()
        tau, w_so, roll = self.coil_tau_s, self._w_so, self._roll
        cam = self._cam
        mx, my, mz = self.moment
        px, py = self.position_um
        cur = self.current
        d_prev = self._last_drive
        t_prev = self.t_s if self.t_s is not None else (t_s[0] if t_s else 0.0)
        for t, d in zip(t_s, drives):
            h = t - t_prev
            if h > 0:
                # currents: exact first-order response to the held drive
                k = math.exp(-h / tau)
                for i in range(COILS):
                    cur[i] = d_prev[i] + (cur[i] - d_prev[i]) * k
                bx, by, bz = self.field()
                # dipole: one midpoint step of dm/dt = Ω × m, Ω = w_so (m × b)
                ox, oy, oz = w_so * (my * bz - mz * by), w_so * (mz * bx - mx * bz), w_so * (mx * by - my * bx)
                hx, hy, hz = mx + 0.5 * h * (oy * mz - oz * my), my + 0.5 * h * (oz * mx - ox * mz), mz + 0.5 * h * (ox * my - oy * mx)
                ox, oy, oz = w_so * (hy * bz - hz * by), w_so * (hz * bx - hx * bz), w_so * (hx * by - hy * bx)
                # rotate m about Ω by |Ω|h (keeps |m| = 1)
                om = math.sqrt(ox * ox + oy * oy + oz * oz)
                if om > 0:
                    ang = om * h
                    ux, uy, uz = ox / om, oy / om, oz / om
                    ca, sa = math.cos(ang), math.sin(ang)
                    dot = ux * mx + uy * my + uz * mz
                    cx, cy, cz = uy * mz - uz * my, uz * mx - ux * mz, ux * my - uy * mx
                    mx, my, mz = (mx * ca + cx * sa + ux * dot * (1 - ca), my * ca + cy * sa + uy * dot * (1 - ca),
                                  mz * ca + cz * sa + uz * dot * (1 - ca))
                    n = math.sqrt(mx * mx + my * my + mz * mz)
                    mx, my, mz = mx / n, my / n, mz / n
                # rolling without slip: v = roll·(Ω × z) = roll·(Ωy, −Ωx), slide → camera
                vx, vy = roll * oy * h, -roll * ox * h
                px += cam[0][0] * vx + cam[0][1] * vy
                py += cam[1][0] * vx + cam[1][1] * vy
            d_prev = d
            t_prev = t
        self.moment = [mx, my, mz]
        self.position_um = [px, py]
        self.current = cur
        self._last_drive = list(d_prev)
        self.t_s = t_prev

    def drift_and_diffuse(self, dt_s: float, t_end_s: float | None = None) -> None:
        """Add the rig's drift and Brownian motion over ``dt_s`` ending at rig time
        ``t_end_s`` (camera frame); a drift that steps and ramps (``drift_change_at_s``) is
        taken at the interval's middle (exact for the ramp)."""
        if dt_s <= 0:
            return
        if t_end_s is not None and math.isfinite(self.rig.drift_change_at_s):
            dx, dy = (float(v) for v in drift_at(self.rig, t_end_s - 0.5 * dt_s))
        else:
            dx, dy = self.rig.drift_um_s
        self.position_um[0] += dx * dt_s
        self.position_um[1] += dy * dt_s
        if self.rig.brownian:
            s = math.sqrt(2.0 * self.rig.diffusion_um2_s * dt_s)
            n = self.rng.normal(0.0, s, 2)
            self.position_um[0] += float(n[0])
            self.position_um[1] += float(n[1])
