"""Two bots, one field: learn each bot's model from one sweep, then steer both to
their own goals with ``ubot.policies.MultiBot``; ``ubot bench multibot`` prints the table.

One run (``run``):

1. **Rig and bots**: the shared rig (``RigParams.mismatched()``: coil gains, tilt, camera
   rotation, drift, Brownian motion, tracking noise) and two bots, by default the
   simulator's 24 µm bot (step-out 25 Hz in a unit circular field) and one 30 % larger
   with half its step-out frequency (less magnetic material per volume; at equal
   magnetisation the step-out would not depend on size).  On this rig the field's
   ellipse lowers each step-out by heading: 13.6–20 Hz and 6.8–10 Hz.
2. **Learning**: 100 idle frames, then heading sweeps at each of ``learn_f_hz`` (both
   sides of the step-outs), played once for both bots; each bot's tracked rows train its
   own model (``fit_from_log``: D̂, â0, the GP over (α, f), lag).  The simulator's truth
   is not used from here on.
3. **Cases**: the bots start 100 µm apart (the second in a random direction from the
   first), each gets a goal drawn uniformly within ``goal_radius_um`` of its start (goals
   at least two diameters apart); ``MultiBot`` re-plans every frame from the tracked
   positions until both are within ``arrive_um`` (tracked) or ``max_time_s`` passes.  A
   case succeeds when both *true* positions end within ``success_um`` of their goals.
   Beside each case: the true plant's minimum time (the same LP on the true velocities:
   what no controller can beat on this grid).  ``rig_seed``: a random shared rig
   (``RigParams.sample``) instead of the fixed mismatched one.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io import runlog
from ..io.files import atomic_write_text, check_outputs
from . import schedules

LEARN_F_HZ = (4.0, 12.0)
HEADER = ("case", "success", "time_to_goal_s", "oracle_time_s", "error_bot0_um", "error_bot1_um", "contacts")


def learning_schedule(idle_steps: int = 100, learn_steps: int = 2400, learn_f_hz=LEARN_F_HZ) -> dict:
    """Idle, then two alternating heading sweeps at each learning frequency (Hz)."""
    return schedules.concat(schedules.idle_schedule(idle_steps),
                            schedules.learn_schedule_multi_f(learn_steps, learn_f_hz))


def rollout_bots(env, schedule: dict, seed: int | None = 0, reset: bool = True, positions_um=None) -> list:
    """Play ``schedule`` on a ``MultiRollingUbotEnv``: one run log per bot (tracked positions,
    the true ones in ``x_true, y_true``), rows as ``schedules.rollout`` writes them."""
    if reset:
        obs, info = env.reset(seed=seed, options={"positions_um": positions_um} if positions_um is not None else None)
    else:
        obs, info = env._observe(), env._info()
    n, nb = len(schedule["alpha"]), env.n_bots
    xy, truth = np.empty((n + 1, nb, 2)), np.empty((n + 1, nb, 2))
    t0 = info["t_s"]
    for k in range(n):
        xy[k], truth[k] = obs.reshape(nb, 2), info["positions_um"]
        obs, _r, _te, _tr, info = env.step([schedule["alpha"][k], schedule["gamma"][k], schedule["f"][k]])
    xy[n], truth[n] = obs.reshape(nb, 2), info["positions_um"]
    cols = {"t": t0 + env.dt_s * np.arange(n + 1), "alpha": np.append(schedule["alpha"], 0.0),
            "f": np.append(schedule["f"], 0.0), "gamma": np.append(schedule["gamma"], schedule["gamma"][-1]),
            "phase": np.append(schedule["phase"], schedule["phase"][-1]).astype(object)}
    return [runlog.from_columns(source=f"<simulation bot {b}>", x=xy[:, b, 0], y=xy[:, b, 1],
                                x_true=truth[:, b, 0], y_true=truth[:, b, 1], **cols) for b in range(nb)]


def learn_models(env, seed: int = 0, idle_steps: int = 100, learn_steps: int = 2400, learn_f_hz=LEARN_F_HZ,
                 positions_um=None) -> tuple:
    """(models, logs): one learning phase for every bot of ``env``, one model per bot."""
    import warnings

    from ..learn.errors import FitWarning
    from ..learn.train import fit_from_log

    logs = rollout_bots(env, learning_schedule(idle_steps, learn_steps, learn_f_hz), seed=seed,
                        positions_um=positions_um)
    with warnings.catch_warnings():
        # Expected here: the larger bot steps out at 12 Hz in some headings (that is what makes
        # the pair separable), so its error at 4 and 12 Hz is unrelated and its f length scale
        # ends on the lower bound.  The model at the two frequencies the planner uses is sound.
        warnings.simplefilter("ignore", FitWarning)
        models = [fit_from_log(lg) for lg in logs]
    return models, logs


def draw_case(rng: np.random.Generator, radii_um, spacing_um: float = 100.0, goal_radius_um: float = 200.0) -> tuple:
    """(starts (2, 2), goals (2, 2)) µm: bot 1 ``spacing_um`` from bot 0, goals uniform in a disc
    of ``goal_radius_um`` around each start, at least two diameters apart."""
    phi = rng.uniform(0, 2 * np.pi)
    starts = np.array([[0.0, 0.0], [spacing_um * math.cos(phi), spacing_um * math.sin(phi)]])
    while True:
        r = goal_radius_um * np.sqrt(rng.uniform(size=2))
        th = rng.uniform(0, 2 * np.pi, 2)
        goals = starts + np.column_stack([r * np.cos(th), r * np.sin(th)])
        if np.linalg.norm(goals[0] - goals[1]) >= 2 * sum(radii_um):
            return starts, goals


def true_grid_velocities(env, planner) -> np.ndarray:
    """The true mean velocities (2N, M) of the planner's grid commands (what the models estimate)."""
    from ..sim.physics import drift_at, rolling_velocity

    a, f = np.asarray(planner.alpha_grid), np.asarray(planner.f_grid)
    drift = drift_at(env.rig, 0.0)
    rows = [(rolling_velocity(a, np.pi / 2, f, r) + drift).T for r in env.rigs]
    return np.vstack(rows)


