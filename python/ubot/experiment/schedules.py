"""The paper's experimental protocol as command schedules, and rollouts into run logs.

A *schedule* is a dict of equal-length arrays ``alpha`` (rad), ``f`` (Hz), ``gamma``
(rad) and ``phase`` (words): one command per frame.  ``rollout`` plays it on an env and
returns the run log (the command of row k is in force from t[k] to t[k+1]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.headings import wrap_angle
from ..io import runlog

GAMMA_VERTICAL_RAD = math.pi / 2  # the field rotates in a vertical plane: pure rolling
# × f_hz: learning frequencies of a free-f experiment, an eighth of f apart.  The GP only
# interpolates in f between the levels it saw, and a heading's speed bends at its step-out
# frequency: levels a quarter of f apart leave the bend between them (docs/learning.md)
FREE_F_LEARN = (0.5, 0.625, 0.75, 0.875, 1.0, 1.125, 1.25)


@dataclass
class ExperimentSettings:
    """The paper's experiment (Sec. V), shared by ``ubot demo`` and ``ubot run experiment``:
    ``idle_steps`` frames with the field off, a learning sweep of ``learn_steps`` frames
    (``sweeps`` times over [−π, π) at ``f_hz``; with ``free_f``, twice at each of
    ``FREE_F_LEARN`` × ``f_hz``), then ``trials`` baseline and corrected runs of
    ``run_steps`` frames along the heading reference ``reference``."""

    seed: int = 0
    idle_steps: int = 100
    learn_steps: int = 1800
    sweeps: int = 3
    run_steps: int = 300
    trials: int = 1
    reference: str = "circle"
    f_hz: float = 10.0
    free_f: bool = False  # the paper's future work: learn at several f, solve for (α, f)

    def learn_frequencies_hz(self) -> np.ndarray:
        """The frequencies the sweep visits (Hz)."""
        return self.f_hz * np.asarray(FREE_F_LEARN if self.free_f else (1.0,))

    def learn_part(self, gamma_rad: float = GAMMA_VERTICAL_RAD) -> dict:
        """The learning sweep's schedule."""
        if self.free_f:
            return learn_schedule_multi_f(self.learn_steps, self.learn_frequencies_hz(), gamma_rad=gamma_rad)
        return learn_schedule(self.learn_steps, self.f_hz, self.sweeps, gamma_rad)

    def learning_schedule(self, gamma_rad: float = GAMMA_VERTICAL_RAD) -> dict:
        """Idle, then the learning sweep."""
        return concat(idle_schedule(self.idle_steps, gamma_rad), self.learn_part(gamma_rad))


def idle_schedule(n_steps: int = 100, gamma_rad: float = GAMMA_VERTICAL_RAD) -> dict:
    """Field off (f = 0, α = 0): the bot only drifts (estimates D̂, eq. 16)."""
    return {
        "alpha": np.zeros(n_steps),
        "f": np.zeros(n_steps),
        "gamma": np.full(n_steps, gamma_rad),
        "phase": np.full(n_steps, "idle", dtype=object),
    }


def learn_schedule(n_steps: int = 1800, f_hz=10.0, sweeps: int = 3, gamma_rad: float = GAMMA_VERTICAL_RAD,
                   alternate: bool = True) -> dict:
    """α swept over [−π, π) ``sweeps`` times at frequency ``f_hz`` (a number, or an array per step).

    ``alternate``: every other sweep turns the other way (−π → π, then π → −π, …), which
    makes the command lag identifiable: a lag rotates the heading by +ωτ on one sweep and
    −ωτ on the next, which no function of α alone explains (docs/learning.md)."""
    k = np.arange(n_steps)
    phase = sweeps * k / n_steps  # sweeps done so far
    if alternate:
        j = np.floor(phase)
        frac = phase - j
        phase = np.where(j % 2 == 0, frac, 1.0 - frac)
    alpha = wrap_angle(-np.pi + 2 * np.pi * phase)
    return {
        "alpha": alpha,
        "f": np.broadcast_to(np.asarray(f_hz, dtype=float), (n_steps,)).copy(),
        "gamma": np.full(n_steps, gamma_rad),
        "phase": np.full(n_steps, "learn", dtype=object),
    }


def learn_schedule_multi_f(n_steps: int = 3600, f_values_hz=(4.0, 7.0, 10.0, 13.0), sweeps_per_f: int = 2,
                           gamma_rad: float = GAMMA_VERTICAL_RAD) -> dict:
    """α swept at each of several frequencies in turn (trains a model with f as input)."""
    f_values_hz = np.asarray(f_values_hz, dtype=float)
    per = n_steps // len(f_values_hz)
    parts = [learn_schedule(per, f, sweeps_per_f, gamma_rad) for f in f_values_hz]
    return concat(*parts)


