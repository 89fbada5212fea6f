"""The per-frame cycle of ``ubot run``: frame → tracker → command → link → log row.

``Session.act(phase, alpha, f)`` sends the command for the frame in hand, appends that
frame's row to the run log (flushed at once, fsync'd at least every second) and takes
the next frame.  Latency, per frame, is from the moment the frame reached the host
(``capture``) to the moment its command was written to the serial port (``sent``): it
covers tracking, the link check, the controller and the write, and is logged as
``latency_ms``; ``t_host_s`` is the host's clock (Unix time, s) at capture, ``t_camera_s`` the camera's own
timestamp of the frame (s) and ``camera_frame`` its frame counter (-1 where the source has none).

A frame in which the tracker does not have the bot (lost, or a jump its gate refused)
sends no command computed from a position: the coils go off (``OFF``) until the bot is
found again, and the frame gets a row of phase ``lost`` with ``f`` = 0, the last tracked
position, ``tracked`` = 0 and the tracker's ``track_status`` (``vision.tracker``'s codes).
The run stops (``TrackingLost``) after ``lost_frames_max`` such frames in a row, or
``lost_total_max`` in all (−1: no limit).  The tracker's motion model is told each
frame the displacement the command in force should cause (``a0·f`` along α, µm → px).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..io import runlog
from ..vision.calibration import Calibration
from ..vision.tracker import Tracker
from .commander import Commander


class TrackingLost(RuntimeError):
    """The tracker has not seen the bot for too many frames."""


class StopRequested(Exception):
    """The user asked the run to stop (the dashboard's Stop button)."""


@dataclass(frozen=True)
class SessionSettings:
    """What a session holds to (units in the names)."""

    gamma_rad: float = math.pi / 2  # the field's attitude
    lost_frames_max: int = 15  # consecutive frames without the bot before the run stops
    lost_total_max: int | None = None  # frames without the bot in all before it stops (None: no limit)
    a0_um: float = 0.0  # µm per turn the tracker's prediction of the command's motion uses
    n_bots: int = 1  # > 1: every bot's position is logged (x_robot<k>, y_robot<k>)


@dataclass
class SessionHooks:
    """What watches a session from outside the loop, or ends it."""

    on_frame: object = None  # called with each new frame (fault injection, progress)
    view: object = None  # ubot.loop.view.LiveView
    dashboard: object = None  # ubot.loop.dashboard.Dashboard: shown every frame
    stop: object = None  # a threading.Event: set, the run ends at the next frame


class Session:
    def __init__(self, source, tracker: Tracker, calibration: Calibration, commander: Commander,
                 log: runlog.RunLogAppender, settings: SessionSettings = SessionSettings(),
                 hooks: SessionHooks = SessionHooks()):
        self.source = source
        self.tracker = tracker
        self.calibration = calibration
        self.commander = commander
        self.log = log
        self.gamma_rad = float(settings.gamma_rad)
        self.lost_frames_max = int(settings.lost_frames_max)
        self.on_frame, self.view, self.dashboard, self.stop = hooks.on_frame, hooks.view, hooks.dashboard, hooks.stop
        self.has_truth = "x_true" in log.columns
        self.n_bots = int(settings.n_bots)
        self.positions_um = None
        self.row_defaults = {}  # further columns of every row (a program's own, e.g. the goals)
        # what also watches each command: before_act(session, phase, alpha, f) and
        # after_act(phase, alpha, f) (e.g. the experiment's online learning)
        self.observers: list = []
        self.latency_ms: list[float] = []
        self.lost_frames = 0
        self.lost_total_max = settings.lost_total_max
        self.a0_um = float(settings.a0_um)
        self.command_um_s = np.zeros(2)  # the rolling velocity the command in force asks for
        self._t_prev = None
        self.frame = None
        self.position_um = None
        self.t_capture = 0.0
        self.t_host = 0.0

    def _command_px(self, t_s: float):
        """The displacement (px, image axes) the command in force should cause up to ``t_s``."""
        if self._t_prev is None or not np.any(self.command_um_s):
            return None
        d_um = self.command_um_s * (t_s - self._t_prev)
        return np.array([d_um[0], -d_um[1]]) / self.calibration.um_per_px

    def grab(self) -> None:
        """Take frames until one shows the bot; in each one that does not, the coils go off
        and a ``lost`` row is logged."""
        missed = 0
        while True:
            self._check_stop()
            frame = self.source.next()
            self.t_capture = time.perf_counter()
            self.t_host = time.time()
            if self.on_frame is not None:
                self.on_frame(frame)
            px_all = self.tracker.update(frame.image, command_px=self._command_px(frame.t_s))
            self._t_prev = frame.t_s
            if np.all(np.isfinite(px_all)):
                break
            missed += 1
            self.lost_frames += 1
            self.commander.check(frame.t_s)
            self.commander.field(frame.t_s, 0.0, self.gamma_rad, 0.0)  # coils off: no command from a guess
            self.command_um_s = np.zeros(2)
            self._log_lost(frame)
            over_total = self.lost_total_max is not None and self.lost_total_max < self.lost_frames
            if missed > self.lost_frames_max or over_total:
                what = (f"for {missed} frames" if missed > self.lost_frames_max
                        else f"in {self.lost_frames} frames in all (lost_total_max {self.lost_total_max})")
                raise TrackingLost(f"{self.source.name}: the tracker lost the bot {what} "
                                   f"(t={frame.t_s:.3f} s); the coils were off meanwhile")
        self.frame = frame
        self.positions_um = self.calibration.to_um(px_all)
        self.position_um = self.positions_um[0]

    def _bots(self, row: dict, frame) -> dict:
        """The other bots' positions (and true ones) in a row of a multi-bot run."""
        for k, v in self.row_defaults.items():
            row.setdefault(k, v)
        if self.n_bots > 1:
            for k in range(1, self.n_bots):
                row[f"x_robot{k}"], row[f"y_robot{k}"] = self.positions_um[k]
                if self.has_truth:
                    row[f"x_true_robot{k}"], row[f"y_true_robot{k}"] = frame.truth_um[k]
            if self.has_truth:
                row["x_true"], row["y_true"] = frame.truth_um[0]
        elif self.has_truth:
            row["x_true"], row["y_true"] = frame.truth_um
        return row

    def _log_lost(self, frame) -> None:
        if self.position_um is None:  # never seen yet: nothing to log a row at
            return
        row = {"t": frame.t_s, "x": self.position_um[0], "y": self.position_um[1], "alpha": 0.0, "f": 0.0,
               "gamma": self.gamma_rad, "phase": "lost", "latency_ms": 1e3 * (time.perf_counter() - self.t_capture),
               "t_host_s": self.t_host, "trial": -1, "vx_des": 0.0, "vy_des": 0.0, "x_ref": 0.0, "y_ref": 0.0,
               "tracked": 0.0, "track_status": float(self.tracker.status()[0]), "t_camera_s": _camera_time(frame),
               "camera_frame": _camera_frame(frame)}
        self.log.append(**self._bots(row, frame))

    def _check_stop(self) -> None:
        if self.stop is not None and self.stop.is_set():
            raise StopRequested("stopped by the user")

    def act(self, phase: str, alpha_rad: float, f_hz: float, **extra) -> None:
        """Command the frame in hand, log its row, take the next frame."""
        self._check_stop()
        for o in self.observers:
            o.before_act(self, phase, alpha_rad, f_hz)
        fr = self.frame
        self.commander.check(fr.t_s)
        self.commander.field(fr.t_s, alpha_rad, self.gamma_rad, f_hz)
        self.command_um_s = (self.a0_um * f_hz * np.array([math.cos(alpha_rad), math.sin(alpha_rad)])
                             if f_hz > 0 else np.zeros(2))
        latency = 1e3 * (time.perf_counter() - self.t_capture)
        row = {"t": fr.t_s, "x": self.position_um[0], "y": self.position_um[1], "alpha": alpha_rad, "f": f_hz,
               "gamma": self.gamma_rad, "phase": phase, "latency_ms": latency,
               "t_host_s": self.t_host, "t_camera_s": _camera_time(fr),
               "camera_frame": _camera_frame(fr)}
        row.update({"trial": -1, "vx_des": 0.0, "vy_des": 0.0, "x_ref": 0.0, "y_ref": 0.0, "tracked": 1.0,
                    "track_status": 1.0})
        row.update(extra)
        self.log.append(**self._bots(row, fr))
        self.latency_ms.append(latency)
        if self.view is not None:
            self.view.show(fr, self.position_um, row)
        if self.dashboard is not None:
            self.dashboard.show(fr, self.position_um, row)
        for o in self.observers:
            o.after_act(phase, alpha_rad, f_hz)
        self.grab()

    def latency_summary(self, frame_budget_ms: float) -> dict:
        lat = np.asarray(self.latency_ms)
        if not len(lat):
            return {"frames": 0}
        q = np.percentile(lat, [50, 90, 99, 99.9])
        return {
            "frames": int(len(lat)),
            "p50_ms": float(q[0]), "p90_ms": float(q[1]), "p99_ms": float(q[2]), "p999_ms": float(q[3]),
            "max_ms": float(lat.max()), "mean_ms": float(lat.mean()),
            "frame_budget_ms": float(frame_budget_ms),
            "p99_share_of_budget": float(q[2] / frame_budget_ms) if frame_budget_ms > 0 else math.nan,
            "over_budget_frames": int((lat > frame_budget_ms).sum()),
        }


def _camera_time(frame) -> float:
    """The camera's own timestamp of the frame (s); -1 where it has none (log cells are finite)."""
    t = getattr(frame, "t_camera_s", None)
    return -1.0 if t is None else float(t)


def _camera_frame(frame) -> float:
    """The camera's frame counter (a gap: a frame the loop never saw); -1 where it has none."""
    n = getattr(frame, "camera_frame", None)
    return -1.0 if n is None else float(n)


EXTRA_COLUMNS = ("trial", "vx_des", "vy_des", "x_ref", "y_ref", "latency_ms", "t_host_s", "tracked", "track_status",
                 "t_camera_s", "camera_frame")
TRUTH_COLUMNS = ("x_true", "y_true")


def bot_columns(n_bots: int, truth: bool) -> tuple:
    """The extra columns of a multi-bot run's log: bot k's position (and true one), k >= 1."""
    cols = ()
    for k in range(1, n_bots):
        cols += (f"x_robot{k}", f"y_robot{k}") + ((f"x_true_robot{k}", f"y_true_robot{k}") if truth else ())
    return cols
