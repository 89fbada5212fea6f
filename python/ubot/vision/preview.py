"""``ubot track --preview OUT.mp4``: the video with each bot's track, id and state drawn.

Per frame: every tracked bot's circle and id in its colour, its last ``trail`` positions
as a line; a lost bot as an orange cross at where its motion model puts it, with ``LOST``,
``REFUSED`` (the gate turned a candidate down) or ``OUT`` (it left the frame); and the
frame number.  So a user sees at once whether a track can be trusted.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..io.files import publish, temp_beside
from .detect import TrackError
from .tracker import LOST, OUT, REFUSED, TRACKED, Tracker

COLOURS = ((0, 0, 255), (0, 200, 0), (255, 80, 0), (0, 200, 255), (255, 0, 255), (255, 255, 0))
GREY = (0, 165, 255)  # orange (BGR): readable on bright-field grey
LABELS = {LOST: "LOST", REFUSED: "REFUSED", OUT: "OUT"}


class PreviewWriter:
    """Writes the annotated frames; call ``add(image, tracker)`` after each ``update``."""

    def __init__(self, path, fps: float, trail: int = 60, scale: float = 1.0, overwrite: bool = False):
        self.path = Path(path)
        self.fps, self.trail, self.scale = float(fps), int(trail), float(scale)
        self.overwrite = overwrite
        self.writer = None
        self.tmp = None
        self.frames = 0
        self.history: dict[int, list] = {}

    def _open(self, w: int, h: int) -> None:
        # Written beside the preview and moved there when complete: an interrupted run
        # leaves no half video under its name.
        fd, self.tmp = temp_beside(self.path, keep_suffix=True)
        os.close(fd)
        code = "mp4v" if self.path.suffix.lower() in (".mp4", ".m4v", ".mov") else "MJPG"
        self.writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*code), self.fps, (w, h), True)
        if not self.writer.isOpened():
            raise TrackError(f"{self.path}: cannot open a video writer for the preview (codec {code})")

    def add(self, image: np.ndarray, tracker: Tracker) -> None:
        img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image[:, :, :3].copy()
        if img.dtype != np.uint8:
            img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
        if self.scale != 1.0:
            img = cv2.resize(img, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        s = self.scale
        r = max(int(0.6 * (tracker.diameter_px or 20) * s), 4)
        thick = max(int(2 * s + 0.5), 1)
        pos, status, pred = tracker.positions(), tracker.status(), tracker.predicted()
        for i in range(len(status)):
            colour = COLOURS[i % len(COLOURS)]
            hist = self.history.setdefault(i, [])
            if status[i] == TRACKED:
                hist.append(pos[i] * s)
            else:
                hist.append(None)
            del hist[: -self.trail]
            segments, seg = [], []
            for p in hist + [None]:  # a gap (lost) ends a segment: no line is drawn across it
                if p is None:
                    if len(seg) > 1:
                        segments.append(np.int32(seg))
                    seg = []
                else:
                    seg.append(p)
            if segments:
                cv2.polylines(img, segments, False, colour, thick, cv2.LINE_AA)
            if status[i] == TRACKED:
                c = tuple(int(round(v)) for v in pos[i] * s)
                cv2.circle(img, c, r, colour, thick, cv2.LINE_AA)
                cv2.putText(img, str(i + 1), (c[0] + r, c[1] - r), cv2.FONT_HERSHEY_SIMPLEX, 1.2 * s + 0.3, colour,
                            thick, cv2.LINE_AA)
            elif np.all(np.isfinite(pred[i])):
                c = tuple(int(round(v)) for v in pred[i] * s)
                cv2.drawMarker(img, c, GREY, cv2.MARKER_TILTED_CROSS, 2 * r, thick, cv2.LINE_AA)
                cv2.putText(img, f"{i + 1} {LABELS.get(int(status[i]), 'LOST')}", (c[0] + r, c[1] - r),
                            cv2.FONT_HERSHEY_SIMPLEX, 1.0 * s + 0.3, GREY, thick, cv2.LINE_AA)
        cv2.putText(img, f"frame {tracker.frame_index}", (int(20 * s) + 5, int(50 * s) + 10), cv2.FONT_HERSHEY_SIMPLEX,
                    1.2 * s + 0.3, (255, 255, 255), thick, cv2.LINE_AA)
        if self.writer is None:
            self._open(img.shape[1], img.shape[0])
        self.writer.write(img)
        self.frames += 1

    def close(self, complete: bool = True) -> None:
        """Finish the video and move it to its name (``complete``), or delete it."""
        if self.writer is not None:
            self.writer.release()
            self.writer = None
        if self.tmp is not None:
            tmp, self.tmp = self.tmp, None
            if complete:
                publish(tmp, self.path, self.overwrite)
            else:
                os.unlink(tmp)
