"""Several bots under one field (issue #16): the simulator, the multi-bot log, the policy on
learned models, the refusal of bots that cannot be separated, the bench and train commands."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ubot.io import multilog, runlog
from ubot.sim.multi import BotParams, MultiRollingUbotEnv, bot_rig, default_pair, resolve_contacts
from ubot.sim.physics import RigParams, rolling_velocity

SHORT = 1200  # learning frames of the tests (the bench's default is 2400)


def _ubot(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "ubot.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_each_bot_rolls_by_its_own_params_on_the_shared_rig():
    rig = RigParams.mismatched()
    a, b = default_pair()
    env = MultiRollingUbotEnv(bots=(a, b), rig=rig, initial_positions_um=[(0, 0), (300, 0)])
    env.reset(seed=1)
    _obs, _r, _te, _tr, info = env.step([0.7, math.pi / 2, 12.0])
    for k, bot in enumerate((a, b)):
        want = rolling_velocity(0.7, math.pi / 2, 12.0, bot_rig(rig, bot)) + np.array(rig.drift_um_s)
        np.testing.assert_allclose(info["velocities_um_s"][k], want, rtol=1e-12)
    # shared: the coils and the camera; own: radius, slip, step-out
    assert bot_rig(rig, b).coil_gain == rig.coil_gain and bot_rig(rig, b).radius_um == b.radius_um
    # below both step-outs the speed ratio is a0's ratio, between them the second bot slips
    lo = [np.linalg.norm(rolling_velocity(0.7, math.pi / 2, 4.0, bot_rig(rig, x))) for x in (a, b)]
    hi = [np.linalg.norm(rolling_velocity(0.7, math.pi / 2, 12.0, bot_rig(rig, x))) for x in (a, b)]
    assert lo[1] / lo[0] == pytest.approx(1.3, rel=1e-9)
    assert hi[1] / hi[0] < 0.7
    # Stokes–Einstein per bot: D ∝ 1/r
    assert bot_rig(rig, b).diffusion_um2_s == pytest.approx(bot_rig(rig, a).diffusion_um2_s / 1.3)


def test_a_bot_far_from_the_others_moves_as_the_single_bot_env_with_its_rig():
    from dataclasses import replace

    from ubot.sim.env import RollingUbotEnv

    rig = replace(RigParams.mismatched(), command_lag_s=0.05, brownian=False, tracking_noise_um=0.0)
    a, b = default_pair()
    multi = MultiRollingUbotEnv(bots=(a, b), rig=rig, initial_positions_um=[(0, 0), (500, 0)])
    single = RollingUbotEnv(rig=bot_rig(rig, b), initial_position_um=(500, 0))
    multi.reset(seed=0)
    single.reset(seed=0)
    for k in range(40):  # the lag (1.5 frames) mixes the commands alike
        cmd = [0.3 * k, math.pi / 2, 4.0 + 0.25 * k]
        _o, _r, _te, _tr, info = multi.step(cmd)
        _o, _r, _te, _tr, info1 = single.step(cmd)
    np.testing.assert_allclose(info["positions_um"][1], info1["position_um"], atol=1e-9)


def test_contact_is_hard_spheres_weighted_by_drag():
    r = np.array([12.0, 15.6])
    p = resolve_contacts([[0.0, 0.0], [20.0, 0.0]], r)
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(27.6)
    # each moved in inverse proportion to its drag: the drag-weighted centre stays
    assert (r[0] * p[0] + r[1] * p[1]) == pytest.approx(r[0] * np.array([0.0, 0]) + r[1] * np.array([20.0, 0]))
    # driven into each other, they never overlap
    env = MultiRollingUbotEnv(initial_positions_um=[(0, 0), (40, 0)])
    env.reset(seed=0)
    touched = False
    for _ in range(60):  # both roll toward +x at 12 Hz: the first (faster) catches up with the second
        _o, _r, _te, _tr, info = env.step([0.0, math.pi / 2, 12.0])
        d = np.linalg.norm(np.diff(info["positions_um"], axis=0))
        assert d >= 27.6 - 1e-9
        touched |= bool(info["contacts"])
    assert touched


def test_env_passes_gymnasium_checks():
    from gymnasium.utils.env_checker import check_env

    check_env(MultiRollingUbotEnv(), skip_render_check=True)


def test_multi_bot_logs_split_and_combine(tmp_path):
    from ubot.experiment.multibot import learning_schedule, rollout_bots

    env = MultiRollingUbotEnv(initial_positions_um=[(0, 0), (100, 0)])
    logs = rollout_bots(env, learning_schedule(10, 40), seed=0)
    path = tmp_path / "multi.csv"
    runlog.write(path, multilog.combine(logs))
    back = multilog.split(runlog.read(path))
    assert len(back) == 2
    for a, b in zip(logs, back):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.extra["x_true"], b.extra["x_true"])
    assert multilog.robot_ids(runlog.read(path)) == [0, 1]
    bad = runlog.read(path)
    del bad.extra["y_robot1"]
    with pytest.raises(runlog.RunLogError, match="x_robot1.*no 'y_robot1'"):
        multilog.split(bad)


@pytest.fixture(scope="module")
def learned():
    from ubot.experiment.multibot import learn_models

    env = MultiRollingUbotEnv(initial_positions_um=[(0, 0), (100, 0)])
    models, logs = learn_models(env, seed=3, learn_steps=SHORT)
    return env, models, logs


def test_policy_brings_both_bots_to_their_goals_on_learned_models(learned):
    from ubot import _core
    from ubot.experiment.multibot import run_case, true_grid_velocities
    from ubot.policies.multibot import MultiBot

    env, models, _ = learned
    pol = MultiBot(models, f_candidates_hz=(4.0, 12.0))
    starts = np.array([[0.0, 0.0], [0.0, 100.0]])
    goals = np.array([[120.0, -60.0], [-90.0, 150.0]])  # bot 0 right and down, bot 1 left and up
    res = run_case(env, pol, starts, goals, seed=5, max_time_s=120.0)
    assert res["success"], res
    assert max(res["errors_um"]) < 5.0
    _x, ok, t_min, _r, _p = _core.solve_min_sum_lp(true_grid_velocities(env, pol.planner), (goals - starts).ravel())
    assert ok and res["time_to_goal_s"] < 1.3 * t_min + 1.0  # near the true plant's minimum time
    with pytest.raises(ValueError, match="need 2 finite positions"):
        pol.act(0.0, [[0.0, 0.0]])


def test_bots_the_models_cannot_tell_apart_are_refused(learned):
    from ubot.experiment.multibot import learn_models
    from ubot.policies.multibot import MultiBot, NotSeparable

    _env, models, _ = learned
    assert MultiBot(models, f_candidates_hz=(4.0, 12.0)).separability[(0, 1)]["separable"]
    same = MultiRollingUbotEnv(bots=(BotParams(12.0, 0.047, 25.0), BotParams(15.6, 0.047, 25.0)),
                               initial_positions_um=[(0, 0), (100, 0)])  # 30 % larger, same step-out
    twins, _ = learn_models(same, seed=4, learn_steps=SHORT)
    with pytest.raises(NotSeparable, match=r"bots 0 and 1 cannot be separated: .*ratio \(1\.[23]"):
        MultiBot(twins, f_candidates_hz=(4.0, 12.0))


@pytest.mark.slow  # the benchmark end to end through the CLI (~10-15 s)
def test_bench_multibot_prints_the_table_and_keeps_its_files(tmp_path):
    out = tmp_path / "bench"
    r = _ubot("bench", "multibot", "--cases", 3, "--learn-steps", SHORT, "-o", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert "both within 5 µm                   3/3 (100 %)" in r.stdout, r.stdout
    res = json.loads((out / "multibot.json").read_text())
    assert res["successes"] == 3 and res["median_time_to_goal_s"] > 0
    assert res["median_time_to_goal_s"] < 1.3 * res["median_oracle_time_s"] + 1.0
    assert (out / "multibot.png").stat().st_size > 10_000
    again = _ubot("bench", "multibot", "--cases", 1, "-o", out, "--quiet")
    assert again.returncode == 2 and "exists already" in again.stderr and len(again.stderr.splitlines()) == 1
    bad = _ubot("bench", "multibot", "--learn-f", "12")
    assert bad.returncode == 2 and "--learn-f" in bad.stderr


def test_train_writes_one_model_per_bot_id(learned, tmp_path):
    _env, _models, logs = learned
    path = tmp_path / "multi.csv"
    runlog.write(path, multilog.combine(logs))
    r = _ubot("train", path, "-o", tmp_path / "m.json", "--quiet", "--no-restarts")
    assert r.returncode == 0, r.stderr
    from ubot.learn.model import MismatchModel

    a0 = [MismatchModel.load(tmp_path / f"m_robot{k}.json").a0_hat_um for k in (0, 1)]
    assert 0.5 < a0[1] / a0[0] < 1.2  # the second bot's a0 from its own rows (slower at 12 Hz, faster at 4)
    again = _ubot("train", path, "-o", tmp_path / "m.json", "--quiet")
    assert again.returncode == 2 and "m_robot0.json: exists already" in again.stderr


def test_goals_run_refuses_bad_settings_and_inseparable_models_before_it_starts(learned, tmp_path):
    _env, models, _ = learned
    goals = tmp_path / "goals.csv"
    goals.write_text("robot,dx_um,dy_um\n0,50,0\n1,-50,0\n")
    r = _ubot("run", "goals", "--twin", "--bots", 1, "--goals", goals, "--out", tmp_path / "a")
    assert r.returncode == 2 and "'bots' must be >= 2" in r.stderr
    bad = tmp_path / "bad.csv"
    bad.write_text("robot,dx_um,dy_um\n0,50,0\n0,-50,0\n")
    r = _ubot("run", "goals", "--twin", "--bots", 2, "--goals", bad, "--out", tmp_path / "b")
    assert r.returncode == 2 and "row 2: case 0 names robots [0, 0]" in r.stderr
    m0 = tmp_path / "m0.json"
    models[0].save(m0)
    r = _ubot("run", "goals", "--twin", "--bots", 2, "--goals", goals, "--models", f"{m0},{m0}", "--out", tmp_path / "c")
    assert r.returncode == 2 and "cannot be separated" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()  # refused before the run started
