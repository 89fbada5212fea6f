"""``MultiBot``: several bots, one field, each to its own goal (the C++ core's ``MultiBotPlanner``).

Every frame the core solves the minimum-time schedule of commands (α, f) that moves every
bot from where the tracker sees it to its goal on its learned model (a linear program over
a grid of headings × ``f_candidates_hz``, and coils off; docs/multibot.md), and the policy
applies one command of it.  The bots are separable only when their models' speed ratio
differs somewhere by more than the models' uncertainty; ``MultiBot`` refuses them
otherwise (``NotSeparable``: the message says which pair and why)::

    pol = MultiBot.from_models(["model_robot0.json", "model_robot1.json"], f_candidates_hz=(4, 12))
    pol.reset(goals_um=[(50, 120), (-80, 30)])
    alpha, gamma, f = pol.act(t_s, positions_um)      # positions (N, 2) µm, tracker order
    pol.done                                           # every bot within tolerance_um

Positions and goals are in the plant's frame (µm, y up), one row per bot, in the order of
the models.  A command lag (the models' ``lag_s``) is compensated by predicting where the
commands already sent but not yet in effect take the bots (a Smith predictor).
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from .. import HAVE_CORE
from ..control.headings import core_model
from ..learn.model import MismatchModel
from .base import PolicyError


class NotSeparable(PolicyError):
    """The models show that two bots cannot be steered apart (same speed ratio everywhere)."""


@dataclasses.dataclass
class MultiBotSettings:
    f_candidates_hz: tuple = ()   # frequencies a plan may use; (): 5 over the models' common learned range
    headings: int = 120           # heading grid per frequency
    tolerance_um: float = 3.0     # done when every bot is this close to its goal
    dt_s: float = 1.0 / 30.0      # frame interval
    hold_frames: float = 0.5      # keep the last command while the plan gives it this many frames
    allow_off: bool = True        # coils off (the bots drift) may be part of a plan
    n_sigma: float = 3.0          # separability: the ratio must differ by this many model std ...
    separable_tol_um_s: float = 0.5   # ... plus this much (µm/s)
    gamma_rad: float = float("nan")   # field attitude (nan: the first model's)
    lag_compensation: bool = True     # predict the commands in flight (the models' lag_s)


class MultiBot:
    """Steers N bots under one field to N goals with their learned models (C++ core)."""

    Settings = MultiBotSettings
    name = "multibot"

    def __init__(self, models, **settings):
        known = {f.name for f in dataclasses.fields(self.Settings)}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise PolicyError(f"MultiBot: unknown setting {unknown[0]!r} (known: {', '.join(sorted(known))})")
        if not HAVE_CORE:
            raise PolicyError("MultiBot needs the C++ core (ubot._core), which is not built")
        self.models = list(models)
        if len(self.models) < 2:
            raise PolicyError(f"MultiBot: need a model per bot and at least two bots, got {len(self.models)}")
        s = self.settings = self.Settings(**settings)
        if not math.isfinite(s.gamma_rad):
            s.gamma_rad = float(self.models[0].gamma_rad)
        if not (math.isfinite(s.tolerance_um) and s.tolerance_um > 0):
            raise PolicyError(f"MultiBot: tolerance_um must be > 0, got {s.tolerance_um!r}")
        from .. import _core

        c = _core.MultiBotSettings()
        c.f_candidates_hz = [float(f) for f in (s.f_candidates_hz or self.default_frequencies(self.models))]
        for k in ("dt_s", "headings", "allow_off", "hold_frames", "n_sigma", "separable_tol_um_s"):
            setattr(c, k, getattr(s, k))
        try:
            c.validate()
            self.planner = _core.MultiBotPlanner([core_model(m, need_std=True) for m in self.models], c)
        except ValueError as e:
            raise PolicyError(f"MultiBot: {e}") from None
        self.core_settings = c
        self._velocities = self.planner.velocities  # (2N, commands) µm/s: fixed once the grid is built
        self.lag_s = max(float(getattr(m, "lag_s", 0.0) or 0.0) for m in self.models) if s.lag_compensation else 0.0
        self.separability = {}
        for i in range(len(self.models)):
            for j in range(i + 1, len(self.models)):
                sep = self.planner.separability(i, j)
                self.separability[(i, j)] = sep
                if not sep["separable"]:
                    raise NotSeparable(
                        f"bots {i} and {j} cannot be separated: their learned speeds keep one ratio "
                        f"({sep['ratio']:.3f}) at every heading and frequency in {self.f_range_text()} within the "
                        f"models' uncertainty (largest difference {sep['residual_um_s']:.2f} µm/s at "
                        f"f = {sep['f_hz']:g} Hz, model std {sep['std_um_s']:.2f} µm/s): bots that differ neither in "
                        f"step-out frequency nor in their heading mismatch only move together")
        self.goals_um = None
        self.done = False
        self.last = {}

    @staticmethod
    def default_frequencies(models) -> tuple:
        lo = max(float(m.f_train_hz[0]) for m in models)
        hi = min(float(m.f_train_hz[1]) for m in models)
        if not hi > lo:
            lo = hi = min(float(m.f_fixed_hz) for m in models)
        return tuple(np.unique(np.linspace(lo, hi, 5)))

    def f_range_text(self) -> str:
        f = self.core_settings.f_candidates_hz
        return f"{min(f):g}-{max(f):g} Hz" if len(f) > 1 else f"{f[0]:g} Hz"

    @classmethod
    def from_models(cls, model_paths, **settings) -> "MultiBot":
        """The policy for one model file (or ``MismatchModel``) per bot, in the tracker's order."""
        models = [m if isinstance(m, MismatchModel) else MismatchModel.load(m) for m in model_paths]
        return cls(models, **settings)

    @property
    def n_bots(self) -> int:
        return len(self.models)

    def reset(self, goals_um) -> "MultiBot":
        """New goals: (N, 2) µm, one row per bot."""
        g = np.asarray(goals_um, dtype=float)
        if g.shape != (self.n_bots, 2) or not np.isfinite(g).all():
            raise PolicyError(f"MultiBot.reset: need {self.n_bots} finite goals (x_um, y_um), got shape {g.shape}")
        self.goals_um = g.copy()
        self.done = False
        self.planner.reset()
        self._flight = deque()
        self.last = {}
        return self

    def errors_um(self, positions_um) -> np.ndarray:
        return np.linalg.norm(np.asarray(positions_um, float).reshape(self.n_bots, 2) - self.goals_um, axis=1)

    def act(self, t_s: float, positions_um) -> tuple:
        """The command (alpha_rad, gamma_rad, f_hz) for bots at ``positions_um`` (N, 2) µm."""
        if self.goals_um is None:
            raise PolicyError("MultiBot.act: call reset(goals_um) first")
        p = np.asarray(positions_um, dtype=float)
        if p.shape != (self.n_bots, 2) or not (np.isfinite(p).all() and math.isfinite(t_s)):
            raise PolicyError(f"MultiBot.act: need {self.n_bots} finite positions (µm) and a finite time")
        if (self.errors_um(p) <= self.settings.tolerance_um).all():
            self.done = True
            self._flight.clear()
            self.last = {"f_hz": 0.0, "alpha_rad": 0.0, "column": -1}
            return 0.0, self.settings.gamma_rad, 0.0
        self.done = False
        p_pred = p + self._in_flight()
        st = self.planner.step(p_pred, self.goals_um)
        self.last = st
        if self.lag_s > 0:
            self._flight.append(st["column"])
            while len(self._flight) > math.ceil(self.lag_s / self.settings.dt_s):
                self._flight.popleft()
        return float(st["alpha_rad"]), self.settings.gamma_rad, float(st["f_hz"])

    def _in_flight(self) -> np.ndarray:
        """Where the commands sent but not yet in effect take the bots (N, 2) µm."""
        if self.lag_s <= 0 or not self._flight:
            return np.zeros((self.n_bots, 2))
        v = self._velocities
        dt = self.settings.dt_s
        n = len(self._flight)
        out = np.zeros(2 * self.n_bots)
        for k, col in enumerate(self._flight):
            # the newest command is in flight for the whole lag, older ones for what is left of it
            share = min(1.0, max(0.0, self.lag_s / dt - (n - 1 - k)))
            if col >= 0:
                out += share * dt * v[:, col]
        return out.reshape(self.n_bots, 2)
