import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ubot.experiment import schedules as experiment
from ubot.sim import ENV_ID, RigParams, RollingUbotEnv, field_eq1, nominal_velocity, rolling_velocity, true_velocity
from ubot.sim.physics import field_basis


# The one recommendation check_env makes that ubot keeps: the action is the physical
# command (α, γ in rad, f in Hz) that the firmware, the controllers and the policies share;
# an RL agent that wants [-1, 1] wraps the env in gymnasium.wrappers.RescaleAction.
KEPT_WARNINGS = ("we recommend using a symmetric and normalized space",)


def test_registered_env_passes_gymnasium_checker_with_rendering():
    import warnings

    env = gym.make(ENV_ID, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    left = [str(w.message) for w in caught if not any(k in str(w.message) for k in KEPT_WARNINGS)]
    assert left == []


def test_import_ubot_registers_the_env():
    import subprocess
    import sys

    code = ("import ubot, gymnasium, sys\n"
            "env = gymnasium.make('ubot/RollingUbot-v0')\n"
            "obs, info = env.reset(seed=0)\n"
            "assert obs.shape == (4,)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_observation_holds_the_nominal_position_the_reward_uses():
    env = RollingUbotEnv(rig=RigParams.mismatched())
    obs, info = env.reset(seed=2)
    for _ in range(5):
        obs, reward, _, _, info = env.step([0.4, math.pi / 2, 10.0])
    np.testing.assert_array_equal(obs[2:], info["nominal_position_um"])
    assert np.linalg.norm(obs[:2] - info["position_um"]) < 1.0  # the camera's noisy view of the truth
    assert reward == pytest.approx(-np.linalg.norm(info["position_um"] - obs[2:]))


def test_rgb_array_renders_the_bot_where_it_is():
    env = RollingUbotEnv(render_mode="rgb_array")
    env.reset(seed=0)
    a = env.render()
    for _ in range(60):
        env.step([0.0, math.pi / 2, 10.0])
    b = env.render()
    assert a.shape == (1464, 1936, 3) and a.dtype == np.uint8
    from ubot.vision.detect import detect

    d_px = 24.0 * 0.28985 * 4  # the 24 µm bot at 4x
    (pa,), (pb,) = (detect(im[:, :, 0], d_px, "dark", max_blobs=1) for im in (a, b))
    assert abs(pa.x - 1936 / 2) < 2 and abs(pa.y - 1464 / 2) < 2  # starts at the centre
    moved_um = np.array([pb.x - pa.x, pa.y - pb.y]) / (0.28985 * 4)  # image y points down
    np.testing.assert_allclose(moved_um, env.unwrapped._pos - env.initial_position_um, atol=1.0)


def test_human_mode_needs_a_display(monkeypatch):
    from ubot.sim import env as env_module

    if "human" not in RollingUbotEnv.metadata["render_modes"]:
        with pytest.raises(ValueError, match="'human' needs a display"):
            RollingUbotEnv(render_mode="human")
    monkeypatch.setitem(RollingUbotEnv.metadata, "render_modes", ["rgb_array", "human"])
    monkeypatch.setattr("matplotlib.get_backend", lambda: "agg")
    env = env_module.RollingUbotEnv(render_mode="human")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="interactive matplotlib backend"):
        env.step([0.0, math.pi / 2, 10.0])
    with pytest.raises(ValueError, match="render_mode"):
        RollingUbotEnv(render_mode="video")


def test_same_seed_same_trajectory_other_seed_differs():
    sched = experiment.learn_schedule(200, 10.0, 1)
    a = experiment.rollout(RollingUbotEnv(), sched, seed=3)
    b = experiment.rollout(RollingUbotEnv(), sched, seed=3)
    c = experiment.rollout(RollingUbotEnv(), sched, seed=4)
    np.testing.assert_array_equal(a.positions_um, b.positions_um)
    assert np.abs(a.positions_um - c.positions_um).max() > 1e-3


def test_nominal_rig_is_exactly_eq2_without_noise():
    env = RollingUbotEnv(model_mismatch=False)
    sched = experiment.learn_schedule(90, 7.0, 1)
    log = experiment.rollout(env, sched, seed=0)
    v = np.diff(log.positions_um, axis=0) / env.dt_s
    expected = nominal_velocity(sched["alpha"], 7.0, env.a0_nominal_um)
    np.testing.assert_allclose(v, expected, atol=1e-9)


def test_field_eq1_is_its_basis_decomposition_and_unit_circle():
    alpha, gamma, f = 0.7, 1.1, 3.0
    t = np.linspace(0, 1, 50)
    b = field_eq1(alpha, gamma, f, t)
    u, w = field_basis(alpha, gamma)
    np.testing.assert_allclose(b, np.cos(2 * np.pi * f * t)[:, None] * u + np.sin(2 * np.pi * f * t)[:, None] * w, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.0, atol=1e-12)


def test_speed_and_direction_come_from_the_field():
    rig = RigParams.nominal()
    # a tilted rotation plane (γ < π/2) rolls slower by sin γ; above step-out the bot slows
    v_vert = np.linalg.norm(rolling_velocity(0.3, math.pi / 2, 5.0, rig))
    v_tilt = np.linalg.norm(rolling_velocity(0.3, math.pi / 6, 5.0, rig))
    assert v_tilt == pytest.approx(v_vert * math.sin(math.pi / 6), rel=1e-9)
    v_fast = np.linalg.norm(rolling_velocity(0.3, math.pi / 2, 2 * rig.f_stepout_hz, rig))
    assert v_fast < 0.5 * v_vert * 4  # far above step-out: much less than 2·f_so worth of rolling


def test_unequal_coil_gains_make_speed_depend_on_heading():
    rig = RigParams.mismatched()
    alpha = np.linspace(-np.pi, np.pi, 73)
    speed = np.linalg.norm(rolling_velocity(alpha, math.pi / 2, 10.0, rig), axis=1)
    assert speed.max() / speed.min() > 1.02
    nominal = np.linalg.norm(rolling_velocity(alpha, math.pi / 2, 10.0, RigParams.nominal()), axis=1)
    assert np.ptp(nominal) < 1e-9


def test_brownian_motion_follows_stokes_einstein():
    rig = RigParams(brownian=True)
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    env.reset(seed=1)
    steps = np.array([env.step([0.0, math.pi / 2, 0.0])[4]["position_um"] for _ in range(4000)])
    d = np.diff(np.vstack([[0, 0], steps]), axis=0)
    var_expected = 2 * rig.diffusion_um2_s * env.dt_s
    assert d.var(axis=0) == pytest.approx([var_expected, var_expected], rel=0.1)
    # 12 µm radius in water at 20 °C: D ≈ 0.018 µm²/s
    assert rig.diffusion_um2_s == pytest.approx(0.0179, rel=0.02)


def test_drift_and_tracking_noise_in_mismatch_mode():
    env = RollingUbotEnv(model_mismatch=True)
    log = experiment.rollout(env, experiment.idle_schedule(3000), seed=2)
    v = np.diff(log.positions_um, axis=0) / env.dt_s
    np.testing.assert_allclose(v.mean(0), env.rig.drift_um_s, atol=0.3)
    noise = log.positions_um - np.column_stack([log.extra["x_true"], log.extra["y_true"]])
    assert noise.std() == pytest.approx(env.rig.tracking_noise_um, rel=0.1)


def test_step_rejects_non_finite_action():
    env = RollingUbotEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step([np.nan, 1.0, 1.0])


def test_true_velocity_includes_drift():
    rig = RigParams.mismatched()
    np.testing.assert_allclose(true_velocity(0.0, math.pi / 2, 0.0, rig), rig.drift_um_s)
