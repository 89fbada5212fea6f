"""Controllers that turn a desired velocity into a field command (paper Sec. IV-A).

* ``baseline``: the inverted model, eq. 7: ``α = atan2(v_d − D̂)``, f fixed (or, with
  ``free_f``, ``f = |v_d − D̂| / â0``).
* ``corrected``: the global minimum over α ∈ [−π, π] of eq. 14,
  ``J(α) = |â0·f·[cos α, sin α] + D̂ + μ(α) − v_d|² (+ κ·(σx² + σy²))``.

A bounded local search (``minimize_scalar``) lands in the wrong basin in about one solve
in seven, so the solve brackets every local minimum on a grid much finer than the GP's
length scale, then polishes the best few brackets with Brent's method on the exact GP.
This module holds the pure-Python reference (``backend="python"``); when the C++ core
``ubot._core`` is built, ``HeadingSolver`` uses it (``backend="auto"``/``"core"``), reading
the same model, with the exact GP sums (``path="exact"``) or a Fourier series of them
whose error is measured when the solver is built (``path="fast"``).
"""
from __future__ import annotations

import math

import numpy as np

from .. import HAVE_CORE
from ..learn.model import MismatchModel

DEFAULT_GRID = 1024
N_POLISH = 3
FAST_PATH_MAX_ERROR_UM_S = 1e-9  # path="auto" takes the fast path when its measured error is below this


def wrap_angle(a):
    """Wrap to [−π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def baseline_heading(model: MismatchModel, v_des_um_s) -> np.ndarray:
    """Eq. 7 heading (rad) for each desired velocity (N, 2) µm/s."""
    vd = np.atleast_2d(np.asarray(v_des_um_s, dtype=float)) - model.drift_hat_um_s
    return np.arctan2(vd[:, 1], vd[:, 0])


def baseline_frequency(model: MismatchModel, v_des_um_s) -> np.ndarray:
    """Eq. 7 frequency (Hz) for each desired velocity: ``|v_d − D̂| / â0``."""
    vd = np.atleast_2d(np.asarray(v_des_um_s, dtype=float)) - model.drift_hat_um_s
    return np.linalg.norm(vd, axis=1) / model.a0_hat_um


def cost(model: MismatchModel, alpha_rad, v_des_um_s, f_hz=None, kappa: float = 0.0) -> np.ndarray:
    """Eq. 14's J(α) for one desired velocity at many α (µm²/s²)."""
    alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
    if kappa:
        v, sd = model.predict_velocity(alpha, f_hz, return_std=True)
        return ((v - np.asarray(v_des_um_s)) ** 2).sum(1) + kappa * (sd**2).sum(1)
    v = model.predict_velocity(alpha, f_hz)
    return ((v - np.asarray(v_des_um_s)) ** 2).sum(1)


class HeadingSolver:
    """Global minimiser of eq. 14 for one model and frequency; reuse it across solves.

    The GP mean (and std, if ``kappa``) is tabulated once on ``grid`` headings; each
    solve evaluates J on the table, keeps the ``N_POLISH`` lowest local minima and
    polishes each with bounded Brent within its grid cell pair, on the exact model.
    """

    def __init__(self, model: MismatchModel, f_hz: float | None = None, kappa: float = 0.0, grid: int = DEFAULT_GRID,
                 backend: str = "auto", path: str = "exact"):
        """``path`` (C++ core): ``exact`` the GP sums, ``fast`` their Fourier series (its error
        measured when the solver is built), ``auto`` the series when that error is below
        ``FAST_PATH_MAX_ERROR_UM_S``."""
        self.model = model
        self.f_hz = model.f_fixed_hz if f_hz is None else float(f_hz)
        self.kappa = float(kappa)
        self._core = None
        self.path = "python"
        if backend not in ("auto", "core", "python"):
            raise ValueError(f"unknown backend {backend!r}: use 'auto', 'core' or 'python'")
        if backend != "python":
            core = core_model(model, need_std=self.kappa > 0) if backend == "core" or HAVE_CORE else None
            if core is not None:
                from .. import _core

                if path not in ("exact", "fast", "auto"):
                    raise ValueError(f"unknown path {path!r}: use 'exact', 'fast' or 'auto'")
                exact, fast = _core.HeadingSolver.Path.exact, _core.HeadingSolver.Path.fast
                self._core = _core.HeadingSolver(core, self.f_hz, self.kappa, exact if path == "exact" else fast)
                self.path = "exact" if path == "exact" else "fast"
                # auto: the series only where its measured error is negligible (else the GP sums)
                if path == "auto" and not (self._core.fast_mean_error <= FAST_PATH_MAX_ERROR_UM_S and
                                           (not self.kappa or self._core.fast_var_error <= FAST_PATH_MAX_ERROR_UM_S)):
                    self._core = _core.HeadingSolver(core, self.f_hz, self.kappa, exact)
                    self.path = "exact"
                return
            if backend == "core":
                raise RuntimeError("backend='core' asked for, but ubot._core is not built")
        self.alpha_grid = -np.pi + 2 * np.pi * np.arange(grid) / grid
        self.step = 2 * np.pi / grid
        if self.kappa:
            v, sd = model.predict_velocity(self.alpha_grid, self.f_hz, return_std=True)
            self._penalty = self.kappa * (sd**2).sum(1)
        else:
            v = model.predict_velocity(self.alpha_grid, self.f_hz)
            self._penalty = np.zeros(grid)
        self._v_grid = v

    def _j(self, a: float, vd: np.ndarray) -> float:
        return float(cost(self.model, a, vd, self.f_hz, self.kappa)[0])

    @property
    def backend(self) -> str:
        return "core" if self._core is not None else "python"

    def solve(self, v_des_um_s) -> np.ndarray:
        """Optimal headings (rad, [−π, π)) for desired velocities (N, 2) µm/s."""
        vd_all = np.atleast_2d(np.asarray(v_des_um_s, dtype=float))
        if not np.all(np.isfinite(vd_all)):
            raise ValueError("HeadingSolver.solve: desired velocity is not finite")
        if self._core is not None:
            return self._core.solve(vd_all)[0]
        from scipy.optimize import minimize_scalar

        out = np.empty(len(vd_all))
        for i, vd in enumerate(vd_all):
            j = ((self._v_grid - vd) ** 2).sum(1) + self._penalty
            is_min = (j <= np.roll(j, 1)) & (j <= np.roll(j, -1))
            cands = np.flatnonzero(is_min)
            cands = cands[np.argsort(j[cands])[:N_POLISH]]
            best_a, best_j = self.alpha_grid[cands[0]], j[cands[0]]
            for c in cands:
                a0 = self.alpha_grid[c]
                res = minimize_scalar(
                    self._j, bounds=(a0 - self.step, a0 + self.step), args=(vd,), method="bounded",
                    options={"xatol": 1e-10},
                )
                if res.fun < best_j:
                    best_a, best_j = res.x, res.fun
            out[i] = wrap_angle(best_a)
        return out


