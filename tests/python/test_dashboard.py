"""The live dashboard's server (``ubot.loop.dashboard``) fed as the loop feeds it."""
import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from ubot.loop.config import ConfigError, resolve
from ubot.loop.dashboard import Dashboard, DashboardError, parse_address
from ubot.vision.calibration import Calibration
from ubot.vision.sources import Frame


def _get(url, data=None, headers=None):
    req = urllib.request.Request(url, data=data, headers=headers or {}, method="POST" if data is not None else "GET")
    with urllib.request.urlopen(req, timeout=10) as r:
        return r.status, r.read()


def _feed(dash, n=40):
    dash.cal = Calibration(um_per_px=1.0, origin_px=(160, 120))
    for i in range(n):
        img = np.full((240, 320), 180, np.uint8)
        phase = "idle" if i < 10 else "baseline"
        row = {"t": i / 30, "phase": phase, "alpha": 0.1 * i, "f": 0.0 if phase == "idle" else 2.0,
               "trial": 0 if phase == "baseline" else -1, "vx_des": 30.0, "vy_des": 0.0, "latency_ms": 1.0 + i % 3}
        dash.show(Frame(i / 30, img), np.array([i * 1.0, 5.0]), row)
    dash.show(Frame(n / 30, img), np.array([n * 1.0, 5.0]), {"t": n / 30, "phase": "return", "f": 1.0})


def test_state_frame_and_stop_on_loopback():
    dash = Dashboard("127.0.0.1:0", total_frames=100, mode="experiment")
    try:
        assert dash.token is None and dash.url.startswith("http://127.0.0.1:")
        with pytest.raises(urllib.error.HTTPError) as e:
            _get(dash.url + "frame.jpg")
        assert e.value.code == 503  # no frame yet
        _feed(dash)
        code, body = _get(dash.url + "state.json")
        st = json.loads(body)
        assert st["frames"] == 41 and st["phase"] == "return" and st["total_frames"] == 100
        assert st["latency_ms"]["p99"] == pytest.approx(3.0, abs=0.05)
        assert [t["method"] for t in st["trials"]] == ["baseline"] and st["trials"][0]["frames"] == 30
        # the bot moved 1 um per frame at 30 fps where 30 um/s was asked: no velocity error
        assert st["trials"][0]["median_vx_error_um_s"] == pytest.approx(0.0, abs=1e-6)
        code, body = _get(dash.url + "frame.jpg")
        img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (240, 320, 3)
        red = (img[:, :, 2] > 150) & (img[:, :, 1] < 100)
        assert red.sum() > 50  # the tracked path is drawn
        code, body = _get(dash.url, None)
        assert b"Stop" in body and b"/state.json" in body
        assert not dash.stop_requested.is_set()
        _get(dash.url + "stop", data=b"")
        assert dash.stop_requested.is_set()
    finally:
        dash.close()


def test_beyond_loopback_needs_the_flag_and_the_token():
    with pytest.raises(DashboardError, match="beyond loopback"):
        Dashboard("0.0.0.0:0")
    with pytest.raises(ConfigError, match="dashboard-remote"):
        resolve(None, {"twin": True, "dashboard": "0.0.0.0:8765"})
    with pytest.raises(ConfigError, match="dashboard"):
        resolve(None, {"twin": True, "dashboard": "nohost:port"})
    dash = Dashboard("0.0.0.0:0", remote=True)
    try:
        port = dash.server.server_address[1]
        base = f"http://127.0.0.1:{port}/"
        for path, data in (("", None), ("state.json", None), ("frame.jpg", None), ("stop", b"")):
            with pytest.raises(urllib.error.HTTPError) as e:
                _get(base + path, data)
            assert e.value.code == 403
            with pytest.raises(urllib.error.HTTPError) as e:
                _get(base + path + "?token=wrong", data)
            assert e.value.code == 403
        assert not dash.stop_requested.is_set()
        assert _get(base + "state.json?token=" + dash.token)[0] == 200
        assert _get(base + "state.json", headers={"X-Ubot-Token": dash.token})[0] == 200
        _get(base + "stop", b"", headers={"X-Ubot-Token": dash.token})
        assert dash.stop_requested.is_set()
    finally:
        dash.close()


def test_addresses():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("localhost:1") == ("localhost", 1)
    assert parse_address("[::1]:80") == ("::1", 80)
    for bad in ("x", "1:99999", ""):
        with pytest.raises(DashboardError):
            parse_address(bad)
