"""ubot.policies on a plant that is not ubot's simulator: a Gymnasium env built here.

The plant rolls at ``g(α)·f`` in a direction rotated from α, with a drift and tracking
noise; nothing of ``ubot.sim`` is used (a subprocess checks it is never imported).
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from ubot import HAVE_CORE
from ubot.io import runlog
from ubot.learn import fit_from_log
from ubot.policies import POLICIES, Baseline, Corrected, Feedback, Mpc, PolicyError

DT_S = 1.0 / 30.0


class SkewedRoller(gym.Env):
    """Action Box(3) [α rad, γ rad, f Hz]; observation Box(2) the tracked position (µm)."""

    def __init__(self, noise_um=0.05):
        self.action_space = spaces.Box(np.array([-math.pi, -math.pi, 0.0]), np.array([math.pi, math.pi, 30.0]), dtype=np.float64)
        self.observation_space = spaces.Box(-1e6, 1e6, shape=(2,), dtype=np.float64)
        self.noise_um = noise_um

    @staticmethod
    def velocity(alpha, f):
        g = 3.4 * (1.0 + 0.25 * math.cos(2 * alpha + 0.4))  # µm per turn, heading-dependent
        d = alpha + 0.2 + 0.1 * math.sin(alpha)  # rolls off its commanded heading
        return g * f * np.array([math.cos(d), math.sin(d)]) + np.array([0.8, -0.5])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = np.zeros(2)
        return self._obs(), {"position_um": self.p.copy()}

    def _obs(self):
        return self.p + self.np_random.normal(0.0, self.noise_um, 2)

    def step(self, action):
        a, _g, f = (float(v) for v in action)
        self.p = self.p + DT_S * self.velocity(a, f) + self.np_random.normal(0.0, 0.03, 2)
        return self._obs(), 0.0, False, False, {"position_um": self.p.copy()}


def learning_log(env, seed, source):
    """Idle, then three sweeps the same way round at 10 Hz, as a run log of ``env``."""
    obs, _ = env.reset(seed=seed)
    rows = {k: [] for k in ("t", "x", "y", "alpha", "f", "gamma", "phase")}
    sched = [(0.0, 0.0, "idle")] * 60 + [(-math.pi + 2 * math.pi * ((k / 300) % 1), 10.0, "learn") for k in range(900)]
    for k, (a, f, ph) in enumerate(sched + [(0.0, 0.0, "learn")]):
        for key, v in zip(rows, (k * DT_S, obs[0], obs[1], a, f, math.pi / 2, ph)):
            rows[key].append(v)
        obs, *_ = env.step([a, math.pi / 2, f])
    return runlog.from_columns(source=source, **{k: np.array(v, dtype=object if k == "phase" else float)
                                                for k, v in rows.items()})


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("policies") / "model.json"
    fit_from_log(learning_log(SkewedRoller(), 1, "<skewed roller>"), warn=False).save(path)
    return path


def follow(policy, reference="circle", obstacles=(), seed=3):
    env = SkewedRoller()
    obs, info = env.reset(seed=seed)
    policy.reset(reference, obstacles)
    truth, refs = [], []
    k = 0
    while True:
        a, g, f = policy.act(k * DT_S, obs)
        if policy.done:
            break
        assert env.action_space.contains(np.array([a, g, f])), (a, g, f)
        obs, _r, _te, _tr, info = env.step([a, g, f])
        k += 1
        truth.append(info["position_um"])
        refs.append(policy.reference_at(k * DT_S))
    truth, refs = np.array(truth), np.array(refs)
    return float(np.sqrt(np.mean(np.sum((truth - refs) ** 2, 1)))), truth


@pytest.mark.skipif(not HAVE_CORE, reason="the MPC needs the C++ core")
def test_every_policy_follows_on_a_foreign_plant_in_order(model_path):
    rms = {name: follow(cls.from_model(model_path, path_size_um=60.0))[0] for name, cls in POLICIES.items()}
    assert rms["corrected"] < rms["baseline"]
    assert rms["feedback"] < 0.5 * rms["corrected"]
    # this plant's own diffusion (0.03 µm per frame and axis) and tracking noise bound
    # every controller from below: MPC is better than feedback, not by 2x here
    assert rms["mpc"] < 0.85 * rms["feedback"], rms
    assert rms["mpc"] < 0.1 * rms["corrected"], rms


@pytest.mark.skipif(not HAVE_CORE, reason="the MPC needs the C++ core")
def test_mpc_goes_around_a_cell_that_feedback_runs_into(model_path):
    cell = np.array([[0.0, 60.0, 5.0]])  # on the circle's far side (diameter 60, from the origin)
    bot_r = 2.0

    def clearance(track):
        return float(np.min(np.linalg.norm(track - cell[0, :2], axis=1)) - cell[0, 2] - bot_r)

    _, fb = follow(Feedback.from_model(model_path, path_size_um=60.0), obstacles=cell)
    rms, mpc = follow(Mpc.from_model(model_path, path_size_um=60.0, bot_radius_um=bot_r), obstacles=cell)
    assert clearance(fb) < 0
    assert clearance(mpc) > 0
    assert rms < 3.0


def test_settings_and_inputs_are_checked_by_name(model_path, tmp_path):
    with pytest.raises(PolicyError, match="horizon"):
        Corrected.from_model(model_path, horizon=3)
    with pytest.raises(PolicyError, match="gain_per_s"):
        Feedback.from_model(model_path, gain_per_s=-1.0)
    pol = Baseline.from_model(model_path)
    with pytest.raises(PolicyError, match="reset"):
        pol.act(0.0, [0, 0])
    with pytest.raises(PolicyError, match="t_s must increase"):
        pol.reset(np.array([[0, 0, 0], [0, 1, 1.0]]))
    with pytest.raises(PolicyError, match="row 2"):
        pol.reset("line", obstacles=[(0, 0, 1), (0, 0, -1)])
    csv = tmp_path / "ref.csv"
    csv.write_text("t_s,x_um,y_um\n0,0,0\n1,10,0\n2,10,10\n")
    pol.reset(str(csv))
    assert pol.act(5.0, [1.0, 2.0])[2] > 0 and pol.act(5.5, [1.0, 2.0])[2] > 0
    assert pol.act(7.5, [1.0, 2.0])[2] == 0.0 and pol.done  # past the end: coils off
    if HAVE_CORE:
        with pytest.raises(PolicyError, match="df_max_hz"):
            Mpc.from_model(model_path, df_max_hz=0.0)
        with pytest.raises(PolicyError, match="barrier_rate"):
            Mpc.from_model(model_path, barrier_rate=1.5)
    with pytest.raises(PolicyError, match="kappa"):
        Corrected.from_model(model_path, kappa=-1.0)
    with pytest.raises(PolicyError, match="unknown setting 'kappa'"):
        Baseline.from_model(model_path, kappa=1.0)  # eq. 7 has no model variance
    with pytest.raises(PolicyError, match="method corrected only"):
        Feedback.from_model(model_path, kappa=1.0, method="baseline")


# the core's settings Python does not copy from a field of its own: derived from the
# model and the lag (f_model_hz, delay_frames, horizon from horizon_s, f limits resolved
# from 0), or not exposed (w_pos is the unit of every other weight, the table's size)
CORE_ONLY = {"horizon", "f_min_hz", "f_max_hz", "f_model_hz", "delay_frames", "w_pos", "table_alpha", "table_f"}


@pytest.mark.skipif(not HAVE_CORE, reason="the planner is the C++ core's")
def test_mpc_defaults_are_the_cores_and_every_core_setting_is_reached(model_path):
    import dataclasses

    from ubot import _core
    from ubot.policies.mpc import CORE_FIELDS, MpcSettings

    core = _core.MpcSettings()
    py = MpcSettings()
    names = {n for n in dir(core) if not n.startswith("_") and not callable(getattr(core, n))}
    for name in names - CORE_ONLY:
        assert hasattr(py, name), f"core setting {name} has no Python field"
        assert getattr(py, name) == getattr(core, name), name
    assert py.horizon_s == pytest.approx(core.horizon * core.dt_s)
    assert set(CORE_FIELDS) == names - CORE_ONLY - {"dt_s"}
    # what the policy hands the core is its own settings, field by field
    changed = {f.name: (not getattr(py, f.name)) if isinstance(getattr(py, f.name), bool)
               else getattr(py, f.name) * 0.5 + (1 if f.name == "iterations" else 0)
               for f in dataclasses.fields(MpcSettings) if f.name in CORE_FIELDS}
    changed["iterations"] = 4
    pol = Mpc.from_model(model_path, **changed)
    for name, value in changed.items():
        assert getattr(pol.core_settings, name) == pytest.approx(value), name


@pytest.mark.skipif(not HAVE_CORE, reason="the free-f solve needs the C++ core")
def test_kappa_steers_where_the_model_is_sure(model_path):
    """κ on the model's variance: eq. 14 at the fixed f, and the loop's heading × speed grid."""
    from ubot.learn import MismatchModel

    model = MismatchModel.load(model_path)
    plain, cautious = (Corrected(model, path_size_um=60.0, kappa=k).reset("circle") for k in (0.0, 1e4))
    var = []
    for pol in (plain, cautious):
        cmds = np.array([pol.act(t, [0.0, 0.0]) for t in np.arange(0, 6, 0.1)])
        var.append(np.mean(np.sum(model.predict_velocity(cmds[:, 0], cmds[:, 2], return_std=True)[1] ** 2, 1)))
    assert var[1] < var[0]
    # in the loop the variance grows with f² (eq. 2's scaling), so κ also slows the bot: a
    # small κ leaves the tracking as it was, a large one trades it for certainty
    rms = {k: follow(Feedback(model, path_size_um=60.0, kappa=k))[0] for k in (0.0, 1e2, 1e4)}
    assert rms[1e2] < 1.2 * rms[0.0], rms
    assert rms[1e4] > 2 * rms[0.0], rms


def test_policies_never_import_the_simulator(model_path):
    code = textwrap.dedent(f"""
        import sys
        import numpy as np
        from ubot.policies import POLICIES
        for name, cls in POLICIES.items():
            pol = cls.from_model({str(model_path)!r}).reset("figure8")
            for k in range(5):
                pol.act(k / 30, np.array([0.1 * k, 0.0]))
        bad = sorted(m for m in sys.modules if m.startswith("ubot.sim"))
        assert not bad, bad
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def _projection_bound_um(refs, cell, clearance_um):
    """rms distance from the reference to the nearest point outside the cell's reach: no
    collision-free path can follow the reference more closely than this."""
    d = np.linalg.norm(refs - cell[:2], axis=1)
    return float(np.sqrt(np.mean(np.clip(clearance_um - d, 0.0, None) ** 2)))


