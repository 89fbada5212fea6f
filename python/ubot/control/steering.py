"""Steering: a desired velocity → a field command (α, f), per frame.

``Steering`` is what the loop and the demos call once per frame: eq. 7 (``baseline``) or
eq. 14 (``corrected``), with f fixed (the paper) or setting the speed too (``vary_f``).
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .. import nominal
from ..learn.features import FeatureMap
from ..learn.model import MismatchModel
from .headings import FreeFrequencySolver, HeadingSolver, baseline_frequency, baseline_heading, core_model

VARY_F_RANGE = (0.25, 1.5)  # f within these multiples of f_hz when the loop sets the speed too
SPEED_GRID = 4096


class Steering:
    """Command (α, f) for a desired velocity: eq. 7 (``baseline``) or eq. 14 (``corrected``).

    f is ``f_hz`` (the paper), unless ``vary_f``: then f sets the speed too, which a
    closed loop needs to catch up or wait.  A model with f as input is solved for (α, f)
    by the C++ core; a fixed-f model is scaled by eq. 2, ``v(α, f) = (f/f0)·(v(α, f0) − D̂)
    + D̂``, and minimised over a fine heading grid with the best f for each heading.
    """

    def __init__(self, model: MismatchModel, f_hz: float, method: str, vary_f: bool = False, kappa: float = 0.0):
        """``kappa`` (corrected only): eq. 14's weight of the model's variance, (µm/s)² per (µm/s)²."""
        if not (isinstance(kappa, numbers.Real) and math.isfinite(kappa) and kappa >= 0):
            raise ValueError(f"kappa must be a finite number >= 0, got {kappa!r}")
        if kappa and method != "corrected":
            raise ValueError("kappa weighs the model's variance in eq. 14: method corrected only")
        self.model, self.f_hz, self.method, self.kappa = model, float(f_hz), method, float(kappa)
        self._vary_f_arg = vary_f
        self._build()

    def refresh(self) -> None:
        """Rebuild the solver after the model's weights or drift changed (online learning): they
        go to the C++ core's copy (O(M)) and the solver's tables are rebuilt."""
        if self.model.version != 1 and self.method == "corrected":
            core = core_model(self.model)
            if core is not None:
                self.model.push_to_core(core)
        self._build()

    def _build(self) -> None:
        model, vary_f, method = self.model, self._vary_f_arg, self.method
        self.free_f = model.f_is_input
        self.vary_f = vary_f or self.free_f  # a model with f as input is steered with f
        self.f_range = (VARY_F_RANGE[0] * self.f_hz, VARY_F_RANGE[1] * self.f_hz)
        if self.free_f:
            self.f_range = tuple(float(f) for f in model.f_train_hz)  # where the model has data
        if method == "corrected":
            if self.free_f:
                lo, hi = model.f_train_hz
                self._free = FreeFrequencySolver(model, lo, hi, kappa=self.kappa)
            elif vary_f:
                self._alpha = -np.pi + 2 * np.pi * np.arange(SPEED_GRID) / SPEED_GRID
                if self.kappa:
                    v, sd = model.predict_velocity(self._alpha, self.f_hz, return_std=True)
                    # eq. 2's scaling takes the std with it: κ·s²·σ²(α, f0) at f = s·f0
                    self._var = self.kappa * (sd**2).sum(1)
                else:
                    v, self._var = model.predict_velocity(self._alpha, self.f_hz), 0.0
                self._roll = v - model.drift_hat_um_s
                self._roll2 = (self._roll**2).sum(1) + self._var
            else:
                self._solver = HeadingSolver(model, self.f_hz, kappa=self.kappa)

    def __call__(self, v_des_um_s) -> tuple[float, float]:
        v = np.asarray(v_des_um_s, float).reshape(1, 2)
        if self.method == "baseline":
            f = self.f_hz
            if self.vary_f:
                f = float(np.clip(baseline_frequency(self.model, v)[0], *self.f_range))
            return float(baseline_heading(self.model, v)[0]), f
        if self.free_f:
            a, f = self._free.solve(v)
            return float(a[0]), float(f[0])
        if self.vary_f:
            w = v[0] - self.model.drift_hat_um_s
            s = np.clip((self._roll @ w) / self._roll2, self.f_range[0] / self.f_hz, self.f_range[1] / self.f_hz)
            i = int(np.argmin(((s[:, None] * self._roll - w) ** 2).sum(1) + s * s * self._var))
            return float(self._alpha[i]), float(s[i] * self.f_hz)
        return float(self._solver.solve(v)[0]), self.f_hz

    def velocity(self, alpha_rad: float, f_hz: float) -> np.ndarray:
        """The velocity (2,) µm/s this steering's model predicts for the command (α, f), as
        ``__call__`` inverts it (eq. 7's line, eq. 2's scaling of a fixed-f model, or the model
        with f as input); f = 0 is the field off: the drift alone."""
        m = self.model
        if not f_hz > 0:
            return np.asarray(m.drift_hat_um_s, float).copy()
        if self.method == "baseline":
            return m.predict_parametric(alpha_rad, f_hz)[0]
        if self.free_f:
            return m.predict_velocity(alpha_rad, f_hz)[0]
        drift = np.asarray(m.drift_hat_um_s, float)
        return drift + (f_hz / self.f_hz) * (m.predict_velocity(alpha_rad, self.f_hz)[0] - drift)


def lag_target(v_des_um_s, lag_frames: float) -> np.ndarray:
    """The desired velocity at the moment each frame's command takes effect (``lag_frames``
    later): commands are solved for these.  Linear interpolation; the last value is held."""
    v = np.asarray(v_des_um_s, float)
    if not lag_frames:
        return v
    k = np.clip(np.arange(len(v)) + lag_frames, 0, len(v) - 1)
    return np.column_stack([np.interp(k, np.arange(len(v)), v[:, i]) for i in range(v.shape[1])])


def nominal_model(f_hz: float) -> MismatchModel:
    """Eq. 2 with the nominal a0 and no drift: what to steer with before any learning."""
    return MismatchModel(a0_hat_um=nominal.A0_UM, drift_hat_um_s=np.zeros(2),
                         gamma_rad=math.pi / 2, f_train_hz=(f_hz, f_hz), features=FeatureMap(),
                         axes=None, training={})
