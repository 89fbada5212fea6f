"""``ubot run --dashboard [HOST:]PORT``: the run, live, in a browser.

The loop only hands over references (``show``: O(1), under a lock held for a few list
appends); the server's own threads copy, draw and encode the frame when the page asks
for one, so a slow page loses frames, the controller never does.  The server is the
standard library's ``ThreadingHTTPServer``: one page, three small endpoints and a
handful of clients need no framework, and nothing new to install on a rig's PC.

Endpoints: ``/`` the page, ``/frame.jpg`` the latest frame with the tracked bot, its path
and the reference, ``/state.json`` for scripts, ``POST /stop`` to end the run with the
coils off.  Bound beyond loopback (only with ``--dashboard-remote``) every request must
carry the access token printed at start (``?token=`` or the ``X-Ubot-Token`` header):
no one else on the lab network may see the rig or stop it, and no endpoint drives the
coils.
"""
from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

import numpy as np

from .dashboard_page import PAGE

DEFAULT_ADDRESS = "127.0.0.1:8765"
TRACK_POINTS = 5000  # path points kept for drawing
FRAME_WIDTH_PX = 960  # frames are scaled down to this for the page
TRIAL_PHASES = ("baseline", "corrected")


class DashboardError(ValueError):
    """A dashboard address that cannot be used; the message is one line."""


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` → ``(host, port)``; port 0 picks a free one."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]") if sep else "127.0.0.1"
    try:
        p = int(port)
    except ValueError:
        raise DashboardError(f"dashboard address {text!r}: must be [HOST:]PORT, e.g. 127.0.0.1:8765") from None
    if not 0 <= p <= 65535:
        raise DashboardError(f"dashboard address {text!r}: port must be 0..65535")
    return host or "127.0.0.1", p


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Dashboard:
    """The run's live state and the server that shows it; ``stop_requested`` is set by
    ``POST /stop`` and read by the loop every frame."""

    def __init__(self, address: str = DEFAULT_ADDRESS, remote: bool = False, total_frames: int | None = None,
                 mode: str = ""):
        host, port = parse_address(address)
        if not is_loopback(host) and not remote:
            raise DashboardError(f"dashboard address {address!r} is beyond loopback: give --dashboard-remote too "
                                 "(requests then need the access token it prints)")
        self.token = secrets.token_urlsafe(18) if not is_loopback(host) else None
        self.stop_requested = threading.Event()
        self.stop_requested_at = None  # time.perf_counter() of the first POST /stop
        self.stop_requested_frame_s = None  # the loop's frame time (s) when it came
        self.cal = None
        self._lock = threading.Lock()
        self._latest = None  # (frame, position_um, row, n)
        self._track = deque(maxlen=TRACK_POINTS)
        self._ref = deque(maxlen=TRACK_POINTS)
        self._trial_rows: list = []
        self._finished: list = []  # (method, trial, rows) of trials that ended
        self._table: list = []
        self._latency = deque(maxlen=300)
        self._jpeg = (-1, b"")
        self._p_des = None
        self._t_prev = None
        self.frames = 0
        self.total_frames = total_frames
        self.mode = mode
        self.started = time.time()
        self.status = "running"
        try:
            self.server = ThreadingHTTPServer((host, port), _handler(self))
        except OSError as exc:
            raise DashboardError(f"dashboard address {address!r}: cannot listen: {exc.strerror or exc}") from None
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, name="ubot-dashboard", daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        host, port = self.server.server_address[:2]
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{port}/" + (f"?token={self.token}" if self.token else "")

    # -- the loop's side: cheap
    def show(self, frame, position_um, row) -> None:
        with self._lock:
            self.frames += 1
            self._latest = (frame, np.array(position_um, dtype=float), row, self.frames)
            self._track.append((float(position_um[0]), float(position_um[1])))
            self._latency.append(row.get("latency_ms", 0.0))
            phase = row.get("phase")
            if phase in TRIAL_PHASES:
                key = (phase, int(row.get("trial", -1)))
                if self._trial_rows and self._trial_rows[0][0] != key:
                    self._end_trial()
                if not self._trial_rows:
                    self._p_des, self._t_prev = np.array(position_um, dtype=float), row["t"]
                    self._ref.clear()
                dt = row["t"] - self._t_prev
                self._p_des = self._p_des + dt * np.array([row.get("vx_des", 0.0), row.get("vy_des", 0.0)])
                self._t_prev = row["t"]
                self._ref.append(tuple(self._p_des))
                self._trial_rows.append((key, row["t"], position_um[0], position_um[1],
                                         row.get("vx_des", 0.0), row.get("vy_des", 0.0), row.get("f", 0.0)))
            else:
                if self._trial_rows:
                    self._trial_rows.append((self._trial_rows[0][0], row["t"], position_um[0], position_um[1],
                                             0.0, 0.0, 0.0))  # where the run ended
                    self._end_trial()
                if row.get("x_ref") or row.get("y_ref"):
                    self._ref.append((row["x_ref"], row["y_ref"]))

    def _end_trial(self) -> None:
        self._finished.append(self._trial_rows)
        self._trial_rows = []

    def finish(self, status: str) -> None:
        with self._lock:
            self.status = status

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()

    # -- the server's side
    def state(self) -> dict:
        with self._lock:
            latest, lat, finished = self._latest, list(self._latency), self._finished
            self._finished = []
        for rows in finished:
            self._table.append(_trial_metrics(rows))
        st = {"status": self.status, "mode": self.mode, "frames": self.frames, "total_frames": self.total_frames,
              "stop_requested": self.stop_requested.is_set(), "wall_s": time.time() - self.started,
              "trials": self._table}
        if latest is not None:
            frame, p, row, _ = latest
            st.update({"t_s": row["t"], "phase": row.get("phase"), "trial": row.get("trial", -1),
                       "alpha_rad": row.get("alpha"), "f_hz": row.get("f"), "position_um": p.tolist(),
                       "tracked": bool(row.get("tracked", 1.0))})
        if lat:
            q = np.percentile(lat, [50, 99])
            st["latency_ms"] = {"last": lat[-1], "p50": float(q[0]), "p99": float(q[1]), "window_frames": len(lat)}
        return st

    def jpeg(self) -> bytes | None:
        import cv2

        with self._lock:
            latest = self._latest
            if latest is None:
                return None
            if self._jpeg[0] == latest[3]:
                return self._jpeg[1]
            track, ref = list(self._track), list(self._ref)
        frame, p, row, n = latest
        img = frame.image
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
        if img.dtype != np.uint8:
            img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
        if self.cal is not None:
            for pts, colour in ((ref, (0, 200, 0)), (track, (0, 0, 255))):
                if len(pts) > 1:
                    cv2.polylines(img, [np.int32(self.cal.to_px(np.asarray(pts)))], False, colour, 3)
            x, y = self.cal.to_px(p)[0]
            r = max(12, int(0.02 * img.shape[1]))
            cv2.circle(img, (int(x), int(y)), r, (255, 128, 0), 3)
        scale = min(1.0, FRAME_WIDTH_PX / img.shape[1])
        if scale < 1.0:
            img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
        data = buf.tobytes() if ok else b""
        with self._lock:
            self._jpeg = (n, data)
        return data

    def request_stop(self) -> None:
        if not self.stop_requested.is_set():
            self.stop_requested_at = time.perf_counter()
            latest = self._latest
            self.stop_requested_frame_s = latest[2]["t"] if latest is not None else None
            self.stop_requested.set()

    def authorised(self, path: str, headers) -> bool:
        if self.token is None:
            return True
        given = parse_qs(urlsplit(path).query).get("token", [""])[0] or headers.get("X-Ubot-Token", "")
        return hmac.compare_digest(given.encode(), self.token.encode())


def _trial_metrics(rows) -> dict:
    from ..experiment.metrics import run_errors

    (method, trial), data = rows[0][0], np.array([r[1:] for r in rows], dtype=float)
    t, p, v_des, f = data[:, 0], data[:, 1:3], data[:, 3:5], data[:, 5]
    run = np.flatnonzero(f[:-1] > 0)  # the last row is where the run ended
    if len(run) < 2:
        return {"method": method, "trial": trial, "frames": int(len(rows))}
    e = run_errors(t, p, v_des, run)
    return {"method": method, "trial": trial, "frames": int(len(run)),
            **{k: v for k, v in e.items() if not isinstance(v, np.ndarray)}}


def _handler(dash: Dashboard):
    class Handler(BaseHTTPRequestHandler):
        server_version = "ubot-dashboard"

        def log_message(self, *_a):  # the run's terminal is for the run
            pass

        def _send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _refuse(self) -> bool:
            if dash.authorised(self.path, self.headers):
                return False
            self._send(403, b"forbidden: this dashboard needs its access token (?token=...)\n", "text/plain")
            return True

        def do_GET(self):  # noqa: N802 - http.server's spelling
            if self._refuse():
                return
            route = urlsplit(self.path).path
            if route == "/":
                self._send(200, PAGE.encode(), "text/html; charset=utf-8")
            elif route == "/state.json":
                self._send(200, (json.dumps(dash.state(), default=float) + "\n").encode(), "application/json")
            elif route == "/frame.jpg":
                data = dash.jpeg()
                if data:
                    self._send(200, data, "image/jpeg")
                else:
                    self._send(503, b"no frame yet\n", "text/plain")
            else:
                self._send(404, b"not found\n", "text/plain")

        def do_POST(self):  # noqa: N802
            if self._refuse():
                return
            if urlsplit(self.path).path == "/stop":
                dash.request_stop()
                self._send(200, b'{"stop": true}\n', "application/json")
            else:
                self._send(404, b"not found\n", "text/plain")

    return Handler
