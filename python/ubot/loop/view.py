"""``--view``: the frame with the tracked bot, its trajectory and the reference, in an
OpenCV window (needs an OpenCV build with GUI support; the package's is headless)."""
from __future__ import annotations

import numpy as np


class ViewUnavailable(RuntimeError):
    """This OpenCV build cannot open a window."""


class LiveView:
    def __init__(self):
        import cv2

        self.cv2, self.cal = cv2, None
        try:
            cv2.namedWindow("ubot run", cv2.WINDOW_NORMAL)
        except cv2.error as exc:
            raise ViewUnavailable("--view needs OpenCV with GUI support (pip install opencv-python); "
                                  "this build is headless; --dashboard shows the run in a browser instead") from exc
        self.track, self.ref = [], []

    def show(self, frame, p_um, row) -> None:
        cv2 = self.cv2
        img = cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR) if frame.image.ndim == 2 else frame.image.copy()
        self.track.append(self.cal.to_px(p_um)[0])
        if row.get("x_ref") or row.get("y_ref"):
            self.ref.append(self.cal.to_px([row["x_ref"], row["y_ref"]])[0])
        for pts, colour in ((self.ref, (0, 200, 0)), (self.track[-3000:], (0, 0, 255))):
            if len(pts) > 1:
                cv2.polylines(img, [np.int32(pts)], False, colour, 2)
        x, y = np.int32(self.track[-1])
        cv2.circle(img, (int(x), int(y)), 20, (255, 0, 0), 2)
        cv2.putText(img, f"{row['phase']} t={row['t']:.2f}s", (20, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 0), 2)
        cv2.imshow("ubot run", img)
        cv2.waitKey(1)
