"""Several bots under one field: a shared rig, one ``RigParams`` per bot, hard-sphere contact.

Every bot feels the same command (α, γ, f).  What the rig does to the field (coil gains,
tilt, camera rotation, drift) is shared; what the bot does with it is its own:

* ``radius_um`` and ``slip``: a0 = 2π·r·slip (µm per turn), and Brownian motion by
  Stokes–Einstein (D ∝ 1/r);
* ``f_stepout_hz``: magnetic torque m·B over rotational drag 8πηr³.  At equal
  magnetisation per volume (m ∝ r³) it does not depend on the size; a bot with less
  magnetic material (a thinner coating) steps out lower.

``bot_rig(shared, bot)`` is one bot's full ``RigParams``: the shared rig's fields with the
bot's radius, slip and step-out, so every single-bot function (``rolling_velocity``, the
twin's plant, the learner) applies per bot unchanged.

Contact: bots are hard spheres on the floor.  After each frame's motion an overlap is
removed along the line of centres, each bot moved in inverse proportion to its drag
(6πηr), i.e. the pair's centre of drag stays put (``resolve_contacts``).

Magnetic dipole–dipole forces between bots are out of scope: docs/multibot.md estimates
the distance below which they matter (~90 µm centre to centre, 3.7 diameters, for the
paper's bots in a 1 mT field).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .env import WORKSPACE_UM, lagged_commands
from .physics import RigParams, drift_at, rolling_velocity


@dataclass(frozen=True)
class BotParams:
    """What one bot brings to a shared rig (µm, Hz; ``slip`` as in ``RigParams``)."""

    radius_um: float = 12.0
    slip: float = 0.047
    f_stepout_hz: float = 21.0

    def validate(self, where: str = "bot") -> None:
        for k in ("radius_um", "slip", "f_stepout_hz"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{where}: {k} must be a finite number > 0, got {v!r}")


def bot_rig(shared: RigParams, bot: BotParams) -> RigParams:
    """One bot's ``RigParams``: the shared rig (field, camera, drift, noise) with the bot's own
    radius, slip and step-out frequency."""
    return replace(shared, radius_um=bot.radius_um, slip=bot.slip, f_stepout_hz=bot.f_stepout_hz)


def default_pair(scale_radius: float = 1.3, scale_stepout: float = 0.5) -> tuple:
    """The benchmark's pair: a 24 µm bot (step-out 25 Hz in a unit circular field, the nominal
    rig's) and one ``scale_radius`` times larger with ``scale_stepout`` times its step-out
    (less magnetic material per volume)."""
    a = BotParams(radius_um=12.0, slip=0.047, f_stepout_hz=25.0)
    b = BotParams(radius_um=12.0 * scale_radius, slip=0.047, f_stepout_hz=25.0 * scale_stepout)
    return a, b


def resolve_contacts(pos_um: np.ndarray, radii_um: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Positions (N, 2) with every overlap of hard spheres removed along the line of centres;
    each bot moves in inverse proportion to its drag (∝ radius).  A few sweeps settle chains."""
    p = np.array(pos_um, dtype=float)
    r = np.asarray(radii_um, float)
    n = len(p)
    for _ in range(iterations):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                d = p[j] - p[i]
                dist = math.hypot(d[0], d[1])
                gap = r[i] + r[j] - dist
                if gap <= 1e-12:
                    continue
                u = d / dist if dist > 1e-12 else np.array([1.0, 0.0])
                wi, wj = r[j] / (r[i] + r[j]), r[i] / (r[i] + r[j])  # the larger drag moves less
                p[i] -= wi * gap * u
                p[j] += wj * gap * u
                moved = True
        if not moved:
            break
    return p


