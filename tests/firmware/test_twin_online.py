"""`ubot run experiment --twin --online`: the corrected runs' model keeps learning in the
loop (real firmware in simavr), on a twin whose drift steps and ramps after training."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ubot.io import runlog

DRIFT_CHANGE = ["--twin-drift-change-at-s", "10", "--twin-drift-step-um-s", "2,-1.5", "--twin-drift-ramp-um-s2",
                "0.1,0.05"]
RUN = ["--twin", "--idle-steps", "30", "--learn-steps", "240", "--sweeps", "2", "--run-steps", "90", "--trials", "1",
       "--quiet", *DRIFT_CHANGE]


def _start(out, *extra):
    return subprocess.Popen([sys.executable, "-m", "ubot.cli", "run", "experiment", *RUN, *extra, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _report(proc, out):
    try:
        _, err = proc.communicate(timeout=900)
    finally:
        proc.kill()
    assert proc.returncode == 0, err[-2000:]
    return json.loads((out / "report.json").read_text())


@pytest.mark.slow
def test_online_model_follows_the_changing_drift_in_the_twin(fw_build, tmp_path):
    # the two runs side by side (one core each): the same rig, seeds and frame clock
    procs = {"offline": _start(tmp_path / "offline"), "online": _start(tmp_path / "online", "--online", "5")}
    offline, online = (_report(procs[k], tmp_path / k) for k in ("offline", "online"))
    info = online["experiment"]["online"]
    assert info["updates"] > 150 and info["tau_s"] == 5.0
    assert (tmp_path / "online" / "model_online.json").is_file() and not (tmp_path / "offline" / "model_online.json").exists()
    assert online["rig"]["drift_step_um_s"] == [2.0, -1.5]
    table = {k: {row: r["table"][row]["corrected"] for row in ("final_position_error_um", "median_vx_error_um_s")}
             for k, r in (("off", offline), ("on", online))}
    # the same rig, seeds and frames: the offline model's drift is ~3 um/s off by the trial
    # (measured: 9.36 -> 6.03 um and 3.46 -> 2.04 um/s; |vy| 1.87 -> 2.13, the fixed f's trade)
    for row in table["off"]:
        assert table["on"][row] < 0.8 * table["off"][row], table
    # its drift state followed the twin's drift: the change since training, each axis
    from ubot.sim.physics import RigParams, drift_at

    rig = RigParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in online["rig"].items()})
    t_end = runlog.read(tmp_path / "online" / "run_log.csv").t[-1]
    true_change = drift_at(rig, t_end) - drift_at(rig, 0.0)
    trained = np.array(json.loads((tmp_path / "online" / "model.json").read_text())["drift_hat_um_s"])
    learned = np.array(json.loads((tmp_path / "online" / "model_online.json").read_text())["drift_hat_um_s"])
    assert np.all(np.abs(learned - trained - true_change) < 0.5 * np.abs(true_change)), (learned - trained, true_change)
    # the loop measured every frame's latency (against the budget: bench/loop/bench_latency.py --online)
    lat = online["latency"]
    assert lat["frames"] > 300 and 0 < lat["p50_ms"] <= lat["p99_ms"] <= lat["max_ms"]
