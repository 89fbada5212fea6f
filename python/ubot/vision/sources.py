"""Frame sources: a camera, a video file or stream (OpenCV), or a folder of images.

``open_source(source, fps, paced)`` opens any of them.  A source gives ``Frame``s with
``next()`` (capture time in s on the source's clock, the image) or images by iteration,
and reports ``fps`` (None when unknown) and ``name``.  ``resync()`` is called after a pause
(training), so that a camera's stale buffered frames are not taken for new ones.

A video file is read as fast as it decodes, or, with ``paced``, at its frame rate, so a
recording replays as a camera would deliver it (``ubot run --camera FILE``).  The twin's
camera (``ubot.twin.camera``) gives the same ``Frame``s.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .detect import TrackError

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".pgm")


@dataclass
class Frame:
    """One camera frame: capture time (s, the twin's or the rig's clock), image, and in
    the twin the true position (µm) the frame was rendered from."""

    t_s: float
    image: np.ndarray
    truth_um: tuple | None = None


class SourceError(TrackError):
    """A source that cannot be opened, or that stopped delivering frames."""


@contextlib.contextmanager
def _native_stderr_silenced():
    """Hold back what the native libraries print while a source opens (ffmpeg's "moov atom
    not found", OpenCV's image-codec probes): the caller reports one line of its own."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real fd 2 (embedded interpreters): nothing to hide
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


class VideoSource:
    """A camera (index), a video file or a stream URL through OpenCV.

    Time is the host's monotonic clock since opening.  ``fps`` overrides the rate the
    source reports, ``fps_default`` is taken only when it reports none; ``paced`` makes a
    file deliver its frames at that rate.
    """

    def __init__(self, source, fps: float | None = None, paced: bool = False, fps_default: float | None = None):
        source = str(source)
        self.is_camera = source.isdigit()
        self.is_file = not self.is_camera and "://" not in source
        self.name = f"camera {source}" if self.is_camera else source
        if self.is_file and not Path(source).exists():
            raise SourceError(f"{source}: no such file")
        with _native_stderr_silenced():
            self.cap = cv2.VideoCapture(int(source) if self.is_camera else source)
            opened = self.cap.isOpened()
            ok, first = self.cap.read() if opened and self.is_file else (True, None)
        if not opened:
            raise SourceError(f"{self.name}: cannot be opened" + ("" if self.is_camera else " as a video"))
        self._first = None
        if self.is_file:
            if not ok or first is None:
                self.cap.release()
                raise SourceError(f"{self.name}: cannot be opened as a video (no frame could be decoded)")
            self._first = first
        rate = self.cap.get(cv2.CAP_PROP_FPS)
        rate = rate if rate and math.isfinite(rate) and rate > 0 else None
        self.fps = fps or rate or fps_default
        self.paced = paced and self.is_file
        self.period_s = 1.0 / self.fps if self.fps else 0.0
        self._t0 = time.monotonic()
        self._frames = 0

    def _read(self):
        if self._first is not None:
            img, self._first = self._first, None
            return img
        ok, img = self.cap.read()
        return img if ok else None

    def next(self) -> Frame:
        if self.paced:
            wait = self._t0 + self._frames * self.period_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        img = self._read()
        t = time.monotonic() - self._t0
        if img is None:
            raise SourceError(f"{self.name}: no frame (camera unplugged or end of video)")
        self._frames += 1
        return Frame(t, img)

    def __iter__(self):
        """The images, until the end of the video (or the camera stops)."""
        try:
            while (img := self._read()) is not None:
                self._frames += 1
                yield img
        finally:
            self.close()

    def resync(self) -> None:
        if self.is_file:  # a recording has no stale frames; the clock moves on
            if self.paced:
                self._frames = int((time.monotonic() - self._t0) / self.period_s)
            return
        for _ in range(5):  # drop what the driver buffered while the loop was busy
            self.cap.grab()

    def close(self) -> None:
        self.cap.release()


class ImageFolder:
    """The images of a folder, in name order (``fps`` must be given for times)."""

    def __init__(self, path, fps: float | None = None):
        self.path = Path(path)
        self.name = str(path)
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(f"{self.name}: folder has no images ({', '.join(IMAGE_SUFFIXES)})")
        self.fps = fps
        self._i = 0

    def _read(self, f):
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise SourceError(f"{f}: cannot be read as an image")
        return img

    def next(self) -> Frame:
        if self._i >= len(self.files):
            raise SourceError(f"{self.name}: no more images")
        img = self._read(self.files[self._i])
        t = self._i / self.fps if self.fps else float(self._i)
        self._i += 1
        return Frame(t, img)

    def __iter__(self):
        for f in self.files[self._i:]:
            self._i += 1
            yield self._read(f)

    def resync(self) -> None:
        pass

    def close(self) -> None:
        pass


def open_source(source, fps: float | None = None, paced: bool = False, fps_default: float | None = None):
    """A ``VideoSource`` (camera index, video file, stream URL) or an ``ImageFolder``."""
    if not isinstance(source, int) and Path(str(source)).is_dir():
        return ImageFolder(source, fps or fps_default)
    return VideoSource(source, fps, paced, fps_default)
