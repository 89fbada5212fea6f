"""Frame sources of the control loop: the rig's camera, or the twin's microscope.

``next()`` returns a ``Frame`` (capture time in s on the source's clock, image, and in
the twin the true position); ``resync()`` is called after a pause (training), so that a
camera's stale buffered frames are not taken for new ones.
"""
from __future__ import annotations

import time

import cv2

from ..twin.world import Frame, TwinWorld


class SourceError(RuntimeError):
    """The camera cannot be opened or stopped delivering frames."""


class TwinCamera:
    """The twin's camera: each ``next()`` advances the world one frame period
    (the firmware and the rig run in emulated time) and renders the bot."""

    def __init__(self, world: TwinWorld, fps: float):
        self.world = world
        self.period_s = 1.0 / fps
        self.name = "twin microscope"
        self._t_next = world.t_s

    def next(self) -> Frame:
        self._t_next = max(self._t_next, self.world.t_s)
        self.world.advance_to(self._t_next)
        self._t_next += self.period_s
        return self.world.capture()

    def resync(self) -> None:
        pass

    def close(self) -> None:
        pass


class OpenCVCamera:
    """A camera (index) or video source through OpenCV; time = host monotonic clock."""

    def __init__(self, source: str):
        self.name = f"camera {source}"
        arg = int(source) if source.isdigit() else source
        self.cap = cv2.VideoCapture(arg)
        if not self.cap.isOpened():
            raise SourceError(f"{self.name}: cannot open (OpenCV VideoCapture)")
        self._t0 = time.monotonic()

    def next(self) -> Frame:
        ok, img = self.cap.read()
        t = time.monotonic() - self._t0
        if not ok or img is None:
            raise SourceError(f"{self.name}: no frame (camera unplugged or end of video)")
        return Frame(t, img)

    def resync(self) -> None:
        # Drop what the driver buffered while the loop was busy.
        for _ in range(5):
            self.cap.grab()

    def close(self) -> None:
        self.cap.release()
