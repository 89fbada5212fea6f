"""The policy interface: ``from_model``, ``reset(reference, obstacles)``, ``act(t, p)``.

Coordinates: positions and obstacles in the plant's frame (µm, right-handed, y up). A
reference is relative: it is placed so that it starts where the bot is at the first
``act`` (or at ``start_um`` given to ``reset``); its time runs from that first ``act``'s
``t_s``.  After the reference's end a policy commands the coils off (f = 0) and ``done``
is true.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..control import references
from ..control.references import PATH_SHAPES, Reference
from ..io.table import read_table
from ..learn.model import MismatchModel


class PolicyError(ValueError):
    """A setting, reference or obstacle list a policy cannot use; the message names it."""


def load_obstacles(obstacles) -> np.ndarray:
    """Circles (M, 3) ``x_um, y_um, radius_um`` from rows or a CSV file with those columns."""
    if obstacles is None:
        return np.zeros((0, 3))
    if isinstance(obstacles, (str, Path)):
        tab = read_table(obstacles, required=("x_um", "y_um", "radius_um"), error=PolicyError)
        arr = np.column_stack([tab["x_um"], tab["y_um"], tab["radius_um"]])
        where = str(obstacles)
    else:
        arr = np.asarray(obstacles, dtype=float).reshape(-1, 3) if len(obstacles) else np.zeros((0, 3))
        where = "obstacles"
    bad = np.flatnonzero(~np.isfinite(arr).all(1) | (arr[:, 2] < 0)) if len(arr) else []
    if len(bad):
        at = f"line {bad[0] + 2}" if where != "obstacles" else f"row {bad[0] + 1}"  # a file's line: after its header
        raise PolicyError(f"{where}: {at}: an obstacle needs finite x_um, y_um and radius_um >= 0")
    return arr


def as_reference(reference, size_um: float, speed_um_s: float) -> Reference:
    """A ``Reference`` from a built-in name, a CSV path, an (N, 3) ``t_s, x_um, y_um`` array, or one."""
    if isinstance(reference, Reference):
        return reference
    if isinstance(reference, (str, Path)):
        if str(reference) in PATH_SHAPES:
            return references.shape(str(reference), size_um, speed_um_s)
        return references.from_csv(reference)
    arr = np.asarray(reference, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 2:
        raise PolicyError(f"reference: need an (N >= 2, 3) array of t_s, x_um, y_um, got shape {arr.shape}")
    if not np.isfinite(arr).all() or np.any(np.diff(arr[:, 0]) <= 0):
        raise PolicyError("reference: t_s must increase and every value be finite")
    return Reference(arr[:, 0], arr[:, 1:], "<array>")


@dataclasses.dataclass
class PolicySettings:
    """Settings every policy has (units in the names)."""

    f_hz: float = 0.0            # the field frequency (0: the model's own, f_fixed_hz)
    path_size_um: float = 100.0  # size of a built-in reference
    speed_um_s: float = 0.0      # speed of a built-in reference (0: a0_hat · f_hz)
    gamma_rad: float = float("nan")  # field attitude (nan: the model's, the one it learned at)


class Policy:
    """Base of the controllers: a model, a reference, obstacles, and ``act``."""

    Settings = PolicySettings
    name = "policy"

    def __init__(self, model: MismatchModel, **settings):
        known = {f.name for f in dataclasses.fields(self.Settings)}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise PolicyError(f"{type(self).__name__}: unknown setting {unknown[0]!r} (known: {', '.join(sorted(known))})")
        self.model = model
        self.settings = self.Settings(**settings)
        s = self.settings
        if not s.f_hz:
            s.f_hz = float(model.f_fixed_hz)
        if not np.isfinite(s.gamma_rad):
            s.gamma_rad = float(model.gamma_rad)
        for k in ("f_hz", "path_size_um"):
            if not (np.isfinite(getattr(s, k)) and getattr(s, k) > 0):
                raise PolicyError(f"{type(self).__name__}: {k} must be > 0, got {getattr(s, k)!r}")
        if not (np.isfinite(s.speed_um_s) and s.speed_um_s >= 0):
            raise PolicyError(f"{type(self).__name__}: speed_um_s must be >= 0, got {s.speed_um_s!r}")
        self.reference: Reference | None = None
        self.obstacles_um = np.zeros((0, 3))
        self._start = self._t0 = None
        self.done = False
        self.t_ref_s = 0.0
        self.v_des_um_s = np.zeros(2)

    @classmethod
    def from_model(cls, model_path, **settings) -> "Policy":
        """The policy for the model file at ``model_path`` (or a ``MismatchModel``)."""
        model = model_path if isinstance(model_path, MismatchModel) else MismatchModel.load(model_path)
        return cls(model, **settings)

    @property
    def speed_um_s(self) -> float:
        return self.settings.speed_um_s or float(self.model.a0_hat_um * self.settings.f_hz)

    def reset(self, reference, obstacles=(), start_um=None) -> "Policy":
        """A new reference (name, CSV, (N, 3) array) and obstacles ((M, 3) x_um, y_um, radius_um or CSV)."""
        self.reference = as_reference(reference, self.settings.path_size_um, self.speed_um_s)
        self.obstacles_um = load_obstacles(obstacles)
        self._start = None if start_um is None else np.asarray(start_um, float).copy()
        self._t0 = None
        self.done = False
        self._reset()
        return self

    def reference_at(self, t_s: float) -> np.ndarray:
        """Where the bot should be at reference time ``t_s`` (µm, plant frame)."""
        return self._start + self.reference.position(t_s)

    def act(self, t_s: float, position_um) -> tuple:
        """The command (alpha_rad, gamma_rad, f_hz) for the bot at ``position_um`` at time ``t_s``."""
        if self.reference is None:
            raise PolicyError(f"{type(self).__name__}.act: call reset(reference) first")
        p = np.asarray(position_um, dtype=float).reshape(2)
        if not (np.isfinite(p).all() and np.isfinite(t_s)):
            raise PolicyError(f"{type(self).__name__}.act: position {p.tolist()} or time {t_s!r} is not finite")
        if self._t0 is None:
            self._t0 = float(t_s)
            if self._start is None:
                self._start = p.copy()
        t = float(t_s) - self._t0
        self.t_ref_s = t
        if t > self.reference.duration_s:
            self.done = True
            self.v_des_um_s = np.zeros(2)
            return 0.0, self.settings.gamma_rad, 0.0
        self.v_des_um_s = self.reference.velocity(t)  # the velocity asked for (feedback adds its correction)
        a, f = self._command(t, p)
        return float(a), self.settings.gamma_rad, float(f)

    # subclasses
    def _reset(self) -> None:
        pass

    def _command(self, t_s: float, p_um: np.ndarray) -> tuple:
        raise NotImplementedError
