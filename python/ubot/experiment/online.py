"""The offline model against one that keeps learning, on a simulated rig whose drift
changes during the trials: Table I of each, same rig, seeds and rig times.

Protocol: idle + learning sweep from rig time 0, the structured model trained on it;
then ``trials`` corrected runs along the heading reference, trial i starting at rig time
``T_i`` (one clock for the whole experiment, so the drift's step and ramp fall on the same
trials for both controllers).  The offline controller keeps the trained model; the online
one updates it from every frame of its own trials (``learn.online``) and refreshes its
solver each frame.  The ceiling (``oracle``) plays the true plant's best command for
each frame, drift change included.  Errors use the simulator's true positions.
"""
from __future__ import annotations


import numpy as np

from ..control.references import reference_headings
from ..control.steering import Steering, lag_target
from ..learn.online import OnlineMismatch
from ..learn.train import fit_from_log
from ..sim import RigParams, RollingUbotEnv, drift_at, nominal_velocity
from ..sim.oracle import best_commands
from .metrics import summary_table, trial_errors
from .schedules import ExperimentSettings, command_schedule, rollout

GAP_S = 2.0  # rig time between trials (the bot is put back)


def run(rig: RigParams, settings: ExperimentSettings | None = None, trials: int = 10, tau_s: float | None = 5.0,
        seed: int = 0, forget: str = "drift") -> dict:
    """Table I of the offline and the online controller (and the baseline), plus the models.
    ``forget``: which weights forget (``learn.online.OnlineMismatch``)."""
    cfg = settings or ExperimentSettings()
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    dt = env.dt_s
    learn_log = rollout(env, cfg.learning_schedule(), seed=seed)
    model = fit_from_log(learn_log, warn=False)
    nominal = RollingUbotEnv(model_mismatch=False)
    alpha_ref = reference_headings(cfg.reference, cfg.run_steps)
    v_des = nominal_velocity(alpha_ref, cfg.f_hz, nominal.a0_nominal_um)
    p_des = np.vstack([np.zeros(2), np.cumsum(v_des * dt, axis=0)])
    t_start = len(learn_log) * dt + GAP_S
    starts = [t_start + i * (cfg.run_steps * dt + GAP_S) for i in range(trials)]
    online_model = model.copy()
    learner = OnlineMismatch(online_model, tau_s, forget)
    steer = {"baseline": Steering(model, cfg.f_hz, "baseline"), "offline": Steering(model, cfg.f_hz, "corrected"),
             "online": Steering(online_model, cfg.f_hz, "corrected")}
    results = {m: [] for m in (*steer, "oracle")}
    gamma = np.pi / 2
    lag_frames = rig.command_lag_s / dt
    for i, t0 in enumerate(starts):
        for name, st in steer.items():
            p = _run(env, st, v_des, t0, seed + 1 + i, learner if name == "online" else None, gamma)
            results[name].append(trial_errors(p, p_des + p[0], v_des, dt))
        # the ceiling: the true plant's best command for each frame, knowing the drift at the
        # moment the command takes effect (the drift is additive: aim at v_des − its change)
        t_effect = t0 + (np.arange(len(v_des)) + lag_frames) * dt
        aim = lag_target(v_des, lag_frames) - (drift_at(rig, t_effect) - drift_at(rig, 0.0))
        a_best, f_best, _ = best_commands(aim, rig, gamma, cfg.f_hz)
        p = rollout(env, command_schedule(a_best, f_best, "oracle", gamma), seed=seed + 1 + i, t0_s=t0,
                    observed=False).positions_um
        results["oracle"].append(trial_errors(p, p_des + p[0], v_des, dt))
    tables = {name: summary_table({"baseline": results["baseline"], "corrected": results[name],
                                   "oracle": results["oracle"]}) for name in ("offline", "online")}
    return {"tables": tables, "model": model, "online_model": online_model, "starts_s": starts, "results": results}


def _run(env, steer: Steering, v_des, t0_s: float, seed: int, learner: OnlineMismatch | None, gamma: float):
    """One open-loop trial; with ``learner`` the model learns from each frame and the
    controller's solver is refreshed before the next command."""
    obs, info = env.reset(seed=seed, options={"t_s": t0_s})
    dt = env.dt_s
    target = lag_target(v_des, steer.model.lag_frames)
    p = [info["position_um"].copy()]
    for k in range(len(v_des)):
        if learner is not None and learner.position(t0_s + k * dt, obs, new_chain=k == 0):
            steer.refresh()
        a, f = steer(target[k])
        if learner is not None:
            learner.command(a, f)
        obs, _r, _te, _tr, info = env.step([a, gamma, f])
        p.append(info["position_um"].copy())
    if learner is not None:
        learner.position(t0_s + len(v_des) * dt, obs)
    return np.array(p)
