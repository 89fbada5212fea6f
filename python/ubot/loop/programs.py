"""What ``ubot run`` does with the loop: the paper's experiment, or following a path.

``experiment``: idle (field off: D̂) → learning sweep → coils off, train the mismatch
model on the log so far (read back from disk, as ``ubot train`` would) and save it →
``trials`` × (return to the start, baseline run with eq. 7's headings, return, corrected
run with eq. 14's) → coils off.  The runs are open loop, as in the paper: the commands
come from the desired velocity alone; the heading is solved frame by frame by the C++
core.  Trial phases carry ``trial`` (0, 1, …) and the desired velocity ``vx_des, vy_des``.

``follow``: trace a reference path from where the bot is with a ``ubot.policies`` object:
open loop (eq. 7, eq. 14), the outer position feedback ``v = v_ref + K (p_ref − p)`` on
top of the learned feed-forward, or the MPC (``--planner mpc``, obstacles from a file).
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .. import nominal
from ..control.references import reference_headings
from ..control.steering import Steering, lag_target, nominal_model
from ..io import runlog
from ..learn.model import MismatchModel
from ..learn.train import fit_from_log
from ..policies import POLICIES, Feedback, Mpc, Policy
from ..policies.base import as_reference
from ..sim.physics import nominal_velocity
from .inputs import RunInputs
from .settings import RunConfig
from .session import Session

RETURN_GAIN_PER_S = 3.0
FOLLOW_GAIN_PER_S = 15.0  # feedback's K when --planner feedback is given without a gain
DETECT_EVERY_S = 2.0  # --obstacles detect: cells are found again this often (they drift)
DETECT_MARGIN_UM = 30.0  # ... within the path's bounding box widened by this and a bot diameter
RETURN_F_MIN_HZ = 1.0


def return_to(s: Session, home_um, model: MismatchModel, cfg: RunConfig, phase: str = "return") -> bool:
    """Drive the bot back to ``home_um`` (eq. 7 with D̂, slowing down near it). True if it got there."""
    t0 = s.frame.t_s
    while True:
        e = np.asarray(home_um) - s.position_um
        if np.linalg.norm(e) <= cfg.experiment.return_tolerance_um:
            return True
        if s.frame.t_s - t0 > cfg.experiment.return_timeout_s:
            return False
        v = RETURN_GAIN_PER_S * e
        v_roll = v - model.drift_hat_um_s
        speed = np.linalg.norm(v_roll)
        f = float(np.clip(speed / model.a0_hat_um, RETURN_F_MIN_HZ, cfg.rig.f_hz))
        s.act(phase, float(math.atan2(v_roll[1], v_roll[0])), f)


def run_experiment(s: Session, cfg: RunConfig, out_dir, log_path, say=print, ceiling=None) -> dict:
    """The paper's protocol on the loop; returns ``{"model": path, "trials": [...]}``.

    The corrected runs aim at the velocity wanted when their command takes effect (the
    learned lag), as ``ubot demo`` does; the baseline (eq. 7) has no lag.  ``ceiling``
    (the twin, which knows its rig): a callable ``(t_s, v_des) -> (alpha, f)`` giving the
    true plant's best command; each trial then also has an ``oracle`` run with it."""
    e, f_hz = cfg.experiment, cfg.rig.f_hz
    for _ in range(e.idle_steps):
        s.act("idle", 0.0, 0.0)
    sched = cfg.protocol().learn_part(cfg.rig.gamma_rad)
    for a, f in zip(sched["alpha"], sched["f"]):
        s.act("learn", float(a), float(f))
    s.act("learn", 0.0, 0.0)  # coils off while the model trains

    learned = runlog.read(log_path)  # every row is on disk already
    say(f"training on {int(learned.phase_mask('learn').sum())} learn rows of {log_path} ...")
    model = fit_from_log(learned)
    model_path = out_dir / "model.json"
    model.save(model_path)
    say(f"model: {model_path} (a0_hat {model.a0_hat_um:.3f} um, drift_hat {np.round(model.drift_hat_um_s, 3).tolist()} um/s)")
    s.source.resync()
    s.grab()

    alpha_ref = reference_headings(e.reference, e.run_steps)
    v_des = nominal_velocity(alpha_ref, f_hz, nominal.A0_UM)
    live = OnlineLearning(model, e.online_tau_s) if e.online_tau_s is not None else None
    corrected_model = model if live is None else live.model
    steer = {"baseline": Steering(model, f_hz, "baseline"),
             "corrected": Steering(corrected_model, f_hz, "corrected", kappa=cfg.steer.kappa)}
    if live is not None:
        live.steering = steer["corrected"]
        s.observers.append(live)  # every frame from here on also teaches the corrected runs' model
    # a command rolls lag_frames after it is sent: the corrected runs (and the ceiling) aim at
    # the reference then; the online model keeps the trained model's lag
    aim = {"baseline": v_des, "corrected": lag_target(v_des, model.lag_frames)}
    if ceiling is not None:
        steer["oracle"] = lambda v: ceiling(s.frame.t_s + model.lag_s, v)
        aim["oracle"] = aim["corrected"]
    home = s.position_um.copy()
    returns = []
    for trial in range(e.trials):
        for method in steer:
            returns.append(return_to(s, home, model, cfg))
            for k in range(e.run_steps):
                a, f = steer[method](aim[method][k])
                s.act(method, a, f, trial=trial, vx_des=v_des[k, 0], vy_des=v_des[k, 1])
    s.act("corrected", 0.0, 0.0, trial=e.trials - 1)
    out = {"model": str(model_path), "returned_home": returns, "v_des_um_s": v_des}
    if live is not None:
        s.observers.remove(live)
        online_path = out_dir / "model_online.json"
        live.model.save(online_path)
        say(f"online model: {online_path} ({live.learner.changed} updates, tau "
            f"{'none' if e.online_tau_s == 0 else f'{e.online_tau_s:g} s'})")
        out["online"] = {"model": str(online_path), "updates": live.learner.changed,
                         "tau_s": e.online_tau_s or None}
    return out


