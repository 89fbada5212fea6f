"""Gymnasium environment of one rolling µbot under a rotating field (``ubot/RollingUbot-v0``)."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .physics import RigParams, drift_at, make_rig, nominal_velocity, rolling_velocity

WORKSPACE_UM = 1e6  # observation bound, µm (ubot.io.limits' position range)


def _display_available() -> bool:
    """A screen to show a window on: a desktop OS, or an X / Wayland display on Linux."""
    import os
    import sys

    return sys.platform in ("win32", "darwin") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def lagged_commands(history: list, command: tuple, lag_frames: float) -> list:
    """The commands in force over this frame under a lag of ``lag_frames`` (> 0), with their
    weights: [(1 − δ, c_{k−n}), (δ, c_{k−n−1})] for lag = n + δ; before the first command
    the field is off.  ``history`` (newest last) gets ``command`` and is trimmed in place."""
    history.append(command)
    n = int(math.floor(lag_frames + 1e-12))
    d = lag_frames - n
    off = (0.0, command[1], 0.0)
    ca = history[-1 - n] if n < len(history) else off
    cb = history[-2 - n] if n + 1 < len(history) else off
    del history[: max(0, len(history) - (n + 2))]
    return [(1.0 - d, ca)] + ([(d, cb)] if d > 0 else [])


class RollingUbotEnv(gym.Env):
    """A magnetic sphere rolling on glass, filmed from below, steered by eq. 1's field.

    **Action** ``Box(3)``: ``[alpha, gamma, f]`` — heading α (rad, [−π, π]), attitude γ
    (rad, [−π, π]), rotation frequency f (Hz, [0, f_max_hz]).  The command holds for one
    frame (``dt_s``).

    **Observation** ``Box(4)``: ``[x, y, x_nominal, y_nominal]`` (µm, camera frame,
    right-handed, y up): the camera's position of the bot (with tracking noise when the rig
    has it) and where the nominal model (eq. 2, no drift) says the same commands would have
    put it.  Bounded by ``WORKSPACE_UM`` (a microscope's field is millimetres).

    **Reward**: minus the distance (µm) between the true position and the nominal one, i.e.
    the open-loop tracking error the learned controller exists to shrink; both of what it
    is computed from are observed (the true position through the camera).

    **Rendering** (``render_mode``): ``"rgb_array"`` returns the synthetic microscope's
    frame (4× objective, 1936×1464, the bot where it truly is, as ``ubot.vision.render``
    films it), ``"human"`` shows it in a window (matplotlib, where a display exists).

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

    metadata = {"render_modes": ["rgb_array"] + (["human"] if _display_available() else []), "render_fps": 30}

    def __init__(
        self,
        model_mismatch: bool = True,
        rig: RigParams | None = None,
        rig_seed: int | None = None,
        dt_s: float = 1.0 / 30.0,
        f_max_hz: float = 40.0,
        max_steps: int = 100_000,
        initial_position_um=(0.0, 0.0),
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            why = " ('human' needs a display)" if render_mode == "human" else ""
            raise ValueError(f"render_mode {render_mode!r}: choose one of {', '.join(self.metadata['render_modes'])}{why}")
        self.render_mode = render_mode
        self._scope = self._window = None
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
        self.observation_space = spaces.Box(low=-WORKSPACE_UM, high=WORKSPACE_UM, shape=(4,), dtype=np.float64)
        self._pos = self.initial_position_um.copy()
        self._nom = self.initial_position_um.copy()
        self._steps = 0
        self._t0_s = 0.0
        self._history = []  # past commands (alpha, gamma, f), newest last, for the lag

    @property
    def a0_nominal_um(self) -> float:
        """The a0 (µm per turn) that the nominal model (and so the controller) starts from."""
        return self.nominal_rig.a0_um

    def _camera(self) -> np.ndarray:
        """The camera's position of the bot (µm): the true one plus tracking noise."""
        noise = self.rig.tracking_noise_um
        if noise > 0:
            return self._pos + self.np_random.normal(0.0, noise, 2)
        return self._pos.copy()

    def _observe(self) -> np.ndarray:
        return np.clip(np.concatenate([self._camera(), self._nom]), -WORKSPACE_UM, WORKSPACE_UM)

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
        return sum(w * rolling_velocity(*c, self.rig) for w, c in lagged_commands(self._history, (alpha, gamma, f), lag))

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
        if self.render_mode == "human":
            self.render()
        return self._observe(), reward, False, truncated, self._info(vel)

    # ---------------------------------------------------------------- rendering
    def _frame(self) -> np.ndarray:
        from ..vision.calibration import Calibration
        from ..vision.render import Microscope, RenderConfig

        if self._scope is None:
            cal = Calibration.from_objective(4.0)
            cfg = RenderConfig(diameter_px=2 * self.rig.radius_um / cal.um_per_px)
            c = self.initial_position_um
            cal = Calibration(um_per_px=cal.um_per_px, origin_px=(cfg.width / 2 - c[0] / cal.um_per_px,
                                                                  cfg.height / 2 + c[1] / cal.um_per_px))
            self._scope = Microscope(cfg, seed=0, calibration=cal)
        gray = self._scope.render_um([self._pos])
        return np.repeat(gray[:, :, None], 3, axis=2)

    def render(self):
        """``rgb_array``: the microscope's frame (H, W, 3) uint8; ``human``: shown in a window."""
        if self.render_mode is None:
            return None
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib
        import matplotlib.pyplot as plt

        if self._window is None:
            if matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template"):
                raise RuntimeError("render_mode='human' needs an interactive matplotlib backend (it is "
                                   f"{matplotlib.get_backend()!r}); use render_mode='rgb_array'")
            self._window = plt.figure("ubot/RollingUbot-v0")
            self._image = self._window.gca().imshow(frame)
            self._window.gca().set_axis_off()
        self._image.set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None