@pytest.mark.skipif(not HAVE_CORE, reason="the MPC needs the C++ core")
def test_mpc_takes_the_short_way_round_a_cell_on_a_path_run_at_top_speed(model_path):
    # A 24 µm bot on a figure-8 60 µm wide, a cell on its tip, f capped at the reference's
    # own: the bot cannot catch up a lost second.  Passing the cell on the outside loses the
    # path; inside it costs only what the cell forces (the projection bound).
    bot_r, f_hz = 12.0, 10.0
    kw = dict(path_size_um=60.0, bot_radius_um=bot_r, f_hz=f_hz, f_max_hz=f_hz)
    probe = Mpc.from_model(model_path, **kw)
    probe.reset("figure8")
    probe.act(0.0, np.zeros(2))
    tip = probe.reference_at(0.25 * probe.reference.duration_s)  # the right tip of the 8
    cell = np.array([[tip[0], tip[1], 4.0]])
    rms = {}
    for detours in (True, False):
        rms[detours], track = follow(Mpc.from_model(model_path, detours=detours, **kw), "figure8", cell)
        if detours:
            assert np.min(np.linalg.norm(track - cell[0, :2], axis=1)) - cell[0, 2] - bot_r > 0
    pol = Mpc.from_model(model_path, **kw)
    pol.reset("figure8")
    pol.act(0.0, np.zeros(2))
    refs = np.array([pol.reference_at(k * DT_S) for k in range(1, int(pol.reference.duration_s / DT_S))])
    bound = _projection_bound_um(refs, cell[0], cell[0, 2] + bot_r)
    assert bound > 3.0  # the cell really blocks the path
    assert rms[True] < 1.6 * bound, (rms, bound)
    assert rms[False] > 2.0 * rms[True], (rms, bound)


