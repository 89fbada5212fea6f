"""``ubot run goals --bots N --goals FILE``: several bots, one field, each to its own goal.

Program: unless ``--models`` gives one model per bot, idle → heading sweeps at each of
``learn_f`` (both sides of the step-outs) → coils off, and one model per bot is trained on
its own tracked rows of that sweep (``model_robot<k>.json``).  ``ubot.policies.MultiBot``
refuses bots whose models show they cannot be separated (``NotSeparable``: exit 2).  Then
each case of the goals file in turn: goals from where the bots are (``dx_um, dy_um``) or
in the camera frame (``x_um, y_um``); every frame the C++ core re-plans from the tracked
positions; a case ends when every bot is within ``goal_tolerance_um`` or after
``goal_timeout_s``.  Rows of a case have phase ``goals``, its number in ``trial`` and the
bots' goals in ``x_goal, y_goal`` (bot 0) and ``x_goal_robot<k>, y_goal_robot<k>``.

Goals file (CSV): ``robot`` (0-based, the tracker's order: left to right at the first
frame), ``dx_um, dy_um`` or ``x_um, y_um`` (µm, y up), and optionally ``case``.  Every
case names every bot once.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import multilog, runlog
from ..io.table import read_table


class GoalsError(ValueError):
    """A goals file that cannot be used; the message names the file, the row and why."""


def read_goals(path, n_bots: int) -> list:
    """Cases from a goals CSV: a list of dicts ``{"case", "goals_um" (N, 2), "relative"}``."""
    tab = read_table(path, required=("robot",), error=GoalsError)
    rel = "dx_um" in tab and "dy_um" in tab
    if not rel and not ("x_um" in tab and "y_um" in tab):
        raise GoalsError(f"{path}: need columns dx_um, dy_um (from where the bot is) or x_um, y_um (camera frame)")
    xy = np.column_stack([tab["dx_um"], tab["dy_um"]] if rel else [tab["x_um"], tab["y_um"]])
    robot = tab["robot"]
    case = tab.get("case", np.zeros(len(robot)))
    out = []
    for c in np.unique(case):
        rows = np.flatnonzero(case == c)
        ids = robot[rows]
        if sorted(ids.tolist()) != list(range(n_bots)):
            raise GoalsError(f"{path}: row {rows[0] + 2}: case {c:g} names robots {sorted(ids.astype(int).tolist())}, "
                             f"need each of 0..{n_bots - 1} once")
        g = np.empty((n_bots, 2))
        g[ids.astype(int)] = xy[rows]
        out.append({"case": int(c), "goals_um": g, "relative": rel})
    if not out:
        raise GoalsError(f"{path}: no goals")
    return out


def goal_columns(n_bots: int) -> tuple:
    """The goals' columns of a goals run's log: bot 0's ``x_goal, y_goal``, then bot k's."""
    return tuple(f"{a}_goal" + ("" if k == 0 else f"_robot{k}") for k in range(n_bots) for a in ("x", "y"))


def policy(cfg, models):
    from ..policies.multibot import MultiBot

    return MultiBot(models, f_candidates_hz=cfg.goals.learn_f, tolerance_um=cfg.goals.tolerance_um,
                    dt_s=1.0 / cfg.camera.fps, gamma_rad=cfg.rig.gamma_rad)


def learn(s, cfg, out_dir, log_path, say=print) -> list:
    """Idle, the sweep at every learning frequency, coils off; one model per bot (saved)."""
    import warnings

    from ..experiment.schedules import learn_schedule_multi_f
    from ..learn.errors import FitWarning
    from ..learn.train import fit_from_log

    for _ in range(cfg.experiment.idle_steps):
        s.act("idle", 0.0, 0.0)
    sched = learn_schedule_multi_f(cfg.experiment.learn_steps, cfg.goals.learn_f, gamma_rad=cfg.rig.gamma_rad)
    for a, f in zip(sched["alpha"], sched["f"]):
        s.act("learn", float(a), float(f))
    s.act("learn", 0.0, 0.0)  # coils off while the models train
    bots = multilog.split(runlog.read(log_path))
    models = []
    for k, lg in enumerate(bots):
        say(f"training robot {k} on {int(lg.phase_mask('learn').sum())} learn rows of {log_path} ...")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FitWarning)
            m = fit_from_log(lg)
        path = Path(out_dir) / f"model_robot{k}.json"
        m.save(path)
        say(f"model: {path} (a0_hat {m.a0_hat_um:.3f} um, drift_hat {np.round(m.drift_hat_um_s, 3).tolist()} um/s)")
        models.append(m)
    s.source.resync()
    s.grab()
    return models


def run_goals(s, cfg, inputs, out_dir, log_path, say=print) -> dict:
    """The goals program on the loop (``inputs``: the goals, and the policy of given models); returns
    the per-case results."""
    # NotSeparable: the learned models show the bots cannot be told apart
    pol = inputs.goal_policy or policy(cfg, learn(s, cfg, out_dir, log_path, say))
    cases = []
    for case in inputs.goal_cases:
        start = s.positions_um.copy()
        goals = start + case["goals_um"] if case["relative"] else case["goals_um"]
        pol.reset(goals)
        t0 = s.frame.t_s
        extra = {"trial": case["case"]}
        for k in range(cfg.camera.bots):
            sx = "" if k == 0 else f"_robot{k}"
            extra[f"x_goal{sx}"], extra[f"y_goal{sx}"] = goals[k]
        while True:
            a, _g, f = pol.act(s.frame.t_s, s.positions_um)
            if pol.done or s.frame.t_s - t0 > cfg.goals.timeout_s:
                break
            s.act("goals", a, f, **extra)
        res = {"case": case["case"], "reached": bool(pol.done), "time_to_goal_s": s.frame.t_s - t0,
               "goals_um": goals.tolist(), "final_error_um": pol.errors_um(s.positions_um).tolist()}
        truth = getattr(s.frame, "truth_um", None)
        if truth is not None and np.ndim(truth) == 2:
            res["final_true_error_um"] = np.linalg.norm(np.asarray(truth) - goals, axis=1).tolist()
        say(f"case {case['case']}: {'reached' if res['reached'] else 'NOT reached'} in {res['time_to_goal_s']:.1f} s, "
            f"final errors {', '.join(f'{e:.1f}' for e in res['final_error_um'])} um")
        cases.append(res)
        s.act("goals", 0.0, 0.0, **extra)  # coils off between cases
    paths = list(cfg.goals.models) or [str(Path(out_dir) / f"model_robot{k}.json") for k in range(cfg.camera.bots)]
    return {"cases": cases, "models": paths,
            "separability": {f"{i}-{j}": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in d.items()}
                             for (i, j), d in pol.separability.items()}}


def goals_figure(log_path, out_path) -> None:
    """Both paths, the goals and the (α, f) schedule of a goals run, from its log."""
    from ..experiment.multibot_figure import case_figure

    log = runlog.read(log_path)
    rows = log.phase_mask("goals")
    if not rows.any():
        return
    bots = multilog.split(log.select(rows))
    truth = all("x_true" in b.extra for b in bots)
    p = np.stack([np.column_stack([b.extra["x_true"], b.extra["y_true"]] if truth else [b.x, b.y])
                  for b in bots], axis=1)
    sub = log.select(rows)
    last = sub.extra["trial"] == sub.extra["trial"][-1]
    goals = np.array([[sub.extra["x_goal" + ("" if k == 0 else f"_robot{k}")][last][-1],
                       sub.extra["y_goal" + ("" if k == 0 else f"_robot{k}")][last][-1]] for k in range(len(bots))])
    err = np.linalg.norm(p[-1] - goals, axis=1)
    case = {"trace": {"t_s": sub.t, "true_um": p, "alpha_rad": sub.alpha, "f_hz": sub.f},
            "goals": goals, "errors_um": err.tolist(), "reached": True}
    n_cases = len(np.unique(sub.extra["trial"]))
    case_figure(case, out_path, overwrite=False,
                title=f"{n_cases} case(s), {'true' if truth else 'tracked'} paths; goals of the last case")
    return None


def format_goals(res: dict) -> str:
    lines = []
    for c in res["cases"]:
        errs = c.get("final_true_error_um", c["final_error_um"])
        lines.append(f"case {c['case']}: {'reached' if c['reached'] else 'not reached'}, time to goal "
                     f"{c['time_to_goal_s']:.1f} s, final error per bot " + ", ".join(f"{e:.2f}" for e in errs)
                     + (" um (true)" if "final_true_error_um" in c else " um (tracked)"))
    return "\n".join(lines) if lines else "no cases run"


__all__ = ["GoalsError", "format_goals", "goals_figure", "read_goals", "run_goals"]
