"""Frame sources of the control loop: the rig's camera, or the twin's microscope.

``next()`` returns a ``Frame`` (capture time in s on the source's clock, image, and in
the twin the true position); ``resync()`` is called after a pause (training), so that a
camera's stale buffered frames are not taken for new ones.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class Frame:
    """One camera frame: capture time (s, the twin's or the rig's clock), image, and in
    the twin the true position (µm) the frame was rendered from."""

    t_s: float
    image: np.ndarray
    truth_um: tuple | None = None


class SourceError(RuntimeError):
    """The camera cannot be opened or stopped delivering frames."""


class TwinCamera:
    """The twin's camera: each ``next()`` advances the world one frame period
    (the firmware and the rig run in emulated time) and renders the bot."""

    def __init__(self, world, fps: float):  # world: ubot.twin.world.TwinWorld
        self.world = world
        self.period_s = 1.0 / fps
        self.name = "twin microscope"
        self._t_next = world.t_s

    def next(self) -> Frame:
        self._t_next = max(self._t_next, self.world.t_s)
        self.world.advance_to(self._t_next)
        self._t_next += self.period_s
        image, truth = self.world.capture()
        return Frame(self.world.t_s, image, truth)

    def resync(self) -> None:
        pass

    def close(self) -> None:
        pass


class OpenCVCamera:
    """A camera (index) or a video file / stream through OpenCV; time = host monotonic clock.

    A camera delivers frames at its own rate. A video file is paced to its frame rate
    (``fps`` if it reports none), so a recording replays as a camera would deliver it.
    """

    def __init__(self, source: str, fps: float = 30.0):
        self.name = f"camera {source}"
        arg = int(source) if source.isdigit() else source
        self.cap = cv2.VideoCapture(arg)
        if not self.cap.isOpened():
            raise SourceError(f"{self.name}: cannot open (OpenCV VideoCapture)")
        self.is_file = not source.isdigit() and "://" not in source
        rate = self.cap.get(cv2.CAP_PROP_FPS) if self.is_file else 0.0
        self.period_s = 1.0 / (rate if rate and rate > 0 else fps)
        self._t0 = time.monotonic()
        self._frames = 0

    def next(self) -> Frame:
        if self.is_file:
            wait = self._t0 + self._frames * self.period_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        ok, img = self.cap.read()
        t = time.monotonic() - self._t0
        if not ok or img is None:
            raise SourceError(f"{self.name}: no frame (camera unplugged or end of video)")
        self._frames += 1
        return Frame(t, img)

    def resync(self) -> None:
        if self.is_file:  # a recording has no stale frames; the clock moves on
            self._frames = int((time.monotonic() - self._t0) / self.period_s)
            return
        # Drop what the driver buffered while the loop was busy.
        for _ in range(5):
            self.cap.grab()

    def close(self) -> None:
        self.cap.release()
