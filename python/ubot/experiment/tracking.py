"""The tracking benchmark (``ubot bench tracking``): sampled rigs × references × controllers.

Grid: ``RigParams.sample`` rigs at scales 1 and 2, with the default 24 µm bot's Brownian
motion and with a 2 µm bot's (D ≈ 0.2 µm²/s: the same rig, the diffusion of the smaller
sphere) × the references ``circle``, ``figure8``, ``square`` and ``course`` (the square
with cells on and near it) × the controllers of ``ubot.policies`` — eq. 7, eq. 14 (open
loop), feedback, MPC — each after the same learning phase on its rig.  Beside them the
ceiling where it applies: ``oracle``, the true plant's best command for each reference
velocity (``ubot.sim.oracle.best_commands``, open loop over the learned f range as eq. 14
is solved for (α, f) on a model with f as input), and
``oracle_fb``, the feedback loop steering with the true plant's best command (f free in
the same range as feedback's): what feedback would reach with a perfect model.

Per cell: Table-I metrics, rms path error (true positions against the reference),
collisions (entries into a cell's radius plus the bot's) and the minimum clearance (µm).
Beside them ``floor``: the rms error no causal controller can beat on the rig, even with
its exact plant (``tracking_floor_um``: Brownian motion seen through the tracking noise).

Every reference is one the rig can follow: traced at â0·F_HZ, or at REACH_SHARE of the
true plant's top speed in its weakest direction (``reach_um_s``) where that is slower.  A
sampled rig that cannot reach MIN_REACH_UM_S in some direction over the learned f range is
redrawn (the next seed), and the count is reported: at scale 2 some draws put every
learned f above the step-out of a weak coil pair, where no controller can move the bot.

Every (rig, Brownian) task is independent: ``run`` maps them with joblib on one machine.
On a cluster the same ``_task`` maps with Ray (``ray.remote(_task)``) or Dask
(``client.map(_task, tasks)``); only ``run``'s map changes.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

from ..io.files import atomic_write_text, check_outputs
from ..learn.train import fit_from_log
from ..policies import POLICIES
from ..sim.env import RollingUbotEnv
from ..policies import Feedback
from ..sim.oracle import best_commands, reach_um_s, tracking_floor_um
from ..sim.physics import RigParams, true_velocity
from .metrics import trial_errors
from .schedules import simulate_learning

REFERENCES = ("circle", "figure8", "square", "course")
CONTROLLERS = ("baseline", "corrected", "feedback", "mpc")
SCALES = (1.0, 2.0)
BOTS = {"24um": 1.0, "2um": 12.0}  # Brownian D multiplier: Stokes–Einstein D ∝ 1/radius
PATH_SIZE_UM = 100.0
F_HZ = 10.0  # the field frequency the references are traced at (speed â0·F_HZ) ...
REACH_SHARE = 0.8  # ... or this share of the true plant's top speed in its weakest direction, if slower
# A rig whose weakest direction allows less than this (µm/s) over the learned f range is redrawn:
# its bot is out of step or outrun by the drift somewhere, and no controller can trace a path there.
MIN_REACH_UM_S = 10.0
FRAME_S = 1.0 / 30.0  # the camera's frame interval in every run
STEADY_AFTER_S = 1.0  # the steady rms leaves out the start (the lag's frames and the catch-up)
# The obstacle course: the square (side 100 µm, from the origin) with cells (x, y, r µm)
# on it and beside it (closer than a cell's radius plus the bot's).
COURSE_CELLS_UM = ((50.0, 0.0, 5.0), (108.0, 50.0, 5.0), (50.0, 100.0, 4.0), (-9.0, 60.0, 5.0), (50.0, 50.0, 6.0))


@dataclasses.dataclass
class TrackingSettings:
    rigs: int = 2                 # rigs per scale
    seed: int = 0
    scales: tuple = SCALES
    bots: tuple = tuple(BOTS)
    references: tuple = REFERENCES
    controllers: tuple = CONTROLLERS
    feedback_gain_per_s: float = 15.0  # the best of 4, 8, 15, 25, 30 on a scale-1 rig (docs/planner.md)
    learn_steps: int = 1800
    # the learning phase sweeps α at these f (the model takes f as input): with one f, a fixed-f
    # model scaled by eq. 2 sends feedback and MPC past the step-out of rigs that have it near f.
    # Down to 2.5 Hz: a rig with a weak direction runs its references slower than its strong
    # directions go at 5 Hz (rig 202: 9.9 against ~16 um/s), and a controller held above the
    # learned range can only zigzag there (rig 202's circle: MPC 0.138 um against 0.106 um)
    learn_f_hz: tuple = (2.5, 5.0, 7.5, 10.0, 12.5)
    jobs: int = 2
    # command-to-motion lag of every rig, frames (the shared workbooks' rigs show 2.8–2.9)
    lag_frames: float = 0.0
    mpc: dict = dataclasses.field(default_factory=dict)  # extra Mpc settings


class OracleFeedback(Feedback):
    """Feedback whose inverse (and predictor over the lag) is the true plant's (``best_commands``
    on a grid cached per rig)."""

    name = "oracle_fb"

    def __init__(self, model, rig: RigParams, **settings):
        super().__init__(model, **settings)
        lo, hi = self._steer.f_range
        a, f = np.meshgrid(-np.pi + 2 * np.pi * np.arange(2048) / 2048, np.linspace(lo, hi, 48))
        self._grid = np.column_stack([a.ravel(), f.ravel()])
        self._v = true_velocity(a.ravel(), self.settings.gamma_rad, f.ravel(), rig)
        self._rig = rig

    def _inverse(self, v_um_s):
        return self._grid[int(np.argmin(((self._v - v_um_s) ** 2).sum(1)))]

    def _velocity(self, alpha_rad, f_hz):
        return true_velocity(np.atleast_1d(alpha_rad), self.settings.gamma_rad, np.atleast_1d(f_hz), self._rig)[0]


def _rig(seed: int, scale: float, bot: str) -> RigParams:
    rig = RigParams.sample(np.random.default_rng(seed), scale)
    return dataclasses.replace(rig, viscosity_pa_s=rig.viscosity_pa_s / BOTS[bot])


def _f_range(settings: dict) -> tuple:
    return float(min(settings["learn_f_hz"])), float(max(settings["learn_f_hz"]))


def _followable_seeds(first: int, count: int, scale: float, f_range_hz: tuple) -> tuple:
    """``count`` rig seeds from ``first`` on whose rigs reach MIN_REACH_UM_S in every direction
    (at the nominal attitude γ = π/2), and how many were passed over."""
    seeds, seed = [], first
    while len(seeds) < count:
        if seed - first > 50 * count:
            raise ValueError(f"no followable rig among seeds {first}..{seed} at scale {scale}")
        if reach_um_s(_rig(seed, scale, "24um"), math.pi / 2, f_range_hz) >= MIN_REACH_UM_S:
            seeds.append(seed)
        seed += 1
    return seeds, seed - first - count


def _obstacles(reference: str) -> np.ndarray:
    return np.array(COURSE_CELLS_UM) if reference == "course" else np.zeros((0, 3))


def _episode(env, policy, reference: str, obstacles, seed: int, oracle=None):
    """Run one reference; returns true positions (n+1, 2), reference (n+1, 2), its velocity (n, 2), dt."""
    obs, info = env.reset(seed=seed)
    policy.reset("square" if reference == "course" else reference, obstacles)
    dt = env.unwrapped.dt_s
    p, r, v = [info["position_um"]], [], []
    k = 0
    while True:
        t = k * dt
        a, g, f = policy.act(t, obs[:2])
        if policy.done:
            break
        r.append(policy.reference_at(t))
        v.append(policy.reference.velocity(t))
        if oracle is not None:
            a, f = oracle[0][k], oracle[1][k]
        obs, _r, _te, _tr, info = env.step([a, g, f])
        p.append(info["position_um"])
        k += 1
    r.append(policy.reference_at(k * dt))
    return np.array(p), np.array(r), np.array(v), dt


def _score(p, r, v, dt, obstacles, bot_radius_um) -> dict:
    m = trial_errors(p, r, v, dt)
    out = {k: m[k] for k in ("final_position_error_um", "median_vx_error_um_s", "median_vy_error_um_s")}
    e2 = np.sum((p - r) ** 2, axis=1)
    out["rms_path_error_um"] = float(np.sqrt(np.mean(e2)))
    # after the start: with a command lag the bot cannot move for the lag's frames while the
    # reference does, an error no controller avoids (2.7 µm after 3 frames at 28 µm/s)
    k0 = min(int(round(STEADY_AFTER_S / dt)), len(e2) - 1)
    out["steady_rms_path_error_um"] = float(np.sqrt(np.mean(e2[k0:])))
    if len(obstacles):
        d = np.linalg.norm(p[:, None, :] - obstacles[None, :, :2], axis=2) - obstacles[None, :, 2] - bot_radius_um
        inside = d < 0
        out["collisions"] = int(np.sum(inside[1:] & ~inside[:-1]) + np.sum(inside[0]))
        out["min_clearance_um"] = float(d.min())
    else:
        out["collisions"], out["min_clearance_um"] = 0, None
    return out


def _task(task: dict) -> list:
    """One rig (and Brownian motion): learn once, then every reference × controller."""
    s = task["settings"]
    rig = dataclasses.replace(_rig(task["rig_seed"], task["scale"], task["bot"]),
                              command_lag_s=float(s["lag_frames"]) * FRAME_S)
    env = RollingUbotEnv(rig=rig, dt_s=FRAME_S)
    f_values = tuple(s["learn_f_hz"]) if len(s["learn_f_hz"]) > 1 else None
    log = simulate_learning(env, learn_steps=s["learn_steps"], f_hz=float(s["learn_f_hz"][0]), f_values_hz=f_values,
                            seed=task["rig_seed"])
    model = fit_from_log(log)
    rows = []
    settings = {"path_size_um": PATH_SIZE_UM, "f_hz": F_HZ if model.f_is_input else model.f_fixed_hz}
    reach = reach_um_s(rig, model.gamma_rad, _f_range(s))
    settings["speed_um_s"] = min(float(model.a0_hat_um) * settings["f_hz"], REACH_SHARE * reach)
    floor = tracking_floor_um(rig, env.unwrapped.dt_s)
    for ref in s["references"]:
        obstacles = _obstacles(ref)
        for ctl in list(s["controllers"]) + ["oracle", "oracle_fb"]:
            extra = {}
            if ctl == "feedback":
                extra = {"gain_per_s": s["feedback_gain_per_s"]}
            elif ctl == "mpc":
                extra = {"bot_radius_um": rig.radius_um, "diffusion_um2_s": rig.diffusion_um2_s,
                         "position_sigma_um": rig.tracking_noise_um, **s["mpc"]}
            oracle = None
            if ctl == "oracle_fb":
                if "feedback" not in s["controllers"]:
                    continue
                policy = OracleFeedback(model, rig, **settings, gain_per_s=s["feedback_gain_per_s"],
                                            lag_s=rig.command_lag_s)  # the true plant's, as its inverse is
            elif ctl == "oracle":
                if ref == "course" or "corrected" not in s["controllers"]:
                    continue
                pol = POLICIES["corrected"](model, **settings).reset(ref)
                p, r, v, dt = _episode(env, pol, ref, obstacles, seed=task["run_seed"])
                f_range = tuple(model.f_train_hz) if model.f_is_input else None  # as eq. 14 has it
                oracle = best_commands(v, rig, model.gamma_rad, pol.settings.f_hz, f_range)[:2]
                policy = POLICIES["corrected"](model, **settings)
            else:
                policy = POLICIES[ctl](model, **settings, **extra)
            t0 = time.perf_counter()
            p, r, v, dt = _episode(env, policy, ref, obstacles, seed=task["run_seed"], oracle=oracle)
            wall = time.perf_counter() - t0
            row = {"scale": task["scale"], "bot": task["bot"], "rig_seed": task["rig_seed"], "reference": ref,
                   "controller": ctl, **_score(p, r, v, dt, obstacles, rig.radius_um),
                   "frames": len(v), "ms_per_frame": 1e3 * wall / max(len(v), 1),
                   "speed_um_s": settings["speed_um_s"], "reach_um_s": reach, "floor_rms_um": floor}
            if ctl in ("feedback", "oracle_fb"):
                row["gain_per_s"] = s["feedback_gain_per_s"]
            rows.append(row)
    return rows


def summarise(rows: list) -> list:
    """Means over rigs per (bot, scale, reference, controller)."""
    keys = sorted({(r["bot"], r["scale"], r["reference"], r["controller"]) for r in rows},
                  key=lambda k: (list(BOTS).index(k[0]), k[1], REFERENCES.index(k[2]),
                                 (CONTROLLERS + ("oracle", "oracle_fb")).index(k[3])))
    out = []
    for bot, scale, ref, ctl in keys:
        sel = [r for r in rows if (r["bot"], r["scale"], r["reference"], r["controller"]) == (bot, scale, ref, ctl)]
        clear = [r["min_clearance_um"] for r in sel if r["min_clearance_um"] is not None]
        out.append({"bot": bot, "scale": scale, "reference": ref, "controller": ctl, "rigs": len(sel),
                    "floor_rms_um": float(np.mean([r["floor_rms_um"] for r in sel])),
                    **{k: float(np.mean([r[k] for r in sel])) for k in
                       ("rms_path_error_um", "steady_rms_path_error_um", "final_position_error_um",
                        "median_vx_error_um_s", "median_vy_error_um_s")},
                    "collisions": int(sum(r["collisions"] for r in sel)),
                    "min_clearance_um": float(min(clear)) if clear else None})
    return out


def format_table(summary: list) -> str:
    head = (f"{'bot':>5} {'scale':>5} {'reference':<9} {'controller':<10} {'rms µm':>8} {'steady':>7} {'final µm':>9} "
            f"{'|vx| µm/s':>9} {'|vy| µm/s':>9} {'coll':>4} {'clear µm':>8}")
    lines = [head, "-" * len(head)]
    # each (bot, scale, reference) group's rows, then its floor
    for (bot, scale, ref), group in itertools.groupby(summary, key=lambda s: (s["bot"], s["scale"], s["reference"])):
        for s in group:
            clear = "" if s["min_clearance_um"] is None else f"{s['min_clearance_um']:8.2f}"
            lines.append(f"{bot:>5} {scale:5.1f} {ref:<9} {s['controller']:<10} "
                         f"{s['rms_path_error_um']:8.3f} {s['steady_rms_path_error_um']:7.3f} "
                         f"{s['final_position_error_um']:9.3f} {s['median_vx_error_um_s']:9.3f} "
                         f"{s['median_vy_error_um_s']:9.3f} {s['collisions']:4d} {clear:>8}")
        lines.append(f"{bot:>5} {scale:5.1f} {ref:<9} {'floor':<10} {s['floor_rms_um']:8.3f}")
    return "\n".join(lines)


def ratios(summary: list) -> list:
    """MPC's rms against feedback's, eq. 14's, the oracle feedback's and the floor's, and
    feedback's against the floor, per (bot, scale, reference) (no course)."""
    idx = {(s["bot"], s["scale"], s["reference"], s["controller"]): s["rms_path_error_um"] for s in summary}
    steady = {(s["bot"], s["scale"], s["reference"], s["controller"]): s["steady_rms_path_error_um"] for s in summary}
    floors = {(s["bot"], s["scale"], s["reference"]): s["floor_rms_um"] for s in summary}
    out = []
    for (bot, scale, ref, ctl), rms in idx.items():
        if ctl != "mpc" or ref == "course":
            continue
        fb, cor = idx.get((bot, scale, ref, "feedback")), idx.get((bot, scale, ref, "corrected"))
        ofb = idx.get((bot, scale, ref, "oracle_fb"))
        out.append({"bot": bot, "scale": scale, "reference": ref,
                    "mpc_over_feedback": rms / fb if fb else None, "mpc_over_corrected": rms / cor if cor else None,
                    "mpc_over_oracle_feedback": rms / ofb if ofb else None,
                    "mpc_over_floor": rms / floors[bot, scale, ref],
                    "feedback_over_floor": fb / floors[bot, scale, ref] if fb else None,
                    "steady_mpc_over_feedback": (steady[bot, scale, ref, "mpc"] / steady[bot, scale, ref, "feedback"]
                                                 if fb else None),
                    "steady_mpc_over_floor": steady[bot, scale, ref, "mpc"] / floors[bot, scale, ref]})
    return out


