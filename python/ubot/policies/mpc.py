"""``Mpc``: the receding-horizon planner of the C++ core (``ubot._core.MpcPlanner``) as a policy.

Per frame: a state estimate (position and a velocity bias, a fixed-gain observer on the
model's own prediction), the reference over the next H frames, the plan re-optimised
from the last one shifted by a frame, its first command applied.  The cost, constraints
and settings are in docs/planner.md.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import HAVE_CORE, _core
from ..control.headings import core_model
from ..control.steering import VARY_F_RANGE
from .base import Policy, PolicyError, PolicySettings


# The planner's own settings have one source, the C++ struct's defaults (cpp_core/include/
# ubot/mpc.hpp), read through the binding; without the core they are None and Mpc refuses.
_CORE_DEFAULTS = _core.MpcSettings() if HAVE_CORE else None


def _core_default(name: str):
    return None if _CORE_DEFAULTS is None else getattr(_CORE_DEFAULTS, name)


@dataclasses.dataclass
class MpcSettings(PolicySettings):
    """The planner's settings (units in the names; their meaning: docs/planner.md and
    mpc.hpp).  Defaults of the fields the core has are the core's (``CORE_FIELDS``)."""

    dt_s: float = _core_default("dt_s")  # frame interval the plan is made in
    horizon_s: float = (None if _CORE_DEFAULTS is None
                        else _CORE_DEFAULTS.horizon * _CORE_DEFAULTS.dt_s)  # look-ahead: H = horizon_s / dt_s frames
    f_min_hz: float = 0.0         # 0: 0.25·f_hz (a fixed-f model) or the model's lowest learned f
    f_max_hz: float = 0.0         # 0: 1.5·f_hz or the model's highest learned f
    df_max_hz: float = _core_default("df_max_hz")
    dalpha_max_rad: float = _core_default("dalpha_max_rad")
    dalpha_max_near_cell_rad: float = _core_default("dalpha_max_near_cell_rad")
    df_max_near_cell_hz: float = _core_default("df_max_near_cell_hz")
    kappa: float = _core_default("kappa")
    w_terminal: float = _core_default("w_terminal")
    w_df: float = _core_default("w_df")
    w_dalpha: float = _core_default("w_dalpha")
    w_obs: float = _core_default("w_obs")
    bot_radius_um: float = _core_default("bot_radius_um")
    n_sigma: float = _core_default("n_sigma")
    position_sigma_um: float = _core_default("position_sigma_um")
    diffusion_um2_s: float = _core_default("diffusion_um2_s")
    velocity_sigma_um_s: float = _core_default("velocity_sigma_um_s")
    iterations: int = _core_default("iterations")
    detours: bool = _core_default("detours")
    global_candidate: bool = _core_default("global_candidate")
    barrier_rate: float = _core_default("barrier_rate")
    barrier_n_sigma: float = _core_default("barrier_n_sigma")
    table: bool = _core_default("table")
    # weight of the measured position against the prediction; None: the steady-state Kalman
    # gain of the model's learned tracking noise and process (Brownian) noise
    observer_position_gain: float | None = None
    observer_bias_gain: float = 0.03     # how fast the velocity bias follows the prediction error
    bias_bins: int = 24           # the bias is a periodic table over the heading (1: one constant bias)
    lag_s: float | None = None    # command-to-motion delay (s); None: the model's (its lag_s)


# copied to the core as they are (f_min_hz and f_max_hz: 0 is resolved first; horizon_s
# becomes frames)
CORE_FIELDS = tuple(f.name for f in dataclasses.fields(MpcSettings)
                    if _CORE_DEFAULTS is not None and hasattr(_CORE_DEFAULTS, f.name)
                    and f.name not in ("f_min_hz", "f_max_hz", "dt_s"))


DEFAULT_POSITION_GAIN = 0.3  # a model without learned noise: the gain of a 24 µm bot at 0.1 µm tracking noise


