"""`ubot run` on the rig's path (no twin): a serial port and an OpenCV camera.

Here the port is the emulated firmware's pty and the "camera" a rendered video file,
replayed at its frame rate: the loop runs exactly as on a rig, only the bot on screen
does not obey (the video is a recording).
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from ubot.io import runlog
from ubot.vision.render import RenderConfig, render_video
from ubot.vision.calibration import Calibration



@pytest.fixture
def video(tmp_path):
    cfg = RenderConfig(width=640, height=480, diameter_px=28.0, n_particles=0)
    n = 45
    traj = np.column_stack([np.linspace(200, 260, n), np.full(n, 240.0)])[:, None, :]
    path = tmp_path / "bot.avi"
    render_video(path, traj, fps=30.0, cfg=cfg, seed=1)
    return path, n


def test_rig_loop_on_a_pty_and_a_video(emu, video, tmp_path):
    path, n = video
    out = tmp_path / "rig"
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "run", "follow", "--port", emu.port, "--camera", str(path),
                        "--objective", "4", "--path", "line", "--path-size-um", "400", "--quiet", "--out", str(out),
                        # the emulated chip runs slower than real time, and a loaded machine starves it
                        "--link-timeout-s", "3"],
                       capture_output=True, text=True, timeout=300)
    # the recording ends before the path does: the camera "stops", the run ends with the coils off
    assert r.returncode == 1
    assert "end of video" in r.stderr and "coils turned off" in r.stderr and r.stderr.count("\n") == 1
    log = runlog.read(out / "run_log.csv")
    assert n - 3 <= len(log) <= n
    # positions: the rendered track, px -> µm with y up, at the 4x objective's scale
    cal = Calibration.from_objective(4.0)
    assert np.diff(log.x).mean() == pytest.approx(60 / (n - 1) * cal.um_per_px, rel=0.05)
    assert np.all(np.isfinite(log.extra["latency_ms"]))
    rep = json.loads((out / "report.json").read_text())
    assert rep["coils_off"]["by"] == "host"
    assert rep["link"]["acked"] >= len(log) - 5
    assert emu.coils()["coils"][0]["drive"] == 0.0


def test_view_needs_a_gui_build(tmp_path):
    import cv2

    try:
        cv2.namedWindow("probe")
        cv2.destroyAllWindows()
        pytest.skip("this OpenCV has a GUI")
    except cv2.error:
        pass
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "run", "experiment", "--twin", "--view", "--quiet",
                        "--out", str(tmp_path / "v")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "--view needs OpenCV with GUI support" in r.stderr
