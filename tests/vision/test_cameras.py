"""Camera backends (``ubot.vision.cameras``): spec parsing, the entry-point registry, and
the pylon backend against pypylon's own camera emulation (``PYLON_CAMEMU``)."""
import os

os.environ.setdefault("PYLON_CAMEMU", "1")  # before pylon starts: it offers one emulated camera

import subprocess
import sys

import cv2
import numpy as np
import pytest

from ubot.vision import cameras
from ubot.vision.cameras import CameraError, CameraSettings, open_camera, parse_roi, parse_spec

EMULATED = "0815-0000"  # the serial pylon gives its first emulated camera


def test_specs_old_and_new():
    assert parse_spec("0") == ("opencv", "0", {})
    assert parse_spec("rtsp://scope/1") == ("opencv", "rtsp://scope/1", {})
    assert parse_spec("runs/a.mp4") == ("file", "runs/a.mp4", {})
    assert parse_spec("file:C:/x.mp4")[0] == "file"
    assert parse_spec("pylon:0815-0000?ExposureAuto=Off&Gain=3") == (
        "pylon", "0815-0000", {"ExposureAuto": "Off", "Gain": "3"})
    with pytest.raises(CameraError, match="unknown backend 'basler'"):
        parse_spec("basler:0")
    with pytest.raises(CameraError, match="empty"):
        parse_spec("")
    assert parse_roi("0,8,320,240") == (0, 8, 320, 240)
    for bad in ("1,2,3", "a,b,c,d", "0,0,0,10", "-1,0,4,4"):
        with pytest.raises(CameraError, match="ROI"):
            parse_roi(bad)


def test_builtin_backends_are_entry_points():
    from importlib.metadata import entry_points

    eps = {ep.name: ep.value for ep in entry_points(group=cameras.GROUP)}
    assert eps == cameras.BUILTIN  # the installed metadata and the fallback table agree
    for name in cameras.BUILTIN:
        assert hasattr(cameras.backend_class(name), "list")


def test_missing_sdks_say_what_to_install():
    for name, needle in (("spinnaker", "Spinnaker SDK"), ("genicam", "ubot[genicam]")):
        try:
            __import__({"spinnaker": "PySpin", "genicam": "harvesters"}[name])
            continue  # installed here: nothing to check
        except ImportError:
            pass
        with pytest.raises(CameraError, match=needle.replace("[", r"\[").replace("]", r"\]")) as e:
            open_camera(f"{name}:0" if name == "spinnaker" else "genicam:/nonexistent.cti#0")
        assert "\n" not in str(e.value)


def test_file_camera_crops_to_the_roi(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for i in range(5):
        w.write(np.full((48, 64, 3), 10 * i, np.uint8))
    w.release()
    cam = open_camera(f"file:{path}", CameraSettings(roi=(4, 2, 32, 16)))
    try:
        assert cam.next().image.shape[:2] == (16, 32) and cam.fps == pytest.approx(20.0)
    finally:
        cam.close()
    with pytest.raises(CameraError, match="no such file"):
        open_camera(f"file:{tmp_path / 'missing.mp4'}")


pylon = pytest.importorskip("pypylon.pylon", reason="pypylon not installed (pip install 'ubot[basler]')")


def test_pylon_lists_the_emulated_camera():
    found = [(b, spec) for b, spec, _ in cameras.list_cameras() if b == "pylon"]
    assert ("pylon", f"pylon:{EMULATED}") in found
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "cameras"], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYLON_CAMEMU": "1"})
    assert r.returncode == 0 and f"pylon:{EMULATED}" in r.stdout


def test_pylon_exposure_roi_rate_and_timestamps():
    settings = CameraSettings(exposure_us=2500, gain_db=2.0, roi=(16, 8, 320, 240), fps=40.0)
    cam = open_camera(f"pylon:{EMULATED}", settings)
    try:
        assert cam.applied["exposure_us"] == pytest.approx(2500)
        assert cam.applied["gain_db"] == pytest.approx(2.0, abs=0.05)
        assert cam.applied["roi"] == (16, 8, 320, 240)
        assert cam.applied["fps"] == pytest.approx(40.0)
        assert cam.fps == pytest.approx(40.0, rel=0.01)  # what the camera says it will deliver
        frames = [cam.next() for _ in range(12)]
    finally:
        cam.close()
    assert all(fr.image.shape == (240, 320) and fr.image.dtype == np.uint8 for fr in frames)
    t = np.array([fr.t_s for fr in frames])
    assert np.all(np.diff(t) > 0)  # monotonic
    # the camera's frame counter: increasing (a gap is a frame the loop did not take)
    assert np.all(np.diff([fr.camera_frame for fr in frames]) >= 1)
    if frames[0].t_camera_s is None:  # pylon's emulation stamps 0: the host's clock stands in
        assert all(fr.t_camera_s is None for fr in frames)
    else:  # a real camera: the loop's clock is its hardware clock
        t_cam = np.array([fr.t_camera_s for fr in frames])
        assert np.all(np.diff(t_cam) > 0) and np.allclose(np.diff(t), np.diff(t_cam))
    # frames never come faster than the set rate (a loaded host may make them slower)
    assert np.median(np.diff(t)) >= 0.5 / 40.0


def test_pylon_serves_a_folder_of_images_and_names_bad_features(tmp_path):
    img = np.full((120, 160), 200, np.uint8)
    cv2.circle(img, (60, 70), 12, 30, -1)
    cv2.imwrite(str(tmp_path / "f0.png"), img)
    cam = open_camera(f"pylon:{EMULATED}?TestImageSelector=Off&ImageFilename={tmp_path}&ImageFileMode=On",
                      CameraSettings(roi=(0, 0, 160, 120)))
    try:
        got = cam.next().image
    finally:
        cam.close()
    assert got.shape == (120, 160) and np.array_equal(got, img)
    with pytest.raises(CameraError, match="no feature 'NoSuchFeature'"):
        open_camera(f"pylon:{EMULATED}?NoSuchFeature=1")
    with pytest.raises(CameraError, match=r"no such camera \(found: .*0815-0000"):
        open_camera("pylon:9999-9999")
    with pytest.raises(CameraError, match="ExposureTime .* outside the camera's range"):
        open_camera(f"pylon:{EMULATED}", CameraSettings(exposure_us=1e9))


def test_run_settings_refuse_bad_cameras_before_anything_starts():
    from ubot.loop.config import ConfigError, resolve

    for over, needle in (({"camera": "basler:0"}, "unknown backend 'basler'"),
                         ({"camera": "0", "camera_roi": "1,2"}, "camera_roi"),
                         ({"camera": "0", "camera_exposure_us": -5.0}, "camera_exposure_us")):
        with pytest.raises(ConfigError, match=needle):
            resolve(None, {"port": "/dev/nonexistent-ubot-port", **over})
    with pytest.raises(ConfigError, match="camera_roi"):  # the twin too: a typo is a typo
        resolve(None, {"twin": True, "camera_roi": "0,0,0,0"})