class MultiRollingUbotEnv(gym.Env):
    """N magnetic spheres rolling on glass under one rotating field, filmed from below.

    **Action** ``Box(3)``: ``[alpha, gamma, f]`` (rad, rad, Hz), as ``RollingUbotEnv``; every
    bot feels it.  **Observation** ``Box(2N)``: the camera's positions ``[x0, y0, x1, y1, …]``
    (µm, camera frame, y up), with tracking noise when the rig has it.  **Reward**: 0 (a
    task sets its own).  The episode is truncated after ``max_steps`` frames.

    ``rig``: the shared rig (default ``RigParams.mismatched()``); ``bots``: one
    ``BotParams`` each.  Per frame each bot rolls by its own ``rolling_velocity``, drifts
    with the rig (shared), diffuses by its own Stokes–Einstein D, then contacts are
    resolved as hard spheres.  The command lag of the rig applies to all bots alike.
    ``info``: ``positions_um`` (N, 2) true, ``velocities_um_s`` (N, 2) mean over the frame
    (before contact), ``t_s``, ``contacts`` (pairs in contact after the frame).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, bots=None, rig: RigParams | None = None, dt_s: float = 1.0 / 30.0, f_max_hz: float = 40.0,
                 max_steps: int = 100_000, initial_positions_um=None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: choose one of {', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self.bots = tuple(bots) if bots is not None else default_pair()
        if len(self.bots) < 1:
            raise ValueError("MultiRollingUbotEnv: need at least one bot")
        for i, b in enumerate(self.bots):
            b.validate(f"MultiRollingUbotEnv: bot {i}")
        self.rig = rig or RigParams.mismatched()
        self.rigs = [bot_rig(self.rig, b) for b in self.bots]
        self.radii_um = np.array([b.radius_um for b in self.bots])
        n = len(self.bots)
        if initial_positions_um is None:
            initial_positions_um = [(100.0 * i, 0.0) for i in range(n)]
        self.initial_positions_um = np.asarray(initial_positions_um, dtype=float).reshape(n, 2)
        self.dt_s = float(dt_s)
        self.max_steps = int(max_steps)
        self.action_space = spaces.Box(low=np.array([-math.pi, -math.pi, 0.0]),
                                       high=np.array([math.pi, math.pi, f_max_hz]), dtype=np.float64)
        self.observation_space = spaces.Box(low=-WORKSPACE_UM, high=WORKSPACE_UM, shape=(2 * n,), dtype=np.float64)
        self._scope = None
        self._pos = self.initial_positions_um.copy()
        self._steps = 0
        self._t0_s = 0.0
        self._history = []

    @property
    def n_bots(self) -> int:
        return len(self.bots)

    def _observe(self) -> np.ndarray:
        noise = self.rig.tracking_noise_um
        p = self._pos + (self.np_random.normal(0.0, noise, self._pos.shape) if noise > 0 else 0.0)
        return np.clip(p.ravel(), -WORKSPACE_UM, WORKSPACE_UM)

    def _contacts(self) -> list:
        out = []
        for i in range(self.n_bots):
            for j in range(i + 1, self.n_bots):
                if np.linalg.norm(self._pos[j] - self._pos[i]) <= self.radii_um[i] + self.radii_um[j] + 1e-6:
                    out.append((i, j))
        return out

    def _info(self, vel=None) -> dict:
        return {"positions_um": self._pos.copy(),
                "velocities_um_s": np.zeros_like(self._pos) if vel is None else vel,
                "t_s": self._t0_s + self._steps * self.dt_s, "contacts": self._contacts()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        start = self.initial_positions_um
        if options and "positions_um" in options:
            start = np.asarray(options["positions_um"], dtype=float).reshape(self.n_bots, 2)
        self._pos = resolve_contacts(start, self.radii_um)
        self._steps = 0
        self._t0_s = float(options.get("t_s", 0.0)) if options else 0.0
        self._history = []
        return self._observe(), self._info()

    def _rolling(self, alpha, gamma, f) -> np.ndarray:
        lag = self.rig.command_lag_s / self.dt_s
        if lag <= 0:
            return np.array([rolling_velocity(alpha, gamma, f, r) for r in self.rigs])
        mix = lagged_commands(self._history, (alpha, gamma, f), lag)
        return np.array([sum(w * rolling_velocity(*c, r) for w, c in mix) for r in self.rigs])

    def step(self, action):
        alpha, gamma, f = (float(v) for v in np.asarray(action, dtype=np.float64))
        if not (math.isfinite(alpha) and math.isfinite(gamma) and math.isfinite(f)):
            raise ValueError(f"MultiRollingUbotEnv.step: action {action!r} is not finite")
        f = min(max(f, 0.0), float(self.action_space.high[2]))
        t_mid = self._t0_s + (self._steps + 0.5) * self.dt_s
        vel = self._rolling(alpha, gamma, f) + drift_at(self.rig, t_mid)
        pos = self._pos + vel * self.dt_s
        if self.rig.brownian:
            sigma = np.sqrt(2.0 * np.array([r.diffusion_um2_s for r in self.rigs]) * self.dt_s)
            pos = pos + self.np_random.normal(0.0, 1.0, pos.shape) * sigma[:, None]
        self._pos = resolve_contacts(pos, self.radii_um)
        self._steps += 1
        return self._observe(), 0.0, False, self._steps >= self.max_steps, self._info(vel)

    def render(self):
        """The synthetic microscope's frame (H, W, 3) uint8 with every bot (10× objective)."""
        if self.render_mode is None:
            return None
        from ..vision.calibration import Calibration
        from ..vision.render import Microscope, RenderConfig

        if self._scope is None:
            cal = Calibration.from_objective(10.0)
            cfg = RenderConfig(diameter_px=2 * float(self.radii_um.mean()) / cal.um_per_px)
            c = self.initial_positions_um.mean(0)
            cal = Calibration(um_per_px=cal.um_per_px, origin_px=(cfg.width / 2 - c[0] / cal.um_per_px,
                                                                  cfg.height / 2 + c[1] / cal.um_per_px))
            self._scope = Microscope(cfg, seed=0, calibration=cal)
        gray = self._scope.render_um(self._pos)
        return np.repeat(gray[:, :, None], 3, axis=2)