def run(out_dir=None, force: bool = False, progress: bool = True, say=print, **kwargs) -> dict:
    """Run the benchmark; returns {"settings", "rows", "summary", "ratios"} (and writes
    ``tracking.json`` in ``out_dir`` if given)."""
    s = TrackingSettings(**kwargs)
    if s.rigs < 1:
        raise ValueError(f"rigs must be >= 1, got {s.rigs}")
    if not (math.isfinite(s.lag_frames) and 0 <= s.lag_frames <= 30):
        raise ValueError(f"lag_frames must be in [0, 30], got {s.lag_frames}")
    for name, allowed, given in (("reference", REFERENCES, s.references), ("controller", CONTROLLERS, s.controllers),
                                 ("bot", tuple(BOTS), s.bots)):
        bad = [g for g in given if g not in allowed]
        if bad:
            raise ValueError(f"unknown {name} {bad[0]!r}: choose from {', '.join(allowed)}")
    out_path = Path(out_dir) / "tracking.json" if out_dir else None
    if out_path is not None:
        check_outputs([out_path], force)
    sd = dataclasses.asdict(s)
    tasks, redrawn = [], {}
    for sc in s.scales:
        seeds, redrawn[float(sc)] = _followable_seeds(s.seed * 1000 + int(100 * sc), s.rigs, float(sc), _f_range(sd))
        tasks += [{"settings": sd, "scale": float(sc), "bot": bot, "rig_seed": seed, "run_seed": s.seed * 1000 + 7 + i}
                  for i, seed in enumerate(seeds) for bot in s.bots]
    from joblib import Parallel, delayed
    from tqdm import tqdm

    t0 = time.perf_counter()
    rows = []
    bar = tqdm(total=len(tasks), desc="ubot bench tracking", unit="rig", disable=None if progress else True)
    for part in Parallel(n_jobs=s.jobs, return_as="generator_unordered")(delayed(_task)(t) for t in tasks):
        rows.extend(part)
        bar.update()
    bar.close()
    summary = summarise(rows)
    result = {"settings": sd, "rows": rows, "summary": summary, "ratios": ratios(summary),
              "redrawn_rigs": {str(k): v for k, v in redrawn.items()}, "wall_s": time.perf_counter() - t0}
    say(format_table(summary))
    for sc, n in redrawn.items():
        if n:
            say(f"scale {sc:g}: {n} sampled rig(s) redrawn: under {MIN_REACH_UM_S:g} µm/s in some direction "
                f"over f {_f_range(sd)[0]:g}–{_f_range(sd)[1]:g} Hz")
    for q in result["ratios"]:
        parts = [f"MPC/{k} {q[key]:.3f}" for k, key in (("feedback", "mpc_over_feedback"), ("eq.14", "mpc_over_corrected"),
                                                       ("oracle feedback", "mpc_over_oracle_feedback"),
                                                       ("floor", "mpc_over_floor")) if q[key] is not None]
        if q["feedback_over_floor"] is not None:
            parts.append(f"feedback/floor {q['feedback_over_floor']:.3f}")
            parts.append(f"steady: MPC/feedback {q['steady_mpc_over_feedback']:.3f}")
        parts.append(f"steady MPC/floor {q['steady_mpc_over_floor']:.3f}")
        say(f"{q['bot']:>5} scale {q['scale']:.0f} {q['reference']:<8} " + "  ".join(parts))
    if out_path is not None:
        out_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out_path, json.dumps(result, indent=2, default=float) + "\n", overwrite=force)
        say(f"wrote {out_path}")
    return result