def run_case(env, policy, starts, goals, seed: int, max_time_s: float = 240.0, success_um: float = 5.0,
             record: bool = False) -> dict:
    """One case: from ``starts`` to ``goals`` under ``policy`` on ``env``; metrics (and the trace)."""
    obs, info = env.reset(seed=seed, options={"positions_um": starts})
    policy.reset(goals)
    n_max = int(round(max_time_s / env.dt_s))
    trace = {"t_s": [], "true_um": [], "alpha_rad": [], "f_hz": []}
    contacts = 0
    t = 0.0
    closest = math.inf  # the bots' closest centre-to-centre distance (µm; dipole forces, docs/multibot.md)
    for _k in range(n_max):
        closest = min(closest, float(np.linalg.norm(np.diff(info["positions_um"], axis=0))))
        t = info["t_s"]
        a, g, f = policy.act(t, obs.reshape(env.n_bots, 2))
        if record:
            trace["t_s"].append(t)
            trace["true_um"].append(info["positions_um"])
            trace["alpha_rad"].append(a)
            trace["f_hz"].append(f)
        if policy.done:
            break
        obs, _r, _te, _tr, info = env.step([a, g, f])
        contacts += bool(info["contacts"])
    err = np.linalg.norm(info["positions_um"] - goals, axis=1)
    out = {"reached": bool(policy.done), "time_to_goal_s": t if policy.done else math.nan,
           "errors_um": err.tolist(), "success": bool(policy.done and (err <= success_um).all()),
           "contact_frames": contacts, "closest_um": closest}
    if record:
        out["trace"] = {k: np.asarray(v) for k, v in trace.items()}
    return out


@dataclass(frozen=True)
class BenchSettings:
    """The multi-bot benchmark's cases (``run``; units in the names)."""

    cases: int = 50
    seed: int = 0
    bots: tuple | None = None  # the bots' BotParams (None: sim.multi.default_pair())
    learn_steps: int = 2400
    learn_f_hz: tuple = LEARN_F_HZ
    goal_radius_um: float = 200.0  # goals within this of the start
    spacing_um: float = 100.0      # the bots start this far apart along x
    max_time_s: float = 240.0
    success_um: float = 5.0        # a case succeeds with every bot this close
    arrive_um: float = 3.0         # the policy's tolerance
    rig_seed: int | None = None    # a random off-model rig (None: the mismatched rig)


def run(settings: BenchSettings = BenchSettings(), out_dir=None, force: bool = False, progress: bool = True,
        say=print, figure: bool = True, **policy_settings) -> dict:
    """The multi-bot benchmark; prints the table, writes ``multibot.json`` (and a figure of the
    first case) to ``out_dir`` when given.  Returns the result dict."""
    from tqdm import tqdm

    s = settings
    cases, seed, learn_f_hz, spacing_um = s.cases, s.seed, s.learn_f_hz, s.spacing_um

    from .. import _core
    from ..policies.multibot import MultiBot
    from ..sim.multi import MultiRollingUbotEnv, default_pair

    out = Path(out_dir) if out_dir else None
    if out is not None:
        check_outputs([out / "multibot.json"] + ([out / "multibot.png"] if figure else []), force)
    bots = tuple(s.bots) if s.bots is not None else default_pair()
    from ..sim.physics import make_rig

    env = MultiRollingUbotEnv(bots=bots, rig=make_rig("mismatched", s.rig_seed),
                              initial_positions_um=[(0.0, 0.0), (spacing_um, 0.0)])
    bar = tqdm(total=cases + 1, desc="ubot bench multibot", unit="case", disable=True if not progress else None)
    bar.set_postfix_str("learning")
    models, _logs = learn_models(env, seed=seed, learn_steps=s.learn_steps, learn_f_hz=learn_f_hz)
    bar.update()
    policy = MultiBot(models, f_candidates_hz=tuple(learn_f_hz), tolerance_um=s.arrive_um, dt_s=env.dt_s,
                      **policy_settings)
    v_true = true_grid_velocities(env, policy.planner)
    rng = np.random.default_rng(seed + 1)
    rows, first = [], None
    for c in range(cases):
        starts, goals = draw_case(rng, env.radii_um, spacing_um, s.goal_radius_um)
        d = (goals - starts).ravel()
        _x, ok, oracle, _res, _piv = _core.solve_min_sum_lp(v_true, d)
        _x, ok_m, planned, _res, _piv = _core.solve_min_sum_lp(np.asarray(policy.planner.velocities), d)
        r = run_case(env, policy, starts, goals, seed=seed + 100 + c, max_time_s=s.max_time_s, success_um=s.success_um,
                     record=figure and c == 0)
        if c == 0:
            first = dict(r, starts=starts, goals=goals)
        rows.append({"case": c, "starts_um": starts.tolist(), "goals_um": goals.tolist(),
                     "oracle_time_s": oracle if ok else math.nan, "planned_time_s": planned if ok_m else math.nan,
                     **{k: v for k, v in r.items() if k != "trace"}})
        bar.update()
        bar.set_postfix_str(f"{sum(x['success'] for x in rows)}/{len(rows)} reached")
    bar.close()
    result = summarise(rows, models, policy, bots, s.success_um)
    result["rig_seed"] = s.rig_seed
    say(format_table(result))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "multibot.json", json.dumps(result, indent=2, default=float) + "\n", overwrite=force)
        if figure and first is not None:
            from .multibot_figure import case_figure

            case_figure(first, out / "multibot.png", overwrite=force)
            result["figure"] = str(out / "multibot.png")
    return result


