"""The planner from the user's side: ``ubot bench tracking``, ``ubot demo --planner mpc``,
``ubot run follow --planner/--obstacles`` settings, on ubot's simulator."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ubot import HAVE_CORE
from ubot.experiment import tracking
from ubot.loop.config import ConfigError, resolve
from ubot.loop.inputs import RunInputs
from ubot.loop.programs import follow_policy
from ubot.policies import Corrected, Feedback, Mpc

pytestmark = pytest.mark.skipif(not HAVE_CORE, reason="the MPC needs the C++ core")


def _ubot(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "ubot.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


BENCH_ARGS = ["bench", "tracking", "--rigs", "1", "--scales", "1", "--bots", "24um", "--references", "circle,course",
              "--controllers", "corrected,feedback,mpc", "--learn-steps", "600", "--jobs", "1", "--quiet"]


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    r = _ubot(*BENCH_ARGS, "-o", out)
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "tracking.json").read_text())
    return out, r, {(s["reference"], s["controller"]): s for s in res["summary"]}


@pytest.mark.slow  # the bench fixture runs the tracking benchmark (~30 s)
def test_bench_tracking_writes_json_and_refuses_to_overwrite(bench):
    out, r, cells = bench
    assert set(cells) == {("circle", c) for c in ("corrected", "feedback", "mpc", "oracle", "oracle_fb")} | {
        ("course", c) for c in ("corrected", "feedback", "mpc", "oracle_fb")}
    for key in ("rms_path_error_um", "final_position_error_um", "median_vx_error_um_s", "median_vy_error_um_s"):
        assert np.isfinite(cells[("circle", "mpc")][key])
    # closed loop beats open loop; feedback runs into the course's cells
    assert cells[("circle", "mpc")]["rms_path_error_um"] < 0.2 * cells[("circle", "corrected")]["rms_path_error_um"]
    assert cells[("course", "feedback")]["collisions"] > 0
    assert "MPC/feedback" in r.stdout and "course" in r.stdout
    again = _ubot(*BENCH_ARGS, "-o", out)
    assert again.returncode == 2 and "exists already" in again.stderr and again.stderr.count("\n") == 1
    bad = _ubot("bench", "tracking", "--references", "spiral", "--quiet")
    assert bad.returncode == 2 and "unknown reference 'spiral'" in bad.stderr


@pytest.mark.slow  # the bench fixture runs the tracking benchmark (~30 s)
def test_bench_course_mpc_keeps_clear(bench):
    # On this rig, with the structured learner's model; the default grid still has rigs where
    # the MPC's soft margin lets it touch a cell (issue #12)
    cells = bench[2]
    mpc = cells[("course", "mpc")]
    print(f"course: mpc {mpc['collisions']} contacts, clearance {mpc['min_clearance_um']:.2f} um; "
          f"feedback {cells[('course', 'feedback')]['collisions']} contacts")
    assert mpc["collisions"] == 0 and mpc["min_clearance_um"] > 0


@pytest.mark.slow  # the bench fixture runs the tracking benchmark (~30 s)
def test_bench_reports_the_floor_and_traces_what_the_rig_can_follow(bench):
    cells = bench[2]
    floor = cells[("circle", "mpc")]["floor_rms_um"]
    # the 24 µm bot (D = 0.018 µm²/s) seen through 0.1 µm of tracking noise at 30 fps
    assert floor == pytest.approx(0.091, abs=0.002)
    for ctl in ("feedback", "mpc"):  # no controller beats the floor (its own noise, one run)
        assert cells[("circle", ctl)]["rms_path_error_um"] > 0.8 * floor
    assert "MPC/floor" in bench[1].stdout and "floor" in bench[1].stdout


def test_reach_floor_and_redrawn_rigs():
    import dataclasses
    import math

    from ubot.sim.oracle import reach_um_s, tracking_floor_um
    from ubot.sim.physics import RigParams

    nominal = RigParams.nominal()
    # the nominal rig rolls a0·f in every direction: its reach is a0·f_max
    assert reach_um_s(nominal, math.pi / 2, (5.0, 12.5)) == pytest.approx(nominal.a0_um * 12.5, rel=1e-3)
    # a drift faster than the bot leaves the upstream direction out of reach
    assert reach_um_s(dataclasses.replace(nominal, drift_um_s=(60.0, 0.0)), math.pi / 2, (5.0, 12.5)) == 0.0
    assert tracking_floor_um(nominal, 1 / 30) == 0.0  # no noise, no floor
    rig = dataclasses.replace(nominal, brownian=True, tracking_noise_um=0.1)
    q, r = 2 * rig.diffusion_um2_s / 30, 0.01
    p = 0.5 * (q + math.sqrt(q * q + 4 * q * r))
    assert tracking_floor_um(rig, 1 / 30) == pytest.approx(math.sqrt(2 * p))
    lagged = dataclasses.replace(rig, command_lag_s=0.1)  # 3 frames of diffusion no command can undo
    assert tracking_floor_um(lagged, 1 / 30) == pytest.approx(math.sqrt(2 * (p + 3 * q)))
    # scale 2, seed 201: a weak coil pair puts every learned f past the step-out; redrawn
    seeds, passed = tracking._followable_seeds(200, 2, 2.0, (5.0, 12.5))
    assert seeds == [200, 202] and passed == 1
    with pytest.raises(ValueError, match="lag_frames"):
        tracking.run(lag_frames=-1.0, progress=False, say=lambda *a: None)


def test_cells_are_detected_in_a_frame_and_kept_while_a_bot_covers_them():
    from ubot.vision.calibration import Calibration
    from ubot.vision.cells import CellMap, detect_cells
    from ubot.vision.render import Microscope, RenderConfig

    cfg = RenderConfig(n_particles=0)
    cal = Calibration.from_objective(10.0, origin_px=(cfg.width / 2, cfg.height / 2))
    bot_d = cfg.diameter_px * cal.um_per_px
    cells = np.array([[50.0, 0.0, 5.0], [108.0, 50.0, 5.0], [50.0, 100.0, 3.0], [-9.0, 60.0, 8.0]])
    scope = Microscope(cfg, seed=0, calibration=cal)
    scope.place_cells_um(cells)

    def match(found):
        d = np.hypot(found[:, None, 0] - cells[None, :, 0], found[:, None, 1] - cells[None, :, 1])
        return found[np.argmin(d, axis=0)], d.min(axis=0)

    found = detect_cells(scope.render_um([[0.0, 0.0]]), cal, [[0.0, 0.0]], bot_d)
    near, dist = match(found)
    assert np.all(dist < 0.5), found  # every cell, at its place (µm) ...
    assert np.all(np.abs(near[:, 2] - cells[:, 2]) < 0.3), found  # ... and size
    assert not np.any(np.hypot(found[:, 0], found[:, 1]) < bot_d), found  # not the bot
    # a bot beside a cell hides part of it: the map keeps the cell as it was seen whole
    cmap = CellMap(cal, bot_d)
    cmap.update(scope.render_um([[0.0, 0.0]]), [[0.0, 0.0]])
    beside = [[50.0 - 5.0 - 0.5 * bot_d - 1.0, 0.0]]
    kept = cmap.update(scope.render_um(beside), beside)
    near, dist = match(kept)
    assert dist[0] < 0.5 and near[0, 2] >= 5.0 - 0.3, kept
    assert len(kept) == len(cells), kept


def test_score_counts_collisions_and_clearance():
    cells = np.array([[10.0, 0.0, 2.0]])
    p = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [15.0, 0.0], [10.0, 0.5], [30.0, 0.0]])
    r = p.copy()
    v = np.zeros((len(p) - 1, 2))
    s = tracking._score(p, r, v, 1.0, cells, 3.0)
    assert s["collisions"] == 2 and s["min_clearance_um"] == pytest.approx(-5.0) and s["rms_path_error_um"] == 0
    # the steady rms leaves out the first second: an error only at the start is not in it
    r[0, 0] += 3.0
    s = tracking._score(p, r, v, 1.0, cells, 3.0)
    assert s["rms_path_error_um"] == pytest.approx(3.0 / np.sqrt(6)) and s["steady_rms_path_error_um"] == 0


def test_run_follow_settings_pick_the_policy(model_file, tmp_path):
    base = {"mode": "follow", "twin": True, "model": str(model_file)}
    assert isinstance(follow_policy(resolve(overrides=base)), Corrected)
    fb = follow_policy(resolve(overrides={**base, "feedback_gain_per_s": 4.0}))
    assert isinstance(fb, Feedback) and fb.settings.gain_per_s == 4.0
    mpc = follow_policy(resolve(overrides={**base, "planner": "mpc", "fps": 20.0, "bot_diameter_um": 10.0}))
    assert isinstance(mpc, Mpc) and mpc.horizon == 20 and mpc.settings.bot_radius_um == 5.0
    cells = tmp_path / "cells.csv"
    cells.write_text("x_um,y_um,radius_um\n10,20,4\n")
    opened = RunInputs.open(resolve(overrides={**base, "planner": "mpc", "obstacles": str(cells)}))
    assert opened.obstacles_um.tolist() == [[10, 20, 4]] and opened.cells_um.tolist() == [[10, 20, 4]]
    assert opened.model.a0_hat_um > 0
    opened = RunInputs.open(resolve(overrides={**base, "planner": "mpc", "obstacles": "detect", "twin_cells": str(cells)}))
    assert opened.obstacles_um is None and opened.cells_um.shape == (1, 3)
    for over, msg in (({"planner": "spline"}, "'planner' must be one of"),
                      ({"planner": "mpc", "model": ""}, "mpc needs a trained model"),
                      ({"obstacles": str(tmp_path / "none.csv")}, "'obstacles' must be an existing CSV"),
                      ({"twin_cells": str(tmp_path / "none.csv")}, "'twin_cells' must be an existing CSV"),
                      ({"model": str(cells)}, "'model'"),
                      ({"twin": False, "port": "/dev/null", "camera": "file:x.avi", "twin_cells": str(cells)}, "needs --twin")):
        with pytest.raises(ConfigError, match=msg):
            RunInputs.open(resolve(overrides={**base, **over}))
    cells.write_text("x_um,y_um,radius_um\n10,20,-4\n")
    with pytest.raises(ConfigError, match="line 2"):
        RunInputs.open(resolve(overrides={**base, "obstacles": str(cells)}))


@pytest.mark.slow
def test_demo_planner_mpc_draws_every_controller(tmp_path):
    r = _ubot("demo", "--planner", "mpc", "--trials", "2", "--learn-steps", "900", "--quiet", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    scores = m["planner"]["scores"]
    assert set(scores) == {"figure8", "course"} and set(scores["course"]) == {"baseline", "corrected", "feedback", "mpc"}
    # the MPC's margin is a soft cost: it may still touch a cell (issue #12), never more than feedback
    assert scores["course"]["mpc"]["collisions"] <= scores["course"]["feedback"]["collisions"]
    assert scores["figure8"]["mpc"]["rms_path_error_um"] < scores["figure8"]["corrected"]["rms_path_error_um"]
    assert (tmp_path / "planner.png").stat().st_size > 10_000
    assert "planner, course:" in r.stdout