def planner_comparison(env, model, rig: RigParams, out_dir=None, references=("figure8", "course"),
                       feedback_gain_per_s: float = 15.0, seed: int = 0) -> dict:
    """Every controller on ``references`` of one rig (``ubot demo --planner mpc``): scores
    per reference and controller, and (with ``out_dir``) ``planner.png``: the path, the
    obstacles and each controller's trajectory."""
    settings = {"path_size_um": PATH_SIZE_UM, "f_hz": F_HZ if model.f_is_input else model.f_fixed_hz}
    mpc = {"bot_radius_um": rig.radius_um, "diffusion_um2_s": rig.diffusion_um2_s,
           "position_sigma_um": rig.tracking_noise_um}
    out, tracks = {}, {}
    for ref in references:
        obstacles = _obstacles(ref)
        out[ref], tracks[ref] = {}, {}
        for ctl in CONTROLLERS:
            extra = {"gain_per_s": feedback_gain_per_s} if ctl == "feedback" else mpc if ctl == "mpc" else {}
            pol = POLICIES[ctl](model, **settings, **extra)
            p, r, v, dt = _episode(env, pol, ref, obstacles, seed=seed)
            out[ref][ctl] = _score(p, r, v, dt, obstacles, rig.radius_um)
            tracks[ref][ctl] = p
        tracks[ref]["reference"] = r
    result = {"scores": out, "feedback_gain_per_s": feedback_gain_per_s}
    if out_dir is not None:
        result["figure"] = _planner_figure(Path(out_dir) / "planner.png", tracks, rig.radius_um)
    return result


def _planner_figure(path: Path, tracks: dict, bot_radius_um: float) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import save

    fig, axes = plt.subplots(1, len(tracks), figsize=(6 * len(tracks), 5.5))
    axes = np.atleast_1d(axes)
    colors = {"baseline": "tab:gray", "corrected": "tab:orange", "feedback": "tab:blue", "mpc": "tab:green"}
    for ax, (ref, tr) in zip(axes, tracks.items()):
        ax.plot(*tr["reference"].T, "k--", lw=1, label="reference")
        for x, y, r in _obstacles(ref):
            ax.add_patch(plt.Circle((x, y), r, color="tab:red", alpha=0.5))
            ax.add_patch(plt.Circle((x, y), r + bot_radius_um, color="tab:red", fill=False, ls=":", lw=0.8))
        for ctl, c in colors.items():
            if ctl in tr:
                ax.plot(*tr[ctl].T, color=c, lw=1.2, label=ctl)
        ax.set_title(f"{ref}" + (" (cells; dotted: cell radius + bot radius)" if ref == "course" else ""))
        ax.set_aspect("equal")
        ax.set_xlabel("x (µm)")
        ax.set_ylabel("y (µm)")
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save(fig, path)