class OnlineLearning:
    """Watches a ``Session`` and teaches a copy of ``model`` from its frames
    (``learn.online``): before each command it closes the latest interval with the frame's
    position (refreshing the steering's solver when the weights changed), after it records
    the command sent.  The first frame starts a new chain (the field was off while the
    model trained), and so does a frame after lost ones (the coils were off over them)."""

    def __init__(self, model: MismatchModel, tau_s: float):
        from ..learn.online import OnlineMismatch

        self.model = model.copy()
        self.learner = OnlineMismatch(self.model, tau_s or None)
        self.steering = None
        self._first = True
        self._lost = None

    def before_act(self, s: Session, phase: str, alpha_rad: float, f_hz: float) -> None:
        if phase == "oracle":  # the twin's ceiling runs teach nothing: they are a yardstick
            self._first = True
        elif s.frame is not None and np.all(np.isfinite(s.position_um)):
            # frames without the bot had the coils off: the interval over them is no row
            new_chain = self._first or s.lost_frames != self._lost
            if self.learner.position(s.frame.t_s, s.position_um, new_chain=new_chain) and self.steering is not None:
                self.steering.refresh()
            self._first, self._lost = False, s.lost_frames

    def after_act(self, phase: str, alpha_rad: float, f_hz: float) -> None:
        if phase != "oracle":
            self.learner.command(alpha_rad, f_hz)


