"""`ubot run --twin`: the real firmware in simavr drives the simulated rig in the loop.

Runs the CLI as a user would (a subprocess), on small experiments: a few hundred frames
each, 20-60 s of wall time.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ubot.io import runlog

SMALL = ["--twin", "--idle-steps", "30", "--learn-steps", "240", "--sweeps", "2", "--run-steps", "45", "--quiet"]


def _ubot(*args, timeout=900, **kw):
    return subprocess.run([sys.executable, "-m", "ubot.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, **kw)


@pytest.fixture(scope="module")
def experiment(fw_build, tmp_path_factory):
    out = tmp_path_factory.mktemp("twin") / "exp"
    r = _ubot("run", "experiment", *SMALL, "--out", out)
    return out, r


def test_experiment_runs_through_the_whole_chain(experiment):
    out, r = experiment
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["twin"]["kind"] == "mismatched" and cfg["experiment"]["learn_steps"] == 240 and cfg["mode"] == "experiment"
    log = runlog.read(out / "run_log.csv")
    for phase in ("idle", "learn", "baseline", "corrected"):
        assert log.phase_mask(phase).any(), phase
    # tracked positions (synthetic microscope + real tracker) against the plant's truth
    err = np.hypot(log.x - log.extra["x_true"], log.y - log.extra["y_true"])
    assert np.median(err) < 0.05 and err.max() < 0.3
    # the firmware's duties really roll the bot: learn-phase speed ≈ the rig's a0·f (3.3 µm × 10 Hz)
    learn = np.flatnonzero(log.phase_mask("learn") & (log.f > 0))[5:-1]
    v = np.hypot(np.diff(log.extra["x_true"])[learn], np.diff(log.extra["y_true"])[learn]) / np.diff(log.t)[learn]
    assert 28 < np.median(v) < 38
    rep = json.loads((out / "report.json").read_text())
    assert rep["latency"]["p99_ms"] == pytest.approx(np.percentile(log.extra["latency_ms"], 99))
    assert rep["coils_off"]["by"] == "host" and rep["coils_off"]["coils_on_at_end"] is False
    assert rep["latency"]["frames"] == len(log) and rep["latency"]["p99_ms"] > 0
    assert rep["link"]["acked"] >= len(log) - 2
    # the learned model corrects the largest error of the uncorrected controller
    assert rep["table"]["median_vx_error_um_s"]["improvement_pct"] > 20
    assert "Median |vx| error" in r.stdout and "latency capture->sent" in r.stdout


def test_the_log_trains_a_model(experiment, tmp_path):
    out, _ = experiment
    r = _ubot("train", out / "run_log.csv", "-o", tmp_path / "m.json")
    assert r.returncode == 0, r.stderr
    saved = json.loads((out / "model.json").read_text())
    again = json.loads((tmp_path / "m.json").read_text())
    assert again["a0_hat_um"] == pytest.approx(saved["a0_hat_um"], rel=1e-9)


def test_an_existing_run_is_never_overwritten(experiment):
    out, _ = experiment
    before = (out / "run_log.csv").read_bytes()
    r = _ubot("run", "experiment", *SMALL, "--out", out)
    assert r.returncode == 1 and "holds a run already" in r.stderr
    assert (out / "run_log.csv").read_bytes() == before


def _children(pid):
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_sigkill_mid_experiment_leaves_a_readable_log_at_most_a_second_short(fw_build, tmp_path):
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "ubot.cli", "run", "experiment", "--twin", "--idle-steps", "30",
            "--learn-steps", "3000", "--quiet", "--out", str(out)]
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    log_path = out / "run_log.csv"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            if log_path.exists() and log_path.read_bytes().count(b"\n") > 150:  # well into the learning sweep
                break
            assert p.poll() is None, p.stderr.read().decode()
            time.sleep(0.05)
        else:
            pytest.fail("the run did not get going")
        emulators = _children(p.pid)
        assert emulators, "the run's emulator process was not found"
        time.sleep(0.37)
        t_kill = time.time()
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
    log = runlog.read(log_path)
    assert log.phase_mask("learn").sum() > 100
    assert log.extra["t_host_s"][-1] >= t_kill - 1.0  # at most the last second is missing
    # the emulated firmware died with its host (PR_SET_PDEATHSIG)
    for pid in emulators:
        for _ in range(100):
            if not Path(f"/proc/{pid}").exists():
                break
            time.sleep(0.05)
        assert not Path(f"/proc/{pid}").exists()
    r = _ubot("train", log_path, "-o", tmp_path / "m.json")
    assert r.returncode == 0, r.stderr


def test_a_cut_serial_line_stops_the_run_and_the_watchdog_turns_the_coils_off(fw_build, tmp_path):
    out = tmp_path / "unplugged"
    r = _ubot("run", "experiment", *SMALL, "--watchdog-ms", "300", "--twin-unplug-at-s", "3.0", "--out", out)
    assert r.returncode == 1
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ubot run: error: no answer from the firmware"), r.stderr
    assert "watchdog" in err[0]
    rep = json.loads((out / "report.json").read_text())
    off = rep["coils_off"]
    assert off["by"] == "watchdog" and off["coils_on_at_end"] is False
    # the firmware's 300 ms command watchdog (it trips past 300 ms on a 1 ms clock), not the host
    assert 0.300 < off["off_after_last_byte_s"] <= 0.306
    log = runlog.read(out / "run_log.csv")
    assert 3.0 <= log.t[-1] <= 3.0 + 0.25 + 0.1  # stopped within the link timeout of the cut


def test_follow_a_square_closed_loop_beats_open_loop(experiment, tmp_path):
    # With the learned model the path is traced at the bot's learned speed; what is left
    # open loop (drift error, GP residual, noise) adds up, and the feedback removes it.
    model = experiment[0] / "model.json"
    rms = {}
    for gain in (0.0, 3.0):
        out = tmp_path / f"follow-{gain}"
        r = _ubot("run", "follow", "--twin", "--path", "square", "--path-size-um", "40", "--model", model,
                  "--feedback-gain-per-s", gain, "--quiet", "--out", out)
        assert r.returncode == 0, r.stderr
        rep = json.loads((out / "report.json").read_text())
        assert rep["follow"]["reference"] == "square" and rep["follow"]["method"] == "corrected"
        assert runlog.read(out / "run_log.csv").phase_mask("follow").sum() > 100
        rms[gain] = rep["follow_metrics"]["rms_error_um"]
    assert rms[3.0] < 0.7 * rms[0.0], rms


def test_emulator_lockstep_holds_time_still_between_runs(fw_build):
    from ubot.firmware.emulator import Emulator

    with Emulator.start(elf=fw_build / "avr" / "ubot_fw.elf", emulator=fw_build / "ubot_emu", speed=0) as emu:
        emu.stream(4)
        c0 = emu.lockstep(True)
        emu.drain()  # what the stream kept before the clock stopped
        time.sleep(0.3)
        assert emu.cycle() == c0  # paused: no emulated time passes
        r = emu.run_until(c0 + 160_000)  # 10 ms
        assert r["cycle"] >= c0 + 160_000 and r["cycle"] - (c0 + 160_000) < 200
        n = len(r["samples"])
        assert 23 <= n <= 27  # 100 synthesis ticks in 10 ms, every 4th kept
        assert emu.drain()["samples"] == []
        emu.lockstep(False)
        time.sleep(0.3)
        assert emu.cycle() > r["cycle"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_end_the_run_with_the_coils_off(fw_build, tmp_path, sig):
    out = tmp_path / "stopped"
    # a learning sweep 10x the others': the signal, sent once 60 rows are logged, must land in
    # it even on a loaded machine (with SMALL's 240 steps a fresh clone's full suite once
    # finished the sweep before the test's poll woke); the run never gets that far
    args = [*SMALL]
    args[args.index("--learn-steps") + 1] = "2400"
    # its own process group, signalled as a whole: what a Ctrl-C at a terminal does
    p = subprocess.Popen([sys.executable, "-m", "ubot.cli", "run", "experiment", *args, "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            log = out / "run_log.csv"
            if log.exists() and log.read_bytes().count(b"\n") > 60:  # the learning sweep is on
                break
            time.sleep(0.05)
        os.killpg(p.pid, sig)
        _, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr
    assert "interrupted; coils off" in stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["coils_off"]["by"] == "host" and rep["coils_off"]["coils_on_at_end"] is False
    assert runlog.read(out / "run_log.csv").phase_mask("learn").any()


def test_a_cut_line_while_idle_reports_the_coils_were_off(fw_build, tmp_path):
    out = tmp_path / "unplugged-idle"
    r = _ubot("run", "experiment", *SMALL, "--twin-unplug-at-s", "0.3", "--out", out)
    assert r.returncode == 1 and "no answer from the firmware" in r.stderr and "the coils were off" in r.stderr
    off = json.loads((out / "report.json").read_text())["coils_off"]
    assert off["by"] == "already off" and off["coils_on_at_end"] is False


def test_free_f_experiment_steers_with_frequency_too(fw_build, tmp_path):
    out = tmp_path / "free-f"
    r = _ubot("run", "experiment", "--twin", "--free-f", "--idle-steps", "30", "--learn-steps", "400",
              "--run-steps", "45", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    log = runlog.read(out / "run_log.csv")
    learn = log.phase_mask("learn") & (log.f > 0)
    np.testing.assert_allclose(np.unique(log.f[learn]), [5.0, 6.25, 7.5, 8.75, 10.0, 11.25, 12.5])
    for method in ("baseline", "corrected"):
        f = log.f[log.phase_mask(method) & (log.f > 0)]
        assert np.all((f >= 5.0) & (f <= 12.5)) and np.ptp(f) > 0.05, method
    model = json.loads((out / "model.json").read_text())
    assert "f_scaled" in model["features"]["names"]
    rep = json.loads((out / "report.json").read_text())
    assert rep["table"]["median_vx_error_um_s"]["improvement_pct"] > 20


def test_demo_twin_reports_both_side_by_side(fw_build, tmp_path):
    out = tmp_path / "demo"
    r = _ubot("demo", "--twin", "--trials", "2", "--twin-trials", "1", "--idle-steps", "30", "--learn-steps", "240",
              "--run-steps", "45", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "Digital twin (firmware in simavr, 1 trials per controller)" in r.stdout
    assert "Improvement, twin minus simulation" in r.stdout
    m = json.loads((out / "metrics.json").read_text())
    tw = m["twin"]
    for key, row in tw["table"].items():
        assert tw["improvement_difference_pp"][key] == pytest.approx(row["improvement_pct"] - m["table"][key]["improvement_pct"])
    assert tw["coils_off"]["by"] == "host" and (out / "twin" / "run_log.csv").exists()
    assert (out / "twin_trajectories.png").stat().st_size > 10_000
    assert "Digital twin: the same experiment" in (out / "report.html").read_text()


@pytest.fixture(scope="module")
def experiment_seed1(fw_build, tmp_path_factory):
    out = tmp_path_factory.mktemp("twin1") / "exp"
    r = _ubot("run", "experiment", *SMALL, "--seed", "1", "--out", out)
    assert r.returncode == 0, r.stderr
    return out, r


# seed 1's model once set off round the cell's outside (19-21 um, 5x the bound): its route
# was chosen but the plan, ambiguous then, was not restarted onto it
@pytest.mark.parametrize("trained", ["experiment", "experiment_seed1"])
def test_follow_with_the_mpc_around_a_cell(trained, request, tmp_path):
    # The figure-8 through the whole chain with the MPC, a cell on the path, drawn on the
    # twin's slide and found in the frame (--obstacles detect): the run keeps clear of it
    # and close to the best any collision-free path can do (latency is reported by ubot
    # run, not asserted here).
    model = request.getfixturevalue(trained)[0] / "model.json"
    cells = tmp_path / "cells.csv"
    cells.write_text("x_um,y_um,radius_um\n")  # filled in below, once the start is known
    rms = {}
    for planner in ("corrected", "mpc"):
        out = tmp_path / f"follow-{planner}"
        args = ["run", "follow", "--twin", "--path", "figure8", "--path-size-um", "60", "--model", model,
                "--planner", planner, "--quiet", "--out", out]
        if planner == "mpc":
            log0 = runlog.read(tmp_path / "follow-corrected" / "run_log.csv")
            m = log0.phase_mask("follow")
            # a cell on the reference's quarter point (a lemniscate 60 µm wide from the start)
            x0, y0 = log0.extra["x_ref"][m][0], log0.extra["y_ref"][m][0]
            cells.write_text(f"x_um,y_um,radius_um\n{x0 + 30.0:.3f},{y0:.3f},4\n")
            args += ["--obstacles", "detect", "--twin-cells", cells]
        r = _ubot(*args)
        assert r.returncode == 0, r.stderr
        rep = json.loads((out / "report.json").read_text())
        assert rep["follow"]["planner"] == planner
        rms[planner] = rep["follow_metrics"]["rms_error_um"]
    found = np.array(rep["follow"]["obstacles"]).reshape(-1, 3)
    d = np.hypot(found[:, 0] - (x0 + 30.0), found[:, 1] - y0)
    assert d.min() < 0.5 and 3.8 <= found[np.argmin(d), 2] <= 4.6, found  # found in the frame, at its size
    assert rep["latency"]["frames"] > 100
    x, y, r_cell = (float(v) for v in cells.read_text().splitlines()[1].split(","))
    clear = {}
    for planner in rms:
        log = runlog.read(tmp_path / f"follow-{planner}" / "run_log.csv")
        m = log.phase_mask("follow")
        clear[planner] = float(np.min(np.hypot(log.extra["x_true"][m] - x, log.extra["y_true"][m] - y))) - r_cell - 12.0
    # the cell sits on the path: open loop runs into it, and no collision-free path can keep
    # closer to the reference than the projection bound; the MPC keeps clear, on the short
    # way round (the long way loses the path: about 20 um rms)
    ref = np.column_stack([log.extra["x_ref"][m], log.extra["y_ref"][m]])
    bound = float(np.sqrt(np.mean(np.clip(r_cell + 12.0 - np.hypot(ref[:, 0] - x, ref[:, 1] - y), 0, None) ** 2)))
    assert clear["corrected"] < 0 and clear["mpc"] > 0, clear
    # the long way round is ~20 um (~5x the bound); the short way is ~6 um (1.56-1.6x; the
    # barrier on the applied command costs ~0.1 um of it). The route choice can hesitate:
    # with the model trained on this sweep (tracking noise learned as 0.020 um) the MPC sets
    # off the long way for ~8 frames, then turns back (8.5 um, 2.2x); with that noise set to
    # 0.015 or 0.030 um it goes the short way at once (6.10, 5.98 um). A planner weakness,
    # in the note of issue #12; the bound still fails the long way round
    assert rms["mpc"] < 2.4 * bound, (rms, bound)
