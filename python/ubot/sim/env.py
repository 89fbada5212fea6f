"""Gymnasium environment of one rolling µbot under a rotating field (``ubot/RollingUbot-v0``)."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .physics import RigParams, drift_at, make_rig, nominal_velocity, rolling_velocity


class RollingUbotEnv(gym.Env):
    """A magnetic sphere rolling on glass, filmed from below, steered by eq. 1's field.

    **Action** ``Box(3)``: ``[alpha, gamma, f]`` — heading α (rad, [−π, π]), attitude γ
    (rad, [−π, π]), rotation frequency f (Hz, [0, f_max_hz]).  The command holds for one
    frame (``dt_s``).

    **Observation** ``Box(2)``: the camera's position of the bot ``[x, y]`` (µm, camera
    frame, right-handed, y up), with tracking noise when the rig has it.

    **Reward**: minus the distance (µm) between the true position and where the nominal
    model (eq. 2, no drift) says the same commands would have put it, i.e. the open-loop
    tracking error the learned controller exists to shrink.

    **Episode** never terminates; it is truncated after ``max_steps`` frames.

    ``model_mismatch=False`` is the exact nominal model without noise or drift (eq. 2);
    ``model_mismatch=True`` is a rig that is off from it (``rig`` if given, else
    ``RigParams.mismatched()`` or, with ``rig_seed``, a random ``RigParams.sample``).  The
    rig is fixed for the env's life; ``reset(seed=...)`` seeds only the noise.

    With a ``command_lag_s`` rig a command moves the bot that long after it is given: the
    velocity over a frame is the frame-weighted mix of the (lagged) commands in force
    (fractional frames exactly); before the first command the field is off.  A rig whose
    drift changes (``drift_change_at_s``) drifts by rig time ``t_s``, which
    ``reset(options={"t_s": ...})`` sets (default 0) so that separate rollouts share one
    clock.

    ``info``: ``position_um`` (true), ``velocity_um_s`` (true mean velocity over the frame),
    ``nominal_position_um``, ``t_s`` (rig time).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        model_mismatch: bool = True,
        rig: RigParams | None = None,
        rig_seed: int | None = None,
        dt_s: float = 1.0 / 30.0,
        f_max_hz: float = 40.0,
        max_steps: int = 100_000,
        initial_position_um=(0.0, 0.0),
    ):
        if rig is None:
            rig = make_rig("mismatched" if model_mismatch else "nominal", rig_seed if model_mismatch else None)
        self.rig = rig
        self.model_mismatch = model_mismatch
        self.nominal_rig = RigParams.nominal()
        self.dt_s = float(dt_s)
        self.max_steps = int(max_steps)
        self.initial_position_um = np.asarray(initial_position_um, dtype=np.float64)
        self.action_space = spaces.Box(
            low=np.array([-math.pi, -math.pi, 0.0]), high=np.array([math.pi, math.pi, f_max_hz]), dtype=np.float64
        )
        self.observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=(2,), dtype=np.float64)
        self._pos = self.initial_position_um.copy()
        self._nom = self.initial_position_um.copy()
        self._steps = 0
        self._t0_s = 0.0
        self._history = []  # past commands (alpha, gamma, f), newest last, for the lag

    @property
    def a0_nominal_um(self) -> float:
        """The a0 (µm per turn) that the nominal model (and so the controller) starts from."""
        return self.nominal_rig.a0_um

    def _observe(self) -> np.ndarray:
        noise = self.rig.tracking_noise_um
        if noise > 0:
            return self._pos + self.np_random.normal(0.0, noise, 2)
        return self._pos.copy()

    def _info(self, vel=None) -> dict:
        return {
            "position_um": self._pos.copy(),
            "nominal_position_um": self._nom.copy(),
            "velocity_um_s": np.zeros(2) if vel is None else vel,
            "t_s": self._t0_s + self._steps * self.dt_s,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        start = self.initial_position_um
        if options and "position_um" in options:
            start = np.asarray(options["position_um"], dtype=np.float64)
        self._pos = start.copy()
        self._nom = start.copy()
        self._steps = 0
        self._t0_s = float(options.get("t_s", 0.0)) if options else 0.0
        self._history = []
        return self._observe(), self._info()

    def _rolling(self, alpha, gamma, f) -> np.ndarray:
        """Mean rolling velocity over this frame, with the command lag."""
        lag = self.rig.command_lag_s / self.dt_s
        if lag <= 0:
            return rolling_velocity(alpha, gamma, f, self.rig)
        self._history.append((alpha, gamma, f))
        n = int(math.floor(lag + 1e-12))
        d = lag - n
        hist = self._history
        off = (0.0, gamma, 0.0)
        ca = hist[-1 - n] if n < len(hist) else off
        cb = hist[-2 - n] if n + 1 < len(hist) else off
        del hist[: max(0, len(hist) - (n + 2))]
        v = (1.0 - d) * rolling_velocity(*ca, self.rig)
        return v + d * rolling_velocity(*cb, self.rig) if d > 0 else v

    def step(self, action):
        alpha, gamma, f = (float(v) for v in np.asarray(action, dtype=np.float64))
        if not (math.isfinite(alpha) and math.isfinite(gamma) and math.isfinite(f)):
            raise ValueError(f"RollingUbotEnv.step: action {action!r} is not finite")
        f = min(max(f, 0.0), float(self.action_space.high[2]))
        t_mid = self._t0_s + (self._steps + 0.5) * self.dt_s
        vel = self._rolling(alpha, gamma, f) + drift_at(self.rig, t_mid)
        self._pos = self._pos + vel * self.dt_s
        if self.rig.brownian:
            sigma = math.sqrt(2.0 * self.rig.diffusion_um2_s * self.dt_s)
            self._pos = self._pos + self.np_random.normal(0.0, sigma, 2)
        # The nominal model uses sin(γ) for the rolling share of a tilted field, like the rig.
        a0 = self.nominal_rig.a0_um * math.sin(gamma)
        self._nom = self._nom + nominal_velocity(alpha, f, a0) * self.dt_s
        self._steps += 1
        reward = -float(np.linalg.norm(self._pos - self._nom))
        truncated = self._steps >= self.max_steps
        return self._observe(), reward, False, truncated, self._info(vel)
