"""`ubot run experiment --twin --online`: the corrected runs' model keeps learning in the
loop (real firmware in simavr), on a twin whose drift steps and ramps after training."""
import json
import subprocess
import sys

import pytest

DRIFT_CHANGE = ["--twin-drift-change-at-s", "10", "--twin-drift-step-um-s", "2,-1.5", "--twin-drift-ramp-um-s2",
                "0.1,0.05"]
RUN = ["--twin", "--idle-steps", "30", "--learn-steps", "240", "--sweeps", "1", "--run-steps", "90", "--trials", "1",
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
    final = {k: r["table"]["final_position_error_um"]["corrected"] for k, r in (("off", offline), ("on", online))}
    # the same rig, seeds and frames: the offline model's drift is 2.5 um/s off by the trials
    assert final["on"] < 0.8 * final["off"], final
    lat = online["latency"]
    assert lat["p99_ms"] < lat["frame_budget_ms"]