def _riccati_gain(q_um2_s, sigma_um, dt_s, steps=5000):
    """The scalar Kalman filter of a random walk seen through white noise, iterated."""
    p, r = 1.0, sigma_um**2
    for _ in range(steps):
        prior = p + q_um2_s * dt_s
        k = prior / (prior + r)
        p = (1 - k) * prior
    return k


@pytest.mark.parametrize("q, sigma, expect", [(0.0358, 0.1, 0.29), (0.429, 0.1, 0.67), (1e-4, 0.1, 0.018)])
def test_mpc_observer_gain_is_the_steady_state_kalman_gain_of_the_learned_noise(q, sigma, expect):
    from types import SimpleNamespace

    from ubot.policies.mpc import DEFAULT_POSITION_GAIN, observer_gain

    model = SimpleNamespace(noise={"tracking_um": sigma, "process_um2_s": q})
    g = observer_gain(model, 1 / 30)
    assert g == pytest.approx(_riccati_gain(q, sigma, 1 / 30), rel=1e-9)
    assert g == pytest.approx(expect, abs=0.01)
    assert observer_gain(SimpleNamespace(noise={}), 1 / 30) == DEFAULT_POSITION_GAIN  # the paper learner's models


@pytest.mark.skipif(not HAVE_CORE, reason="the MPC needs the C++ core")
def test_mpc_observer_gain_comes_from_the_model_unless_set(model_path):
    from ubot.learn.model import MismatchModel
    from ubot.policies.mpc import observer_gain

    model = MismatchModel.load(model_path)
    assert Mpc.from_model(model_path).position_gain == pytest.approx(observer_gain(model, 1 / 30))
    assert Mpc.from_model(model_path, observer_position_gain=0.8).position_gain == 0.8
    with pytest.raises(PolicyError, match="observer_position_gain"):
        Mpc.from_model(model_path, observer_position_gain=1.5)


