"""Grey-box prior means: physics the GP's axes are learned around (docs/learning.md).

A prior mean is the part of the learned error μ that a model of the rig explains; the GP
learns what remains.  Each kind implements ``PriorMean``:

* ``fit(alpha_rad, v_um_s, f_hz, gamma_rad, a0_um) -> mean | None`` (a classmethod): from
  the sweep's steady rows (the heading in force, the drift-free velocity (N, 2), the
  commands' f, the learning attitude);
* ``error(alpha_rad, f_hz, a0_hat_um) -> (N, 2)``: its share of μ (µm/s), 0 where f = 0;
* ``uncertainty(alpha_rad, f_hz) -> (N, 2, r)``: per axis, r columns whose squares add up
  to the mean's variance (µm²/s²; r = 0 when it has none);
* ``n_params``: what the likelihood's BIC penalty counts;
* ``to_json()`` / ``from_json(d, where)``: the model file's ``prior_mean`` block, whose
  ``kind`` names the implementation (``KINDS``).

The kinds: ``stepout`` (``learn.stepout``: a fixed-f sweep), ``rolling``
(``learn.rolling_mean``: sweeps at several f), and ``fourier_series``
(``learn.fourier_mean``: a version 2 file's step-out mean, kept as its series).  A fixed-f
model evaluates its mean at the learned f (``MismatchModel.prior_error``).
"""
from __future__ import annotations

import importlib
from typing import Protocol

import numpy as np

from .errors import ModelFileError

# kind -> (module, class): a new mean is its module, its test and its line here
KINDS = {
    "stepout": ("stepout", "StepoutMean"),
    "rolling": ("rolling_mean", "RollingMean"),
    "fourier_series": ("fourier_mean", "FourierSeriesMean"),
}


class PriorMean(Protocol):
    kind: str
    n_params: int
    same_f_rows: bool  # fitted to rows whose lag mixes commands of one f only

    def error(self, alpha_rad, f_hz, a0_hat_um: float) -> np.ndarray: ...

    def uncertainty(self, alpha_rad, f_hz) -> np.ndarray: ...

    def to_json(self) -> dict: ...


def kind_class(kind: str):
    """The class of a ``kind`` (``KINDS``)."""
    module, name = KINDS[kind]
    return getattr(importlib.import_module(f"{__package__}.{module}"), name)


def from_json(d, where: str) -> PriorMean:
    """The prior mean of a model file's ``prior_mean`` block."""
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: expected an object")
    kind = d.get("kind")
    if kind not in KINDS:
        raise ModelFileError(f"{where}.kind: unknown prior mean {kind!r} (known: {', '.join(KINDS)})")
    return kind_class(kind).from_json(d, where)


def rolling_share(velocity, alpha_rad, f_hz, a0_hat_um: float) -> np.ndarray:
    """The share of μ of a rolling velocity ``velocity(α, f)`` (N, 2) µm/s: it less the
    paper model's ``â0·f·[cos α, sin α]``, 0 where f = 0 (both physical kinds' ``error``)."""
    a, f = np.broadcast_arrays(np.atleast_1d(np.asarray(alpha_rad, float)), np.asarray(f_hz, float))
    v = velocity(a, f) - a0_hat_um * f[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    return np.where((f > 0)[:, None], v, 0.0)


def variance(mean: PriorMean | None, alpha_rad, f_hz) -> np.ndarray:
    """(N, 2) the mean's variance (µm²/s²), 0 without one."""
    n = np.size(np.atleast_1d(alpha_rad))
    if mean is None:
        return np.zeros((n, 2))
    u = mean.uncertainty(alpha_rad, f_hz)
    return np.square(u).sum(-1) if u.shape[-1] else np.zeros((n, 2))
