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


def test_rig_loop_on_a_basler_camera_logs_its_timestamps(emu, tmp_path):
    """The same loop with a Basler camera through pypylon: pylon's emulated camera serves
    a rendered frame of a bot (a folder of images), and every row carries the camera's
    frame counter and, where the camera has one (the emulation has not), its hardware
    timestamp."""
    pytest.importorskip("pypylon.pylon", reason="pypylon not installed (pip install 'ubot[basler]')")
    import cv2
    from ubot.vision.render import render_frame

    cfg = RenderConfig(width=640, height=480, diameter_px=28.0, n_particles=0)
    frames = tmp_path / "frames"
    frames.mkdir()
    img = render_frame(np.array([[320.0, 240.0]]), np.random.default_rng(0), cfg)
    cv2.imwrite(str(frames / "f0.png"), img)
    out = tmp_path / "rig"
    spec = f"pylon:0815-0000?TestImageSelector=Off&ImageFilename={frames}&ImageFileMode=On"
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "run", "follow", "--port", emu.port, "--camera", spec,
                        "--camera-roi", "0,0,640,480", "--camera-exposure-us", "5000", "--fps", "20",
                        "--objective", "4", "--path", "line", "--path-size-um", "40", "--quiet", "--out", str(out),
                        "--link-timeout-s", "3"],
                       capture_output=True, text=True, timeout=300, env={**__import__("os").environ, "PYLON_CAMEMU": "1"})
    assert r.returncode == 0, r.stderr
    log = runlog.read(out / "run_log.csv")
    assert len(log) > 10
    # every row carries the camera's frame counter (from the camera, so it may skip)...
    assert np.all(log.extra["camera_frame"] >= 0) and np.all(np.diff(log.extra["camera_frame"]) >= 1)
    t_cam = log.extra["t_camera_s"]
    if np.all(t_cam == -1):  # ...and its hardware timestamp, which pylon's emulation does not have
        pass
    else:
        assert np.all(np.diff(t_cam) > 0) and np.allclose(np.diff(log.t), np.diff(t_cam))
    rep = json.loads((out / "report.json").read_text())
    assert rep["camera"]["name"].startswith("pylon:0815-0000") and rep["camera"]["applied"]["exposure_us"] == 5000
    assert rep["camera"]["applied"]["fps"] == pytest.approx(20.0)
    assert rep["coils_off"]["by"] == "host"
