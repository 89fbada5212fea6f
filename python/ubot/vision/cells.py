"""Cells on the slide, found in a frame: the obstacles of ``--obstacles detect``.

A cell is a dark blob wider than tracking noise that is not a bot.  The bots are masked
out first (a disc of ``BOT_MASK`` diameters around each tracked position), so a cell a
bot touches is still found (as much of it as the mask leaves); the rest of the frame (or
of a window of it) is flattened by a morphological closing wider than the largest cell,
thresholded at ``CONTRAST`` of the background, and each connected component becomes a
cell at its centroid, with the radius of a disc of its area above half its peak contrast
(where a blurred disc's edge is).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from .calibration import Calibration
from .detect import flatten_background, to_gray

BOT_MASK = 1.15         # bot diameters masked around each tracked bot (its blurred edge too)
CONTRAST = 0.12         # a cell pixel is at least this share darker than the background
MIN_RADIUS_UM = 2.0     # smaller dark specks are debris
MAX_RADIUS_UM = 25.0    # the closing is wider than this, so larger cells are not flattened away
PX_PER_MIN_RADIUS = 3.0  # the working scale: the smallest cell's radius spans this many pixels


def detect_cells(gray, calibration: Calibration, bots_um=(), bot_diameter_um: float = 24.0,
                 min_radius_um: float = MIN_RADIUS_UM, max_radius_um: float = MAX_RADIUS_UM,
                 window_um=None) -> np.ndarray:
    """(M, 3) x_um, y_um, radius_um of the cells in ``gray`` (camera frame µm, y up), the bots
    at ``bots_um`` ((N, 2) µm) left out; only in ``window_um`` = (x0, y0, x1, y1) µm if given."""
    img = to_gray(gray)
    upp = calibration.um_per_px
    h, w = img.shape[:2]
    k_px = int(2 * math.ceil(max_radius_um / upp) + 3)
    ox = oy = 0
    if window_um is not None:  # the window in pixels, widened by the closing's reach
        corners = calibration.to_px(np.array([[window_um[0], window_um[1]], [window_um[2], window_um[3]]], float))
        ox = int(np.clip(corners[:, 0].min() - k_px, 0, w))
        oy = int(np.clip(corners[:, 1].min() - k_px, 0, h))
        img = img[oy:int(np.clip(corners[:, 1].max() + k_px, 0, h)), ox:int(np.clip(corners[:, 0].max() + k_px, 0, w))]
        if img.size == 0:
            return np.zeros((0, 3))
    img = img.astype(np.float32)
    scale = min(1.0, PX_PER_MIN_RADIUS / max(min_radius_um / upp, 1e-9))
    small = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else img
    hat = flatten_background(small, max(3, int(k_px * scale) | 1), "dark")
    level = float(np.median(small))
    mask = (hat > CONTRAST * level).astype(np.uint8)
    bots = np.asarray(bots_um, dtype=float).reshape(-1, 2)
    r_mask = int(math.ceil(0.5 * BOT_MASK * bot_diameter_um / upp * scale))
    for x, y in calibration.to_px(bots) if len(bots) else ():
        cv2.circle(mask, (int(round((x - ox) * scale)), int(round((y - oy) * scale))), r_mask, 0, thickness=-1)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    cells = []
    for i in range(1, n):
        x0, y0, bw, bh = (int(v) for v in stats[i, :4])
        patch = hat[y0:y0 + bh, x0:x0 + bw][lab[y0:y0 + bh, x0:x0 + bw] == i]
        # the edge of a blurred disc is where its contrast is half the peak: the area there
        # does not grow with the blur, as the area over a fixed threshold does
        area = np.count_nonzero(patch > 0.5 * float(patch.max()))
        r_um = math.sqrt(area / math.pi) / scale * upp
        if min_radius_um <= r_um <= max_radius_um:
            cx, cy = (cents[i] + 0.5) / scale - 0.5
            cells.append((*calibration.to_um([[cx + ox, cy + oy]])[0], r_um))
    return np.array(cells, dtype=float).reshape(-1, 3)


class CellMap:
    """The cells of a run, kept up to date from frames.  A cell a bot covers in part is
    kept as it was last seen whole, not shrunk to what the mask leaves of it."""

    def __init__(self, calibration: Calibration, bot_diameter_um: float, window_um=None, **limits):
        self.calibration, self.bot_diameter_um, self.limits = calibration, float(bot_diameter_um), limits
        self.window_um = window_um
        self.cells_um = np.zeros((0, 3))

    def update(self, gray, bots_um) -> np.ndarray:
        """Detect in ``gray`` with the bots at ``bots_um`` masked; returns the cells (M, 3) µm."""
        bots = np.asarray(bots_um, dtype=float).reshape(-1, 2)
        found = detect_cells(gray, self.calibration, bots, self.bot_diameter_um, window_um=self.window_um,
                             **self.limits)
        reach = 0.5 * BOT_MASK * self.bot_diameter_um

        def masked(c):  # partly under a bot's mask: what was seen of it is not the whole cell
            return len(bots) and bool(np.any(np.hypot(*(bots - c[:2]).T) < reach + c[2]))

        kept = [c for c in self.cells_um if masked(c)]
        new = [c for c in found if not masked(c) or not any(math.hypot(*(c[:2] - k[:2])) < c[2] + k[2] for k in kept)]
        self.cells_um = np.array(kept + new, dtype=float).reshape(-1, 3)
        return self.cells_um
