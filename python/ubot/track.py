"""Vision tracking of rolling µbots in microscope frames.

Pipeline, per frame:

1. *Region tracking* (the fast path): for every followed bot, a square region of
   ``2 × roi_diameters × diameter_px`` around its predicted position is thresholded
   against the region's own background (median of the region's border, so uneven
   illumination does not matter), split into connected components, and each plausible
   component (area, fill, not cut by the region edge) gives a sub-pixel centroid
   weighted by its contrast above the threshold.
2. *Association*: tracks and candidates are matched by minimum total distance
   (Hungarian), each within a gate of the distance a bot can travel since it was last
   seen; so two bots passing close keep their identities and debris is never jumped to.
3. *Lost state*: a track with no candidate in its gate keeps its last position, is
   marked lost (no run-log row), and its gate grows with the frames lost; after
   ``reacquire_after`` frames a full-frame detection is run to re-acquire it.
4. *Full-frame detection* (start-up, re-acquisition): black-hat (dark bots) or top-hat
   (bright bots) on an image downsampled ~``diameter_px / 6`` times, a robust noise
   threshold, connected components, then the same sub-pixel refinement at full size.

Coordinates: pixel centres are integer (x right, y down), positions ``*_px``.  The run
log is in µm with y up: ``x_um = (x_px - ox) · s``, ``y_um = (oy - y_px) · s`` with
``s`` µm/px and origin ``(ox, oy)`` px (default 0, 0), see ``Calibration``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import cv2
import numpy as np

from . import runlog

#: px per µm per unit of objective magnification (the lab software's 0.28985 × objective).
PX_PER_UM_PER_X = 0.28985
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".pgm")


class TrackError(ValueError):
    """A source that cannot be read or tracked; the message names the source."""


# --------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class Calibration:
    """Pixel → µm mapping: ``x_um = (x_px - ox)·s``, ``y_um = (oy - y_px)·s`` (y flipped up)."""

    um_per_px: float = 1.0
    origin_px: tuple = (0.0, 0.0)

    @classmethod
    def from_objective(cls, objective: float, **kw) -> "Calibration":
        """The lab software's scale: ``0.28985 × objective`` px/µm."""
        return cls(um_per_px=1.0 / (PX_PER_UM_PER_X * objective), **kw)

    def to_um(self, xy_px) -> np.ndarray:
        """(N, 2) image px → (N, 2) µm, y up."""
        p = np.atleast_2d(np.asarray(xy_px, dtype=float))
        ox, oy = self.origin_px
        return np.column_stack([(p[:, 0] - ox) * self.um_per_px, (oy - p[:, 1]) * self.um_per_px])

    def to_px(self, xy_um) -> np.ndarray:
        """(N, 2) µm, y up → (N, 2) image px."""
        p = np.atleast_2d(np.asarray(xy_um, dtype=float))
        ox, oy = self.origin_px
        return np.column_stack([p[:, 0] / self.um_per_px + ox, oy - p[:, 1] / self.um_per_px])


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings; lengths in px unless named otherwise.

    diameter_px: expected bot diameter (None: estimated on the first frame).
    polarity: ``"dark"`` (bots darker than the background, bright-field), ``"bright"``
        or ``"auto"`` (decided on the first frame).
    n_bots: how many bots to follow.
    roi_diameters: half-size of the tracking region, in diameters.
    max_step_diameters: gate, how far (in diameters) a bot may move per frame.
    area_range: accepted blob area as a fraction of the expected disk area.
    threshold_frac: mask level as a fraction of the blob's contrast (0.5 = half height).
    detect_sigma: full-frame detection threshold in robust noise standard deviations.
    reacquire_after: frames lost before full-frame re-acquisition runs.
    downsample: full-frame detection downsampling (None: ~diameter_px / 6).
    """

    diameter_px: float | None = None
    polarity: str = "auto"
    n_bots: int = 1
    roi_diameters: float = 1.0
    max_step_diameters: float = 0.35
    area_range: tuple = (0.45, 1.9)
    threshold_frac: float = 0.5
    detect_sigma: float = 6.0
    reacquire_after: int = 3
    downsample: int | None = None
    min_fill: float = 0.45
    max_eccentricity: float = 0.02


@dataclass
class Blob:
    """A candidate bot: sub-pixel centre (px), area (px²), contrast (DN above background)."""

    x: float
    y: float
    area: float
    contrast: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


# --------------------------------------------------------------------------- low level
def to_gray(frame: np.ndarray) -> np.ndarray:
    """Monochrome view of a frame (BGR/BGRA converted; uint8 or uint16 kept)."""
    if frame.ndim == 3:
        if frame.shape[2] == 1:
            return frame[:, :, 0]
        code = cv2.COLOR_BGRA2GRAY if frame.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        return cv2.cvtColor(frame, code)
    return frame


def _sign(polarity: str) -> float:
    if polarity not in ("dark", "bright"):
        raise TrackError(f"polarity must be 'dark' or 'bright', got {polarity!r}")
    return -1.0 if polarity == "dark" else 1.0


def region_blobs(
    gray: np.ndarray,
    center_px,
    half_px: float,
    diameter_px: float,
    polarity: str,
    cfg: TrackerConfig,
) -> list[Blob]:
    """All plausible bots whose whole blob lies in the square region around ``center_px``.

    The region's background is a quadratic surface fitted to its border; a pixel belongs to a
    blob when its contrast exceeds ``threshold_frac`` of the region's peak contrast
    (found after a light blur, so noise does not set it).  The centre is the centroid
    weighted by contrast above that level: unbiased for a symmetric spot.
    """
    h, w = gray.shape[:2]
    cx, cy = float(center_px[0]), float(center_px[1])
    hp = int(math.ceil(half_px))
    x0, y0 = max(int(round(cx)) - hp, 0), max(int(round(cy)) - hp, 0)
    x1, y1 = min(int(round(cx)) + hp + 1, w), min(int(round(cy)) + hp + 1, h)
    if x1 - x0 < 5 or y1 - y0 < 5:
        return []
    patch = gray[y0:y1, x0:x1].astype(np.float32)
    bg, noise = _border_background(patch)
    # Contrast relative to the local illumination (bright-field images are illumination ×
    # transmission): a gradient of the light then weights no side of the bot more.
    # Scaled back to DN at the region's mean level so thresholds stay in DN.
    level = max(float(bg.mean()), 1.0)
    c = (patch - bg) if polarity == "bright" else (bg - patch)
    c *= level / np.maximum(bg, 1.0)
    # Peak contrast after smoothing (pyramid step ≈ 5×5 Gaussian), so noise does not set it.
    if diameter_px >= 16 and min(c.shape) >= 8:
        sm, kb = cv2.pyrDown(c), 4
    else:
        sm, kb = cv2.blur(c, (3, 3)), 3
    peak = float(sm.max())
    # Reject empty regions (no peak well above the border's noise).
    if peak <= 0 or peak < 5.0 * noise / kb:
        return []
    thr = cfg.threshold_frac * peak
    mask = (c > thr).astype(np.uint8)
    # Outer contours are ~10x cheaper than labelled components on a small region.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    area0 = math.pi / 4.0 * diameter_px**2
    lo, hi = cfg.area_range[0] * area0, cfg.area_range[1] * area0
    out = []
    ph, pw = patch.shape
    for cnt in contours:
        bx, by, bw, bh = cv2.boundingRect(cnt)
        if bw * bh < lo or bx == 0 or by == 0 or bx + bw >= pw or by + bh >= ph:
            continue  # too small, or cut by the region edge (another region holds it whole)
        if not (0.5 <= bw / bh <= 2.0):
            continue
        filled = np.zeros((bh, bw), np.uint8)
        cv2.drawContours(filled, [cnt], -1, 1, thickness=-1, offset=(-bx, -by))
        sub = filled & mask[by : by + bh, bx : bx + bw]  # the outline's inside, minus holes
        area = float(cv2.countNonZero(sub))
        if not (lo <= area <= hi) or area < cfg.min_fill * bw * bh:
            continue
        wgt = c[by : by + bh, bx : bx + bw] - thr
        wgt[sub == 0] = 0.0
        m = cv2.moments(wgt)
        if m["m00"] <= 0:
            continue
        mx, my = m["m10"] / m["m00"], m["m01"] / m["m00"]
        ecc = math.hypot(m["mu20"] - m["mu02"], 2.0 * m["mu11"]) / max(m["mu20"] + m["mu02"], 1e-9)
        if area > 1.1 * area0 or ecc > cfg.max_eccentricity:
            # Not a lone disk: something (a particle, debris) touches the bot.  Open the
            # mask with a disk of 0.6 D (erases anything narrower, and the bridges),
            # then fit a circle to what is left, trimming points that stick out.
            fit = _robust_centre(filled, diameter_px)
            if fit is not None:
                mx, my = fit
        out.append(Blob(x=x0 + bx + mx, y=y0 + by + my, area=area, contrast=peak))
    return out


@functools.lru_cache(maxsize=16)
def _disk_kernel(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _robust_centre(mask: np.ndarray, diameter_px: float, iters: int = 5):
    """Centre (x, y) px of a bot in a mask that also holds a touching particle.

    Opening by a 0.6 D disk removes what is narrower than that; a circle is then fitted
    to the remaining outline (algebraic least squares), refitted on the points within
    1.5 px of it.  None when nothing bot-like is left.
    """
    k = max(int(0.6 * diameter_px) | 1, 3)
    pad = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    opened = cv2.morphologyEx(pad, cv2.MORPH_OPEN, _disk_kernel(k))
    cs, _ = cv2.findContours(opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    pts = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(np.float64) - 1.0
    keep = np.ones(len(pts), bool)
    xc = yc = r = None
    for _ in range(iters):
        p = pts[keep]
        if len(p) < 12:
            break
        a = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
        sol = np.linalg.lstsq(a, (p * p).sum(1), rcond=None)[0]
        xc, yc = sol[0] / 2.0, sol[1] / 2.0
        r = math.sqrt(max(sol[2] + xc * xc + yc * yc, 0.0))
        new = np.abs(np.hypot(pts[:, 0] - xc, pts[:, 1] - yc) - r) < 1.5
        if np.array_equal(new, keep):
            break
        keep = new
    if r is None or not (0.3 * diameter_px < r < 0.75 * diameter_px):
        return None
    return xc, yc


@functools.lru_cache(maxsize=64)
def _border_basis(ph: int, pw: int):
    """Quadratic surface basis on a ph × pw patch: border rows, their pseudo-inverse, full grid."""
    yy, xx = np.mgrid[0:ph, 0:pw].astype(np.float64)
    xx = (xx - (pw - 1) / 2.0) / max(pw / 2.0, 1.0)
    yy = (yy - (ph - 1) / 2.0) / max(ph / 2.0, 1.0)
    full = np.stack([np.ones_like(xx), xx, yy, xx * xx, yy * yy, xx * yy])  # (6, ph, pw)
    m = np.zeros((ph, pw), bool)
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = True
    idx = np.flatnonzero(m)
    a = full.reshape(6, -1)[:, idx].T  # (n_border, 6)
    return idx, a, np.linalg.pinv(a), full.reshape(6, -1).astype(np.float32)


def _border_background(patch: np.ndarray):
    """Background under a patch: a quadratic surface fitted to its border (uneven
    illumination, vignetting), refitted without outliers (debris, a neighbour on the
    border).  Returns (background array, robust noise std of the border)."""
    ph, pw = patch.shape
    idx, a, pinv, full = _border_basis(ph, pw)
    b = patch.reshape(-1)[idx].astype(np.float64)
    coef = pinv @ b
    r = b - a @ coef
    mad = 1.4826 * float(np.median(np.abs(r))) + 1e-3
    bad = np.abs(r) > 4.0 * mad
    if bad.any() and (~bad).sum() > 12:
        coef = np.linalg.lstsq(a[~bad], b[~bad], rcond=None)[0]
    bg = (coef.astype(np.float32) @ full).reshape(ph, pw)
    return bg, mad


def _auto_downsample(diameter_px: float | None) -> int:
    if diameter_px is None:
        return 4
    return int(np.clip(diameter_px // 6, 1, 8))


def detect(
    gray: np.ndarray,
    diameter_px: float,
    polarity: str = "dark",
    cfg: TrackerConfig | None = None,
    max_blobs: int | None = None,
) -> list[Blob]:
    """Full-frame detection of bot-sized blobs, best first (by contrast × area fit).

    Coarse: black-/top-hat on a downsampled frame removes uneven illumination; a
    threshold of ``detect_sigma`` robust noise deviations and connected components
    give candidates.  Fine: each candidate is refined by ``region_blobs`` at full size.
    """
    cfg = cfg or TrackerConfig()
    gray = to_gray(gray)
    ds = cfg.downsample or _auto_downsample(diameter_px)
    # Bilinear to 2/ds then area-average by 2: a 4×4-ish average at a fraction of the
    # cost of INTER_AREA by a non-power-of-two factor.
    h, w = gray.shape[:2]
    mid = cv2.resize(gray, (max(2 * w // ds, 2), max(2 * h // ds, 2)), interpolation=cv2.INTER_LINEAR)
    small = cv2.resize(mid, (mid.shape[1] // 2, mid.shape[0] // 2), interpolation=cv2.INTER_AREA)
    small = small.astype(np.float32)
    sx, sy = w / small.shape[1], h / small.shape[0]
    d_s = diameter_px / ds
    k = int(2 * math.ceil(0.75 * d_s) + 3)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
    op = cv2.MORPH_BLACKHAT if polarity == "dark" else cv2.MORPH_TOPHAT
    hat = cv2.morphologyEx(small, op, kernel)
    # Noise from neighbour differences (smooth illumination cancels); the level is also
    # held at a quarter of the strongest blob so faint clutter does not flood the list.
    diff = small[::2, 1:] - small[::2, :-1]
    noise = float(np.median(np.abs(diff))) / (0.6745 * math.sqrt(2.0)) + 1e-3
    thr = max(cfg.detect_sigma * noise, 0.25 * float(hat.max()))
    mask = (hat > thr).astype(np.uint8)
    n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    area0 = math.pi / 4.0 * d_s**2
    cands = []
    for i in range(1, n):
        area = stats[i, cv2.CC_STAT_AREA]
        if 0.25 * area0 <= area <= 3.0 * area0:
            cands.append(((cents[i][0] + 0.5) * sx - 0.5, (cents[i][1] + 0.5) * sy - 0.5))
    blobs: list[Blob] = []
    half = max(cfg.roi_diameters, 0.9) * diameter_px
    for cx, cy in cands:
        for b in region_blobs(gray, (cx, cy), half, diameter_px, polarity, cfg):
            if all(math.hypot(b.x - o.x, b.y - o.y) > 0.5 * diameter_px for o in blobs):
                blobs.append(b)
    area_full = math.pi / 4.0 * diameter_px**2
    blobs.sort(key=lambda b: -b.contrast * min(b.area / area_full, area_full / b.area) ** 2)
    return blobs[:max_blobs] if max_blobs else blobs


def estimate_diameter(gray: np.ndarray, polarity: str = "dark", n_bots: int = 1) -> float:
    """Rough bot diameter (px) on one frame: the equivalent diameter of the strongest blobs.

    Tries a ladder of sizes and keeps the one whose detections best match it.
    """
    gray = to_gray(gray)
    best, best_score = None, -1.0
    for d in (8, 12, 18, 26, 38, 56, 80, 120):
        blobs = detect(gray, d, polarity, TrackerConfig(area_range=(0.2, 5.0)), max_blobs=max(n_bots, 1))
        if not blobs:
            continue
        d_est = float(np.median([2.0 * math.sqrt(b.area / math.pi) for b in blobs]))
        # Fit: close to the trial size, strong, and large (clutter is smaller than bots).
        score = np.median([b.contrast for b in blobs]) * d_est * min(d_est / d, d / d_est) ** 4
        if score > best_score:
            best, best_score = d_est, score
    if best is None:
        raise TrackError("no bot-like blob found on the first frame")
    return best


def choose_polarity(gray: np.ndarray, diameter_px: float | None, n_bots: int = 1) -> str:
    """``dark`` or ``bright``: whichever gives the stronger best ``n_bots`` detections."""
    scores = {}
    for pol in ("dark", "bright"):
        d = diameter_px or estimate_diameter_safe(gray, pol, n_bots)
        if d is None:
            scores[pol] = 0.0
            continue
        blobs = detect(gray, d, pol, max_blobs=n_bots)
        scores[pol] = float(sum(b.contrast for b in blobs)) if len(blobs) >= 1 else 0.0
    return max(scores, key=scores.get)


def estimate_diameter_safe(gray, polarity, n_bots):
    try:
        return estimate_diameter(gray, polarity, n_bots)
    except TrackError:
        return None


# --------------------------------------------------------------------------- tracker
def _linear_sum_assignment():
    # Imported on first use (SciPy's import costs ~0.5 s); Tracker.__init__ warms it.
    from scipy.optimize import linear_sum_assignment

    return linear_sum_assignment


@dataclass
class _Track:
    id: int
    xy: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    area: float = 0.0
    lost: int = 0
    seen: bool = False


class Tracker:
    """Follows ``cfg.n_bots`` bots frame by frame; call ``update(frame)`` for each frame.

    ``update`` returns an (n_bots, 2) array of positions (px), NaN for a bot that is lost
    (or not yet found) in that frame.  Track identities are fixed at first detection,
    numbered left to right.
    """

    def __init__(self, cfg: TrackerConfig | None = None):
        self.cfg = cfg or TrackerConfig()
        self.diameter_px = self.cfg.diameter_px
        self.polarity = self.cfg.polarity
        self.tracks: list[_Track] = []
        self.frame_index = -1
        if self.cfg.n_bots > 1:
            _linear_sum_assignment()  # import now, not in the middle of a run

    # -- helpers
    def _setup(self, gray):
        if self.polarity == "auto":
            self.polarity = choose_polarity(gray, self.diameter_px, self.cfg.n_bots)
        if self.diameter_px is None:
            self.diameter_px = estimate_diameter(gray, self.polarity, self.cfg.n_bots)
        _sign(self.polarity)

    def _initialise(self, gray):
        blobs = detect(gray, self.diameter_px, self.polarity, self.cfg, max_blobs=self.cfg.n_bots)
        if len(blobs) < self.cfg.n_bots:
            # The expected size is a hint: if the bots on the first frame are of another
            # size (wrong scale or diameter), measure it instead.
            d = estimate_diameter_safe(gray, self.polarity, self.cfg.n_bots)
            if d is not None and abs(d / self.diameter_px - 1.0) > 0.2:
                alt = detect(gray, d, self.polarity, self.cfg, max_blobs=self.cfg.n_bots)
                if len(alt) > len(blobs):
                    self.diameter_px, blobs = d, alt
        blobs.sort(key=lambda b: (b.x, b.y))
        self.tracks = [_Track(id=i, xy=b.xy, area=b.area, seen=True) for i, b in enumerate(blobs)]
        # Bots not visible yet: placeholders found later by re-acquisition.
        for i in range(len(blobs), self.cfg.n_bots):
            self.tracks.append(_Track(id=i, xy=np.array([np.nan, np.nan]), lost=10**6))

    def _gate(self, tr: _Track) -> float:
        step = self.cfg.max_step_diameters * self.diameter_px
        return step * (1 + tr.lost)

    def update(self, frame: np.ndarray) -> np.ndarray:
        """Process one frame; (n_bots, 2) positions in px (NaN where lost)."""
        gray = to_gray(frame)
        self.frame_index += 1
        if self.frame_index == 0 or self.diameter_px is None or self.polarity == "auto":
            self._setup(gray)
        if not self.tracks:
            self._initialise(gray)
            return self.positions()
        D = self.diameter_px
        cands: list[Blob] = []

        def add(bs):
            for b in bs:
                if all(math.hypot(b.x - o.x, b.y - o.y) > 0.5 * D for o in cands):
                    cands.append(b)

        need_full = False
        for tr in self.tracks:
            if not tr.seen or tr.lost >= self.cfg.reacquire_after:
                need_full = True
                continue
            pred = tr.xy + tr.vel
            half = self.cfg.roi_diameters * D + (self._gate(tr) if tr.lost else 0.0)
            add(region_blobs(gray, pred, half, D, self.polarity, self.cfg))
        if need_full:
            add(detect(gray, D, self.polarity, self.cfg))
        self._associate(cands)
        return self.positions()

    def _associate(self, cands: list[Blob]):
        n_t, n_c = len(self.tracks), len(cands)
        if n_c:
            cost = np.full((n_t, n_c), 1e9)  # 1e9 = outside the gate
            for i, tr in enumerate(self.tracks):
                if not tr.seen:
                    cost[i, :] = 1e6  # unseen placeholders take whatever is left over
                    continue
                pred = tr.xy + (tr.vel if tr.lost == 0 else 0.0)
                gate = self._gate(tr)
                for j, b in enumerate(cands):
                    d = math.hypot(b.x - pred[0], b.y - pred[1])
                    ratio = b.area / tr.area if tr.area > 0 else 1.0
                    if d <= gate and 0.5 <= ratio <= 2.0:
                        cost[i, j] = d
            if n_t == 1:  # one bot: the nearest gated candidate
                rows, cols = [0], [int(np.argmin(cost[0]))]
            else:
                rows, cols = _linear_sum_assignment()(cost)
        else:
            rows, cols, cost = [], [], None
        matched = set()
        for i, j in zip(rows, cols):
            if cost[i, j] >= 1e9:
                continue
            tr, b = self.tracks[i], cands[j]
            if not tr.seen:
                # A placeholder only takes a blob far from every other track.
                if any(o.seen and np.all(np.isfinite(o.xy)) and math.hypot(*(b.xy - o.xy)) < 1.5 * self.diameter_px
                       for o in self.tracks if o is not tr):
                    continue
                tr.seen, tr.area, tr.xy = True, b.area, b.xy
            else:
                new_v = b.xy - tr.xy if tr.lost == 0 else np.zeros(2)
                tr.vel = 0.5 * tr.vel + 0.5 * new_v  # smoothed constant-velocity prediction
                tr.xy = b.xy
                tr.area = 0.9 * tr.area + 0.1 * b.area
            tr.lost = 0
            matched.add(i)
        for i, tr in enumerate(self.tracks):
            if i not in matched:
                tr.lost += 1
                tr.vel = np.zeros(2)

    def positions(self) -> np.ndarray:
        """(n_bots, 2) current positions, px; NaN for lost bots."""
        out = np.full((len(self.tracks), 2), np.nan)
        for i, tr in enumerate(self.tracks):
            if tr.seen and tr.lost == 0:
                out[i] = tr.xy
        return out


# --------------------------------------------------------------------------- sources
def open_source(source, fps: float | None = None) -> tuple[Iterator[np.ndarray], float | None, str]:
    """Frames from a video file, camera index or image folder: (iterator, fps or None, name).

    Raises TrackError when the source cannot be opened or yields no frame.
    """
    name = str(source)
    if isinstance(source, int) or (isinstance(source, str) and source.isdigit()):
        cap = cv2.VideoCapture(int(source))
        if not cap.isOpened():
            raise TrackError(f"camera {name}: cannot be opened")
        return _iter_capture(cap, name), fps or (cap.get(cv2.CAP_PROP_FPS) or None), f"camera {name}"
    path = Path(source)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise TrackError(f"{name}: folder has no images ({', '.join(IMAGE_SUFFIXES)})")
        return _iter_images(files), fps, name
    if not path.exists():
        raise TrackError(f"{name}: no such file")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise TrackError(f"{name}: cannot be opened as a video")
    ok, first = cap.read()
    if not ok or first is None:
        cap.release()
        raise TrackError(f"{name}: cannot be opened as a video (no frame could be decoded)")
    vfps = cap.get(cv2.CAP_PROP_FPS)
    vfps = vfps if vfps and math.isfinite(vfps) and vfps > 0 else None

    def it():
        yield first
        yield from _iter_capture(cap, name)

    return it(), fps or vfps, name


def _iter_capture(cap, name):
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield frame
    finally:
        cap.release()


def _iter_images(files):
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise TrackError(f"{f}: cannot be read as an image")
        yield img


# --------------------------------------------------------------------------- whole runs
@dataclass
class TrackResult:
    """Positions of every bot in every frame: ``xy_px`` (frames, bots, 2), NaN when lost."""

    t: np.ndarray
    xy_px: np.ndarray
    diameter_px: float
    polarity: str
    source: str = ""

    @property
    def n_bots(self) -> int:
        return self.xy_px.shape[1]

    def found_fraction(self) -> np.ndarray:
        """Per bot, the fraction of frames it was tracked in."""
        return np.mean(np.all(np.isfinite(self.xy_px), axis=2), axis=0)


def track_frames(frames: Iterable[np.ndarray], fps: float, cfg: TrackerConfig | None = None,
                 source: str = "", max_frames: int | None = None) -> TrackResult:
    """Track every frame of an iterable (frame i at time i / fps s)."""
    if not (fps and fps > 0):
        raise TrackError(f"{source or 'frames'}: frame rate unknown: pass fps (--fps)")
    tracker = Tracker(cfg)
    xs = []
    for i, fr in enumerate(frames):
        if max_frames is not None and i >= max_frames:
            break
        try:
            xs.append(tracker.update(fr))
        except TrackError as e:
            raise TrackError(f"{source or 'frames'}: frame {i}: {e}") from None
    if not xs:
        raise TrackError(f"{source or 'frames'}: no frames")
    n = max(len(x) for x in xs)
    arr = np.full((len(xs), n, 2), np.nan)
    for i, x in enumerate(xs):
        arr[i, : len(x)] = x
    return TrackResult(t=np.arange(len(xs)) / float(fps), xy_px=arr, diameter_px=float(tracker.diameter_px),
                       polarity=tracker.polarity, source=source)


def read_commands(path) -> dict:
    """A commands CSV (``t,alpha,f,gamma[,phase]``; s, rad, Hz, rad) as arrays, sorted by t."""
    import csv

    src = str(path)
    try:
        fh = open(path, newline="")
    except OSError as e:
        raise TrackError(f"{src}: cannot open ({e.strerror})") from None
    with fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise TrackError(f"{src}: row 1: empty file, expected header t,alpha,f,gamma")
    head = [h.strip() for h in rows[0]]
    miss = [c for c in ("t", "alpha", "f", "gamma") if c not in head]
    if miss:
        raise TrackError(f"{src}: row 1: missing column(s) {', '.join(miss)}")
    cols = {c: [] for c in ("t", "alpha", "f", "gamma")}
    phases = []
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        for c in cols:
            try:
                v = float(row[head.index(c)])
            except (ValueError, IndexError):
                raise TrackError(f"{src}: row {r}: column '{c}' is not a number") from None
            if not math.isfinite(v):
                raise TrackError(f"{src}: row {r}: column '{c}' is not a finite number")
            cols[c].append(v)
        phases.append(row[head.index("phase")].strip() if "phase" in head else "run")
    out = {c: np.asarray(v) for c, v in cols.items()}
    out["phase"] = np.asarray(phases, dtype=object)
    order = np.argsort(out["t"], kind="stable")
    return {k: v[order] for k, v in out.items()}


def to_runlog(result: TrackResult, bot: int = 0, calib: Calibration | None = None,
              commands: dict | None = None, t_offset: float = 0.0, source: str = "<track>") -> runlog.RunLog:
    """Run log of one bot (0-based index); frames where it was lost are left out.

    Without ``commands`` the command columns are 0 and phase ``run``.  With commands
    (from ``read_commands``), each frame takes the last command at or before its time
    ``t + t_offset`` (zero-order hold, as a run log means it); frames before the first
    command get phase ``idle`` and zeros.
    """
    calib = calib or Calibration()
    if not 0 <= bot < result.n_bots:
        raise TrackError(f"{result.source}: bot {bot + 1} not found (tracked {result.n_bots})")
    xy = result.xy_px[:, bot]
    ok = np.all(np.isfinite(xy), axis=1)
    if not ok.any():
        raise TrackError(f"{result.source}: bot {bot + 1} was never found")
    um = calib.to_um(xy[ok])
    t = result.t[ok]
    n = len(t)
    alpha, f, gamma = np.zeros(n), np.zeros(n), np.zeros(n)
    phase = np.full(n, "run", dtype=object)
    if commands is not None:
        k = np.searchsorted(commands["t"], t + t_offset, side="right") - 1
        has = k >= 0
        kk = np.clip(k, 0, None)
        alpha = np.where(has, commands["alpha"][kk], 0.0)
        f = np.where(has, commands["f"][kk], 0.0)
        gamma = np.where(has, commands["gamma"][kk], 0.0)
        phase = np.where(has, commands["phase"][kk], "idle").astype(object)
    frame = np.flatnonzero(ok).astype(float)
    return runlog.from_columns(source=source, t=t, x=um[:, 0], y=um[:, 1], alpha=alpha, f=f,
                               gamma=gamma, phase=phase, frame=frame)