def summarise(rows: list, models, policy, bots, success_um: float) -> dict:
    ok = [r for r in rows if r["success"]]
    t = np.array([r["time_to_goal_s"] for r in ok]) if ok else np.array([math.nan])
    ratio = float(np.mean([r["time_to_goal_s"] / r["oracle_time_s"] for r in ok])) if ok else math.nan
    failed = [r for r in rows if not r["success"]]
    return {
        "cases": len(rows), "successes": len(ok), "success_rate": len(ok) / max(1, len(rows)),
        "success_um": success_um,
        "median_time_to_goal_s": float(np.median(t)), "p90_time_to_goal_s": float(np.percentile(t, 90)),
        "median_oracle_time_s": float(np.nanmedian([r["oracle_time_s"] for r in rows])),
        "mean_time_over_oracle": ratio,
        "median_final_error_um": [float(np.median([r["errors_um"][b] for r in rows])) for b in range(2)],
        "cases_with_contact": int(sum(r["contact_frames"] > 0 for r in rows)),
        "median_closest_um": float(np.median([r["closest_um"] for r in rows])),
        "cases_closer_than_90_um": int(sum(r["closest_um"] < 90.0 for r in rows)),
        "failed": [{k: r[k] for k in ("case", "reached", "errors_um", "contact_frames", "oracle_time_s")} for r in failed],
        "bots": [{"radius_um": b.radius_um, "slip": b.slip, "f_stepout_hz": b.f_stepout_hz} for b in bots],
        "models": [{"a0_hat_um": m.a0_hat_um, "drift_hat_um_s": list(m.drift_hat_um_s), "lag_s": m.lag_s}
                   for m in models],
        "separability": {f"{i}-{j}": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in s.items()}
                         for (i, j), s in policy.separability.items()},
        "f_candidates_hz": list(policy.core_settings.f_candidates_hz),
        "rows": rows,
    }


def format_table(res: dict) -> str:
    sep = next(iter(res["separability"].values()))
    lines = [
        f"ubot bench multibot: {res['cases']} cases, two bots "
        + " and ".join(f"(r {b['radius_um']:g} µm, step-out {b['f_stepout_hz']:g} Hz)" for b in res["bots"])
        + f", learned models (speed ratio {sep['ratio']:.2f} fitted, differs by up to {sep['residual_um_s']:.1f} µm/s)",
        f"{'both within ' + format(res['success_um'], 'g') + ' µm':<34} {res['successes']}/{res['cases']} "
        f"({100 * res['success_rate']:.0f} %)",
        f"{'median time to goal (successes)':<34} {res['median_time_to_goal_s']:.1f} s "
        f"(p90 {res['p90_time_to_goal_s']:.1f} s)",
        f"{'median true-plant minimum time':<34} {res['median_oracle_time_s']:.1f} s "
        f"(ours / minimum: {res['mean_time_over_oracle']:.2f} on average)",
        f"{'median final error, bot 0 / bot 1':<34} {res['median_final_error_um'][0]:.2f} / "
        f"{res['median_final_error_um'][1]:.2f} µm",
        f"{'cases with a contact':<34} {res['cases_with_contact']} (closer than 90 µm: "
        f"{res['cases_closer_than_90_um']}, median closest {res['median_closest_um']:.0f} µm)",
    ]
    for f in res["failed"][:10]:
        lines.append(f"  failed case {f['case']}: {'reached (tracked)' if f['reached'] else 'timed out'}, errors "
                     f"{f['errors_um'][0]:.1f} / {f['errors_um'][1]:.1f} µm, {f['contact_frames']} contact frames, "
                     f"minimum time {f['oracle_time_s']:.0f} s")
    return "\n".join(lines)
