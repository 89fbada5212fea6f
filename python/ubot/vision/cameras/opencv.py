"""``opencv:INDEX|URL`` (a webcam, a V4L2/UVC camera, a stream) and ``file:PATH`` (a
recording replayed at its frame rate, as a camera would deliver it).  OpenCV gives no
hardware timestamps: ``t_camera_s`` is the driver's (``CAP_PROP_POS_MSEC``) where it
reports one, else none."""
from __future__ import annotations

import glob
import math

import cv2

from ..sources import Frame, SourceError, VideoSource
from . import CameraError, CameraSettings


class FileCamera:
    """A video file replayed at its frame rate (``settings.fps`` where it has none)."""

    def __init__(self, ident: str, settings: CameraSettings = CameraSettings(), options: dict | None = None):
        if options:
            raise CameraError(f"file:{ident}: takes no options (got {', '.join(options)})")
        try:
            self.src = VideoSource(ident, paced=True, fps_default=settings.fps or None)
        except SourceError as exc:
            raise CameraError(str(exc)) from None
        self.roi = settings.roi
        self.name, self.fps = self.src.name, self.src.fps

    @staticmethod
    def list():
        return []  # files are not discovered

    def next(self) -> Frame:
        fr = self.src.next()
        if self.roi:
            x, y, w, h = self.roi
            fr.image = fr.image[y:y + h, x:x + w]
        return fr

    def resync(self) -> None:
        self.src.resync()

    def close(self) -> None:
        self.src.close()


class OpenCvCamera(FileCamera):
    """A camera by index (or a stream URL); exposure, gain and rate set through OpenCV's
    properties, which the driver may ignore (what it reports back is kept in ``applied``)."""

    def __init__(self, ident: str, settings: CameraSettings = CameraSettings(), options: dict | None = None):
        if options:
            raise CameraError(f"opencv:{ident}: takes no options (got {', '.join(options)})")
        if not (ident.isdigit() or "://" in ident):
            raise CameraError(f"opencv:{ident}: give a camera index (e.g. opencv:0) or a stream URL")
        try:
            self.src = VideoSource(ident, fps=None, fps_default=settings.fps or None)
        except SourceError as exc:
            raise CameraError(str(exc)) from None
        cap, self.applied = self.src.cap, {}
        for prop, value, key in ((cv2.CAP_PROP_FPS, settings.fps, "fps"),
                                 (cv2.CAP_PROP_EXPOSURE, settings.exposure_us / 1e3, "exposure_ms"),
                                 (cv2.CAP_PROP_GAIN, settings.gain_db, "gain")):
            if value > 0:
                cap.set(prop, value)
                self.applied[key] = cap.get(prop)
        self.roi = settings.roi
        self.name, self.fps = f"opencv:{ident}", self.src.fps

    @staticmethod
    def list():
        for dev in sorted(glob.glob("/dev/video*")):
            idx = dev[len("/dev/video"):]
            if idx.isdigit():
                yield idx, dev

    def next(self) -> Frame:
        fr = super().next()
        ms = self.src.cap.get(cv2.CAP_PROP_POS_MSEC)
        if ms and math.isfinite(ms) and ms > 0:
            fr.t_camera_s = ms / 1e3
        return fr