def observer_gain(model, dt_s: float) -> float:
    """Steady-state Kalman gain of a random walk (the learned process noise q, µm²/s, per
    axis: 2D for Brownian motion) seen through the learned tracking noise σ_p (µm): the
    prior variance P⁻ = (Q + √(Q² + 4QR))/2 with Q = q·dt, R = σ_p², and gain P⁻/(P⁻ + R).
    0.29 for a 24 µm bot at 0.1 µm tracking noise and 30 frames/s, 0.67 for a 2 µm bot."""
    noise = getattr(model, "noise", None) or {}
    q, sp = noise.get("process_um2_s"), noise.get("tracking_um")
    if q is None or sp is None or not (math.isfinite(q) and math.isfinite(sp)) or q < 0 or sp < 0:
        return DEFAULT_POSITION_GAIN
    qd, r = q * dt_s, sp * sp
    if qd + r <= 0:
        return DEFAULT_POSITION_GAIN
    prior = 0.5 * (qd + math.sqrt(qd * qd + 4.0 * qd * r))
    return float(prior / (prior + r))


class Mpc(Policy):
    """Receding-horizon control on the learned model's mean (C++ core), obstacles as circles."""

    Settings = MpcSettings
    name = "mpc"

    def __init__(self, model, **settings):
        super().__init__(model, **settings)
        if not HAVE_CORE:
            raise PolicyError("Mpc needs the C++ core (ubot._core), which is not built")
        s = self.settings
        f_is_input = bool(getattr(model, "f_is_input", False))
        lo, hi = (tuple(float(v) for v in model.f_train_hz) if f_is_input
                  else (VARY_F_RANGE[0] * s.f_hz, VARY_F_RANGE[1] * s.f_hz))
        c = _core.MpcSettings()
        c.horizon = max(1, int(round(s.horizon_s / s.dt_s)))
        c.dt_s = s.dt_s
        c.f_min_hz = s.f_min_hz or lo
        c.f_max_hz = s.f_max_hz or hi
        c.f_model_hz = 0.0 if f_is_input else float(model.f_fixed_hz)
        for k in CORE_FIELDS:
            setattr(c, k, getattr(s, k))
        if not (isinstance(s.bias_bins, int) and 1 <= s.bias_bins <= 4096):
            raise PolicyError(f"Mpc: bias_bins must be an integer in [1, 4096], got {s.bias_bins!r}")
        self.position_gain = (observer_gain(model, s.dt_s) if s.observer_position_gain is None
                              else s.observer_position_gain)
        for k, v in (("observer_position_gain", self.position_gain), ("observer_bias_gain", s.observer_bias_gain)):
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise PolicyError(f"Mpc: {k} must be in [0, 1], got {v!r}")
        self.position_gain = float(self.position_gain)
        try:
            c.validate()
        except ValueError as e:
            raise PolicyError(f"Mpc: {e}") from None
        lag = model.lag_s if s.lag_s is None else s.lag_s
        if not (math.isfinite(lag) and 0 <= lag <= 2.0):
            raise PolicyError(f"Mpc: lag_s must be in [0, 2] s, got {lag!r}")
        # the commands sent but not yet rolling: the plan starts where they will have taken the
        # bot, lag_frames on, a fraction of a frame too (the reference moves on within a frame)
        self.lag_frames = lag / s.dt_s
        c.delay_frames = float(self.lag_frames)
        self.core_settings = c
        self.planner = _core.MpcPlanner(core_model(model, need_std=s.kappa > 0), c)
        self._drift = np.asarray(model.drift_hat_um_s, float)
        self.horizon = c.horizon

    def set_obstacles(self, obstacles) -> None:
        """Replace the obstacles between frames ((M, 3) x_um, y_um, radius_um), e.g. from detection."""
        from .base import load_obstacles

        self.obstacles_um = load_obstacles(obstacles)
        self.planner.set_obstacles(self.obstacles_um)

    def _reset(self) -> None:
        self.planner.set_obstacles(self.obstacles_um)
        self.planner.reset(0.0, 0.0)  # coils off: the first command is free of the rate limits
        self._p_hat = None
        self._bias_tab = np.zeros((self.settings.bias_bins, 2))
        self._last = None  # (t, command) of the previous frame
        self._sent = []    # (alpha, f) of the last ⌈lag_frames⌉ + 1 commands, oldest first
        self.last_cost = math.nan

    def _bins(self, alpha_rad):
        """Table rows and weights of headings (linear interpolation, periodic)."""
        n = self.settings.bias_bins
        t = (np.asarray(alpha_rad, float) + math.pi) / (2 * math.pi) * n
        j0 = np.floor(t).astype(int)
        w = t - j0
        return j0 % n, (j0 + 1) % n, w

    def bias_um_s(self, alpha_rad) -> np.ndarray:
        """The estimated velocity bias (N, 2) µm/s at headings (the model's remaining error)."""
        j0, j1, w = self._bins(np.atleast_1d(alpha_rad))
        return (1 - w)[:, None] * self._bias_tab[j0] + w[:, None] * self._bias_tab[j1]

    def _rolling(self, start: float, end: float) -> list:
        """(share of a frame, alpha, f) of each sent command over [start, end] frames from now
        (a command sent j frames ago rolls over [lag − j, lag − j + 1]); the field before the
        first one: off."""
        out, n = [], len(self._sent)
        for j in range(1, int(math.ceil(self.lag_frames)) + 3):
            span = min(end, self.lag_frames - j + 1) - max(start, self.lag_frames - j)
            if span > 1e-12:
                out.append((span,) + (self._sent[n - j] if j <= n else (0.0, 0.0)))
        return out

    def _velocity(self, a: float, f: float) -> np.ndarray:
        """The model's velocity for a command, with the estimated bias (µm/s)."""
        return (self.planner.eval(a, f)[0] + self.bias_um_s(a)[0]) if f > 0 else self._drift

    def _observe(self, t_s: float, p_um: np.ndarray) -> np.ndarray:
        if self._p_hat is None or self._last is None:
            self._p_hat = p_um.copy()
            return self._p_hat
        dt = max(t_s - self._last[0], 0.0)
        parts = self._rolling(-1.0, 0.0)  # the commands that rolled over the last frame
        pred = self._p_hat + dt * sum(w * self._velocity(a, f) for w, a, f in parts)
        innov = p_um - pred
        s = self.settings
        self._p_hat = pred + self.position_gain * innov
        if dt > 0:
            for w_cmd, a, f in parts:
                j0, j1, w = self._bins(a)
                self._bias_tab[j0] += s.observer_bias_gain * w_cmd * (1 - w) * innov / dt
                self._bias_tab[j1] += s.observer_bias_gain * w_cmd * w * innov / dt
        return self._p_hat

    def _pending(self, p: np.ndarray) -> np.ndarray:
        """Where the commands already sent but not yet rolling (the lag) take the bot from p."""
        dt = self.settings.dt_s
        for w, a, f in self._rolling(0.0, self.lag_frames):
            p = p + w * dt * self._velocity(a, f)
        return p

    def _command(self, t_s, p_um):
        p = self._pending(self._observe(t_s, p_um))
        r = self.reference
        # the plan's first command rolls lag_frames from now: its reference is that much later
        t = t_s + (np.arange(1, self.horizon + 1) + self.lag_frames) * self.settings.dt_s
        tc = np.clip(t, 0.0, r.duration_s)
        ref = self._start + np.column_stack([np.interp(tc + r.t_s[0], r.t_s, r.points_um[:, 0]),
                                             np.interp(tc + r.t_s[0], r.t_s, r.points_um[:, 1])])
        # past the end the plan keeps the last segment's velocity (the run stops there anyway)
        ref += (t - tc)[:, None] * (r.points_um[-1] - r.points_um[-2]) / (r.t_s[-1] - r.t_s[-2])
        if self._last is None:
            bias = np.zeros((1, 2))
        else:  # each step's bias at the heading the last plan, one frame on, has there
            alpha = self.planner.plan[0::2]
            bias = self.bias_um_s(np.append(alpha[1:], alpha[-1]))
        a, f, cost, _it = self.planner.step(p, ref, bias)
        self.last_cost = cost
        self._last = (t_s, a, f)
        self._sent = (self._sent + [(a, f)])[-(int(math.ceil(self.lag_frames)) + 2):]
        return math.remainder(a, 2 * math.pi), f