def follow_policy(cfg: RunConfig, model: MismatchModel | None = None) -> Policy:
    """The ``ubot.policies`` object ``ubot run follow`` steers with (``cfg.planner_name()``):
    eq. 7 / eq. 14 open loop, feedback, or the MPC.  ``model``: the trained model, else
    ``cfg.follow.model`` is read, else the nominal one."""
    if model is None:
        model = MismatchModel.load(cfg.follow.model) if cfg.follow.model else nominal_model(cfg.rig.f_hz)
    st, f_hz = cfg.steer, cfg.rig.f_hz
    method = cfg.follow_method()
    name = cfg.planner_name()
    common = {"f_hz": f_hz, "path_size_um": cfg.follow.path_size_um, "gamma_rad": cfg.rig.gamma_rad,
              "speed_um_s": model.a0_hat_um * f_hz}
    kappa = {"kappa": st.kappa} if st.kappa else {}
    if name == "feedback":
        return Feedback(model, **common, **kappa, gain_per_s=st.feedback_gain_per_s or FOLLOW_GAIN_PER_S,
                        method=method, vary_f=st.vary_f)
    if name == "mpc":
        # a model learned at one f knows nothing above it, and a rig may step out just there
        # (the twin's mismatched rig does above ~10.5 Hz at some headings): f only slows down
        f_max = {} if model.f_is_input else {"f_max_hz": f_hz}
        return Mpc(model, **common, **f_max, **kappa, dt_s=1.0 / cfg.camera.fps,
                   bot_radius_um=cfg.camera.bot_diameter_um / 2)
    return POLICIES[name](model, **common, **kappa)


def run_follow(s: Session, cfg: RunConfig, inputs: RunInputs, say=print) -> dict:
    """Follow the path from the bot's position (``inputs``: the path, model and obstacles
    read at open); returns the reference used."""
    policy = follow_policy(cfg, inputs.model)
    reference = as_reference(inputs.path or cfg.follow.path, policy.settings.path_size_um, policy.speed_um_s)
    cell_map = None
    d_um = cfg.camera.bot_diameter_um
    if cfg.follow.obstacles == "detect":  # the cells near the path, now and every DETECT_EVERY_S
        from ..vision.cells import CellMap

        pts = s.position_um + reference.points_um
        margin = d_um + DETECT_MARGIN_UM
        window = (*(pts.min(axis=0) - margin), *(pts.max(axis=0) + margin))
        cell_map = CellMap(s.calibration, d_um, window_um=window)
        cells = cell_map.update(s.frame.image, s.positions_um)
        say(f"obstacles: {len(cells)} cells detected in the frame")
    else:
        cells = inputs.obstacles_um if inputs.obstacles_um is not None else ()
    policy.reset(reference, cells)
    start = s.position_um.copy()
    t_detect, pending = s.frame.t_s, None
    # later detections run beside the loop (OpenCV releases the GIL): tens of ms that
    # would otherwise cost the loop a frame now and then
    pool = ThreadPoolExecutor(1) if cell_map is not None and hasattr(policy, "set_obstacles") else None
    try:
        while True:
            if pool is not None:
                if pending is not None and pending.done():
                    policy.set_obstacles(pending.result())
                    pending = None
                if pending is None and s.frame.t_s - t_detect >= DETECT_EVERY_S:
                    pending = pool.submit(cell_map.update, s.frame.image.copy(), s.positions_um.copy())
                    t_detect = s.frame.t_s
            a, _g, f = policy.act(s.frame.t_s, s.position_um)
            if policy.done:
                break
            p_ref, v = policy.reference_at(policy.t_ref_s), policy.v_des_um_s
            s.act("follow", a, f, vx_des=v[0], vy_des=v[1], x_ref=p_ref[0], y_ref=p_ref[1])
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    p_end = start + policy.reference.position(policy.reference.duration_s)
    s.act("follow", 0.0, 0.0, x_ref=p_end[0], y_ref=p_end[1])
    return {"reference": policy.reference.name, "duration_s": policy.reference.duration_s,
            "speed_um_s": policy.speed_um_s, "method": cfg.follow_method(), "planner": policy.name,
            "obstacles": policy.obstacles_um.tolist()}
