"""The feed-forward controllers and the closed loop on them.

* ``Baseline``: eq. 7 on the reference's velocity, f fixed (open loop);
* ``Corrected``: eq. 14's global heading on the learned model, f fixed (open loop),
  aimed at the reference when the command rolls (the model's lag);
* ``Feedback``: ``v = v_ref + K (p_ref − p)`` through eq. 14 with f setting the speed too
  (``Steering(vary_f=True)``), the closed loop of ``ubot run follow``; on a rig with a lag,
  taken when the command rolls, from where the commands still on their way take the bot
  (a Smith predictor on the model).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..control.steering import Steering
from .base import Policy, PolicyError, PolicySettings


def _steering(policy, method: str, **kw) -> Steering:
    """The policy's ``Steering`` (with its κ, if its settings have one); bad settings are a PolicyError."""
    s = policy.settings
    try:
        return Steering(policy.model, s.f_hz, method, kappa=getattr(s, "kappa", 0.0), **kw)
    except ValueError as e:
        raise PolicyError(f"{type(policy).__name__}: {e}") from None


class Baseline(Policy):
    """Eq. 7, open loop: ``α = atan2(v_ref − D̂)`` at the fixed f."""

    name = "baseline"
    method = "baseline"

    def __init__(self, model, **settings):
        super().__init__(model, **settings)
        self._steer = _steering(self, self.method)  # once: a reset changes the reference, not the model

    def _command(self, t_s, p_um):
        return self._steer(self.reference.velocity(t_s))


@dataclasses.dataclass
class CorrectedSettings(PolicySettings):
    kappa: float = 0.0  # eq. 14's κ: weight of the model's variance ((µm/s)²) against the velocity error²


class Corrected(Baseline):
    """Eq. 14, open loop: the heading whose learned velocity is closest to ``v_ref`` (plus
    κ times the model's variance there), ``v_ref`` taken when the command rolls: the
    model's lag (``lag_s``) after it is sent."""

    Settings = CorrectedSettings
    name = "corrected"
    method = "corrected"

    def _command(self, t_s, p_um):
        # past the reference's end its last velocity holds (as lag_target does): not a stop
        t = min(t_s + self.model.lag_s, max(t_s, math.nextafter(self.reference.duration_s, 0.0)))
        return self._steer(self.reference.velocity(t))


@dataclasses.dataclass
class FeedbackSettings(CorrectedSettings):
    gain_per_s: float = 8.0  # K: position error to velocity (1/s)
    method: str = "corrected"  # the feed-forward inverse: corrected (eq. 14) or baseline (eq. 7)
    vary_f: bool = True  # f sets the speed too (0.25-1.5 f_hz), to catch up or wait
    lag_s: float | None = None  # command-to-motion delay (s) the loop predicts over; None: the model's


class Feedback(Policy):
    """Closed loop on the learned feed-forward: ``v = v_ref + K (p_ref − p)``, f free in 0.25–1.5 f_hz
    (``vary_f``).

    A command sent at t rolls at t + L (the lag, ``lag_s``).  The loop closes on that moment:
    ``v = v_ref(t + L) + K (p_ref(t + L) − p̂(t + L))``, with ``p̂(t + L)`` the measured position
    carried on by the model's velocity for each command already sent and not yet rolled out
    (a Smith predictor).  Without it the delay eats the loop's phase margin: at K = 15/s and
    the workbooks' L ≈ 0.09 s, K·L ≈ 1.4 of its π/2 rad.
    """

    Settings = FeedbackSettings
    name = "feedback"

    def __init__(self, model, **settings):
        super().__init__(model, **settings)
        s = self.settings
        if not (s.gain_per_s >= 0):
            raise PolicyError(f"Feedback: gain_per_s must be >= 0, got {s.gain_per_s!r}")
        if s.method not in ("corrected", "baseline"):
            raise PolicyError(f"Feedback: method must be corrected or baseline, got {s.method!r}")
        self.lag_s = float(model.lag_s if s.lag_s is None else s.lag_s)
        if not (math.isfinite(self.lag_s) and 0 <= self.lag_s <= 2.0):
            raise PolicyError(f"Feedback: lag_s must be in [0, 2] s, got {s.lag_s!r}")
        self._steer = _steering(self, s.method, vary_f=s.vary_f)

    def _reset(self) -> None:
        self._sent = []  # (t_s, predicted velocity µm/s) of the commands sent within the last lag

    def _inverse(self, v_um_s) -> tuple:
        """The command (α, f) for a desired velocity."""
        return self._steer(v_um_s)

    def _velocity(self, alpha_rad: float, f_hz: float) -> np.ndarray:
        """The velocity the loop predicts for a command it sent (µm/s)."""
        return self._steer.velocity(alpha_rad, f_hz)

    def _rolled_on(self, t_s: float, p_um: np.ndarray) -> np.ndarray:
        """Where the commands sent before t (each rolling over [its t + L, the next one's t + L))
        take the bot from ``p_um`` by t + L; before the first one the field is off (drift)."""
        lag = self.lag_s
        # the last command sent before t - L rolls at t: those before it are done
        while len(self._sent) > 1 and self._sent[1][0] + lag <= t_s:
            self._sent.pop(0)
        starts = [t_s] + [ts + lag for ts, _v in self._sent] + [t_s + lag]
        vels = [np.asarray(self.model.drift_hat_um_s, float)] + [v for _ts, v in self._sent]
        p = p_um.copy()
        for k, v in enumerate(vels):
            span = min(starts[k + 1], t_s + lag) - max(starts[k], t_s)
            if span > 0:
                p = p + span * v
        return p

    def _command(self, t_s, p_um):
        if self.lag_s > 0:
            # past the reference's end its last velocity holds (as Corrected's aim does)
            t = min(t_s + self.lag_s, max(t_s, math.nextafter(self.reference.duration_s, 0.0)))
            p_um = self._rolled_on(t_s, p_um)
        else:
            t = t_s
        v = self.reference.velocity(t) + self.settings.gain_per_s * (self.reference_at(t) - p_um)
        self.v_des_um_s = v
        a, f = self._inverse(v)
        if self.lag_s > 0:
            self._sent.append((t_s, self._velocity(a, f)))
        return a, f
