"""The feed-forward controllers and the closed loop on them.

* ``Baseline``: eq. 7 on the reference's velocity, f fixed (open loop);
* ``Corrected``: eq. 14's global heading on the learned model, f fixed (open loop),
  aimed at the reference when the command rolls (the model's lag);
* ``Feedback``: ``v = v_ref + K (p_ref − p)`` through eq. 14 with f setting the speed too
  (``Steering(vary_f=True)``), the closed loop of ``ubot run follow``.
"""
from __future__ import annotations

import dataclasses
import math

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


class Feedback(Policy):
    """Closed loop on the learned feed-forward: ``v = v_ref + K (p_ref − p)``, f free in 0.25–1.5 f_hz
    (``vary_f``)."""

    Settings = FeedbackSettings
    name = "feedback"

    def __init__(self, model, **settings):
        super().__init__(model, **settings)
        s = self.settings
        if not (s.gain_per_s >= 0):
            raise PolicyError(f"Feedback: gain_per_s must be >= 0, got {s.gain_per_s!r}")
        if s.method not in ("corrected", "baseline"):
            raise PolicyError(f"Feedback: method must be corrected or baseline, got {s.method!r}")
        self._steer = _steering(self, s.method, vary_f=s.vary_f)

    def _command(self, t_s, p_um):
        v = self.reference.velocity(t_s) + self.settings.gain_per_s * (self.reference_at(t_s) - p_um)
        self.v_des_um_s = v
        return self._steer(v)