class LaggedRoller(SkewedRoller):
    """A roller whose commands roll ``LAG_FRAMES`` frames after they are sent; its speed does
    not depend on the heading (so that a fixed f can follow a path exactly), its direction does."""

    LAG_FRAMES = 3

    @staticmethod
    def velocity(alpha, f):
        d = alpha + 0.2 + 0.1 * math.sin(alpha)
        return 3.4 * f * np.array([math.cos(d), math.sin(d)]) + np.array([0.8, -0.5])

    def reset(self, *, seed=None, options=None):
        self._queue = [np.zeros(3)] * self.LAG_FRAMES
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self._queue.append(np.asarray(action, float))
        return super().step(self._queue.pop(0))


def test_corrected_aims_at_the_reference_when_its_command_rolls(tmp_path):
    import copy

    # one way round: the lag shows where the field switches on (this plant has no spin-up)
    model = fit_from_log(learning_log(LaggedRoller(), 2, "<lagged roller>"), warn=False)
    assert model.lag_frames == pytest.approx(LaggedRoller.LAG_FRAMES, abs=0.5)
    blind = copy.deepcopy(model)
    blind.lag_s = 0.0

    def heading_error_um(m, window=10):
        """rms over the run of the displacement in ``window`` frames against the reference's
        over the same frames: the velocity at each moment, as Table I judges it (the start's
        lag, which no open-loop command makes up, is an offset that drops out)."""
        env = LaggedRoller()
        obs, info = env.reset(seed=5)
        policy = Corrected(m, path_size_um=60.0).reset("circle")
        p, k = [info["position_um"]], 0
        while True:
            a, g, f = policy.act(k * DT_S, obs)
            if policy.done:
                break
            obs, _r, _te, _tr, info = env.step([a, g, f])
            p.append(info["position_um"])
            k += 1
        p = np.array(p)
        ref = np.array([policy.reference_at(k * DT_S) for k in range(len(p))])
        ok = slice(LaggedRoller.LAG_FRAMES, None)  # from when the first command rolls
        d = (p[window:] - p[:-window])[ok] - (ref[window:] - ref[:-window])[ok]
        return float(np.sqrt(np.mean(np.sum(d ** 2, 1))))

    aimed, late = heading_error_um(model), heading_error_um(blind)
    # unaimed, three frames late on the circle is a heading ~0.1 rad behind all the way round:
    # ~1.1 um over 10 frames of 11 um; aimed, only the noise is left
    assert aimed < 0.5 * late, (aimed, late)


def test_feedback_closes_its_loop_when_the_command_rolls():
    """On a rig with a lag, feedback predicts where the commands already sent take the bot
    and aims at the reference when its own command rolls (a Smith predictor on the model).
    Blind to the lag, K = 15/s over 3 frames is K·L = 1.5 of the loop's π/2 rad of phase:
    it rings round the circle."""
    model = fit_from_log(learning_log(LaggedRoller(), 2, "<lagged roller>"), warn=False)

    def steady_rms_um(policy, skip=60):
        env = LaggedRoller()
        obs, info = env.reset(seed=5)
        policy.reset("circle")
        err, k = [], 0
        while True:
            a, g, f = policy.act(k * DT_S, obs)
            if policy.done:
                break
            obs, _r, _te, _tr, info = env.step([a, g, f])
            k += 1
            err.append(info["position_um"] - policy.reference_at(k * DT_S))
        return float(np.sqrt(np.mean(np.sum(np.array(err[skip:]) ** 2, 1))))

    predicted = steady_rms_um(Feedback(model, gain_per_s=15.0, path_size_um=60.0))
    blind = steady_rms_um(Feedback(model, gain_per_s=15.0, path_size_um=60.0, lag_s=0.0))
    # measured: 0.10 against 1.85 um (noise 0.05 um tracked, 0.03 um a frame rolled)
    assert predicted < 0.2 and predicted < 0.2 * blind, (predicted, blind)
    with pytest.raises(PolicyError, match="lag_s"):
        Feedback(model, lag_s=-0.1)