def core_model(model: MismatchModel, need_std: bool = False):
    """The C++ core's copy of ``model`` (cached on it), or None without a built core."""
    if not HAVE_CORE:
        return None
    cached = getattr(model, "_core_model", None)
    if cached is None:
        import json

        from .. import _core

        cached = _core.Model.parse(json.dumps(model.to_json()), "<model>")
        model._core_model = cached
    if need_std and not cached.has_std:
        cached.prepare_std()
    return cached


class FreeFrequencySolver:
    """(α, f) jointly, f in [f_min, f_max] (C++ core): the paper's future work.

    The model must have f as an input (learn rows at more than one frequency).  ``kappa``
    weighs the model's latent variance (σx² + σy², (µm/s)²) against the velocity error²,
    as eq. 14's κ: the command trades a little accuracy for where the model is sure.
    """

    def __init__(self, model: MismatchModel, f_min_hz: float, f_max_hz: float, kappa: float = 0.0):
        if not model.f_is_input:
            raise ValueError("free-f solve needs a model trained on learning rows at more than one frequency "
                             f"(this one learned at f = {model.f_fixed_hz:g} Hz only)")
        if not (0 <= f_min_hz < f_max_hz):
            raise ValueError(f"free-f solve: need 0 <= f_min < f_max, got [{f_min_hz:g}, {f_max_hz:g}] Hz")
        if not (math.isfinite(kappa) and kappa >= 0):
            raise ValueError(f"free-f solve: kappa must be >= 0, got {kappa!r}")
        core = core_model(model, need_std=kappa > 0)
        if core is None:
            raise RuntimeError("free-f solve needs the C++ core (ubot._core), which is not built")
        from .. import _core

        self.kappa = float(kappa)
        self._core = _core.FreeFrequencySolver(core, float(f_min_hz), float(f_max_hz), self.kappa)

    def solve(self, v_des_um_s):
        """(alpha rad, f Hz) arrays for desired velocities (N, 2) µm/s."""
        vd = np.atleast_2d(np.asarray(v_des_um_s, dtype=float))
        if not np.all(np.isfinite(vd)):
            raise ValueError("FreeFrequencySolver.solve: desired velocity is not finite")
        alpha, f, _cost, _v, _status = self._core.solve(vd)
        return alpha, f


def corrected_heading(model: MismatchModel, v_des_um_s, f_hz=None, kappa: float = 0.0) -> np.ndarray:
    """Eq. 14 headings (rad) for desired velocities (N, 2) µm/s (one-off solver)."""
    return HeadingSolver(model, f_hz, kappa).solve(v_des_um_s)


def solve(model: MismatchModel, v_des_um_s, method: str = "corrected", f_hz=None, kappa: float = 0.0) -> np.ndarray:
    """Headings (rad) by ``method`` ('baseline' or 'corrected')."""
    if method == "baseline":
        return baseline_heading(model, v_des_um_s)
    if method == "corrected":
        return corrected_heading(model, v_des_um_s, f_hz, kappa)
    raise ValueError(f"unknown method {method!r}: use 'baseline' or 'corrected'")


def solve_batch(model: MismatchModel, v_des_um_s, f_hz, method: str = "corrected", kappa: float = 0.0,
                backend: str = "auto", path: str = "exact") -> np.ndarray:
    """Headings (rad) for desired velocities (N, 2) µm/s at per-row frequencies ``f_hz``
    (N,) Hz: one solver per distinct frequency."""
    vd = np.atleast_2d(np.asarray(v_des_um_s, dtype=float))
    f = np.broadcast_to(np.asarray(f_hz, dtype=float), (len(vd),))
    if method == "baseline":
        return baseline_heading(model, vd)
    if method != "corrected":
        raise ValueError(f"unknown method {method!r}: use 'baseline' or 'corrected'")
    out = np.empty(len(vd))
    for fv in np.unique(f):
        rows = f == fv
        out[rows] = HeadingSolver(model, fv, kappa=kappa, backend=backend, path=path).solve(vd[rows])
    return out