def concat(*schedules: dict) -> dict:
    return {k: np.concatenate([s[k] for s in schedules]) for k in ("alpha", "f", "gamma", "phase")}


def command_schedule(alpha_rad, f_hz, phase: str, gamma_rad: float = GAMMA_VERTICAL_RAD, extra: dict | None = None) -> dict:
    alpha = np.asarray(alpha_rad, dtype=float)
    n = len(alpha)
    s = {
        "alpha": alpha,
        "f": np.broadcast_to(np.asarray(f_hz, dtype=float), (n,)).copy(),
        "gamma": np.full(n, gamma_rad),
        "phase": np.full(n, phase, dtype=object),
    }
    if extra:
        s.update({k: np.asarray(v, dtype=float) for k, v in extra.items()})
    return s


def rollout(env, schedule: dict, seed: int | None = None, t0_s: float = 0.0, reset: bool = True,
            observed: bool = True, source: str = "<simulation>", bar=None) -> runlog.RunLog:
    """Play ``schedule`` on ``env``; row k holds the position at the start of command k.

    ``observed=True`` logs the camera's (noisy) position, as a rig would; ``False`` the
    simulator's true position; with ``observed`` the true one is kept in the extra columns
    ``x_true, y_true`` (µm).  A last row at the end time holds the final position and
    the coils-off command (α = 0, f = 0) that a run ends with, in the last phase.
    ``bar`` (a tqdm-like object) is advanced once per command.
    """
    if reset:
        obs, info = env.reset(seed=seed, options={"t_s": t0_s} if t0_s else None)
    else:
        obs, info = env.unwrapped._observe(), env.unwrapped._info()
    obs = obs[:2]  # the camera's position (the observation also holds the nominal one)
    n = len(schedule["alpha"])
    dt = env.unwrapped.dt_s
    xy = np.empty((n + 1, 2))
    truth = np.empty((n + 1, 2))
    for k in range(n):
        xy[k] = obs if observed else info["position_um"]
        truth[k] = info["position_um"]
        obs, _r, _term, _trunc, info = env.step([schedule["alpha"][k], schedule["gamma"][k], schedule["f"][k]])
        obs = obs[:2]
        if bar is not None:
            bar.update()
    xy[n] = obs if observed else info["position_um"]
    truth[n] = info["position_um"]
    off = {"alpha": 0.0, "f": 0.0, "gamma": schedule["gamma"][-1]}
    cols = {k: np.append(np.asarray(v, float), np.nan if k in ("vx_des", "vy_des") else v[-1])
            for k, v in schedule.items() if k not in ("alpha", "f", "gamma", "phase")}
    for k in ("vx_des", "vy_des"):
        if k in cols:
            cols[k][-1] = 0.0
    return runlog.from_columns(
        source=source,
        t=t0_s + dt * np.arange(n + 1),
        x=xy[:, 0],
        y=xy[:, 1],
        alpha=np.append(schedule["alpha"], off["alpha"]),
        f=np.append(schedule["f"], off["f"]),
        gamma=np.append(schedule["gamma"], off["gamma"]),
        phase=np.append(schedule["phase"], schedule["phase"][-1]).astype(object),
        **cols,
        **({"x_true": truth[:, 0], "y_true": truth[:, 1]} if observed else {}),
    )


def simulate_learning(env, idle_steps: int = 100, learn_steps: int = 1800, f_hz: float = 10.0, sweeps: int = 3,
                      f_values_hz=None, seed: int | None = 0, source: str = "<simulation>") -> runlog.RunLog:
    """An idle phase and a learning sweep played on ``env``: a log to train on.

    The sweep runs ``sweeps`` times over [−π, π) at ``f_hz``, or (with ``f_values_hz``)
    twice at each of those frequencies in turn.
    """
    learn = (learn_schedule_multi_f(learn_steps, f_values_hz) if f_values_hz is not None
             else learn_schedule(learn_steps, f_hz, sweeps))
    return rollout(env, concat(idle_schedule(idle_steps), learn), seed=seed, source=source)


def schedule_from_csv(path, phase: str = "run") -> dict:
    """A command schedule from a CSV with ``alpha,f[,gamma,vx_des,vy_des]`` (rad, Hz, µm/s),
    one row per frame, all rows in ``phase``."""
    from ..io.table import read_table

    tab = read_table(path, required=("alpha", "f"))
    n = len(tab["alpha"])
    bad = np.flatnonzero(tab["f"] < 0)
    if bad.size:
        raise ValueError(f"{path}: row {bad[0] + 2}: column 'f' is negative")
    sched = {"alpha": tab["alpha"], "f": tab["f"], "gamma": tab.get("gamma", np.full(n, GAMMA_VERTICAL_RAD)),
             "phase": np.full(n, phase, dtype=object)}
    sched.update({k: tab[k] for k in ("vx_des", "vy_des") if k in tab})
    return sched
