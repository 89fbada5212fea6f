"""Finding bots in a frame: region detection around a predicted position (the fast path)
and full-frame detection (start-up, re-acquisition).

* *Region detection* (``region_blobs``): a square region around a predicted position is
  thresholded against the region's own background (a quadratic surface fitted to its
  border, so uneven illumination does not matter), split into connected components, and
  each plausible component (area, fill, not cut by the region edge) gives a sub-pixel
  centroid weighted by its contrast above the threshold.
* *Full-frame detection* (``detect``): black-hat (dark bots) or top-hat (bright bots) on an
  image downsampled ~``diameter_px / 6`` times, a robust noise threshold, connected
  components, then the same sub-pixel refinement at full size.

Positions are px with integer pixel centres, x right, y down.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np


class TrackError(ValueError):
    """A source that cannot be read or tracked; the message names the source."""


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
    reacquire_after: frames lost before the search switches from the tracking region to a
        detection (``detect_near``) over the whole gate.
    downsample: full-frame detection downsampling (None: ~diameter_px / 6).
    min_fill, max_eccentricity: shape gate of a lone bot (fill of its bounding box; above
        that eccentricity something is taken to touch it and its outline is circle-fitted).
    wobble_diameters: how far a bot's centroid may move besides rolling (localisation,
        a lobed bot's centroid as it turns), in diameters: the margin of the physical gate.
    reacquire_max_diameters: a lost bot is searched for within this distance of where its
        motion predicts it (and within the physical bound of where it was last seen).
    mass_ratio, area_ratio: appearance gate: a candidate's integrated contrast (area ×
        contrast) over the track's, within 3.5 standard deviations of the bot's own spread
        (learned as it is tracked) and never beyond ``mass_ratio``; its area within
        ``area_ratio`` squared (defocus spreads a bot).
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
    wobble_diameters: float = 0.25
    reacquire_max_diameters: float = 4.0
    area_ratio: tuple = (0.5, 2.0)
    mass_ratio: tuple = (0.5, 2.0)


@dataclass
class Blob:
    """A candidate bot: sub-pixel centre (px), area (px²), contrast (DN above background),
    and its shape and focus: ``ecc`` (0 for a disk, → 1 for a line: the normalised second
    moments), ``fill`` (area over bounding box) and ``blur_px`` (edge blur, the σ in px of
    a Gaussian that would blur a sharp edge of this contrast to the steepest gradient
    seen on the blob's outline; grows as the bot leaves focus).  ``x, y`` is the centroid,
    or, when something touches a round bot (too large, not round), the centre of a circle
    fitted to its outline; ``centroid`` keeps the centroid (a lobed bot's centre)."""

    x: float
    y: float
    area: float
    contrast: float
    ecc: float = 0.0
    fill: float = 1.0
    blur_px: float = float("nan")
    mass: float = 0.0  # integrated contrast (DN·px²) within 0.75 D of the centroid: defocus spreads it, keeps it
    centroid: tuple | None = None  # the contrast-weighted centroid (x, y) px, before any circle fit

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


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
    area_px: float | None = None,
    near_px=None,
) -> list[Blob]:
    """All plausible bots whose whole blob lies in the square region around ``center_px``.

    The region's background is a quadratic surface fitted to its border; a pixel belongs to a
    blob when its contrast exceeds ``threshold_frac`` of the region's peak contrast
    (found after a light blur, so noise does not set it).  The centre is the centroid
    weighted by contrast above that level: unbiased for a symmetric spot.  ``area_px`` is the
    area the size gate expects (default: the disk of ``diameter_px``; a tracker passes the
    bot's own, which grows as it leaves focus).  Gaps narrower than ~D/10 in the mask are
    closed first, so the lobes of a lobed bot stay one blob.  ``near_px``: where the bot is
    expected (a tracker's prediction); a blob up to 2.4× the area is then taken too (the bot
    touching something of its own size) and split, keeping the part nearest that point.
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
    disk = math.pi / 4.0 * diameter_px**2
    area0 = area_px or disk
    lo, hi = cfg.area_range[0] * area0, cfg.area_range[1] * area0
    max_aspect = 2.0
    if near_px is not None:
        hi, max_aspect = max(hi, 2.4 * area0), 2.6

    def blobs_of(contours, mask):
        out = []
        ph, pw = patch.shape
        for cnt in contours:
            bx, by, bw, bh = cv2.boundingRect(cnt)
            if bw * bh < lo or bx == 0 or by == 0 or bx + bw >= pw or by + bh >= ph:
                continue  # too small, or cut by the region edge (another region holds it whole)
            if not (1.0 / max_aspect <= bw / bh <= max_aspect):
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
            centroid = (x0 + bx + mx, y0 + by + my)
            ecc = math.hypot(m["mu20"] - m["mu02"], 2.0 * m["mu11"]) / max(m["mu20"] + m["mu02"], 1e-9)
            if area > 1.1 * max(area0, disk) or ecc > cfg.max_eccentricity:
                # Not a lone disk: something (a particle, debris) touches the bot.  Open the
                # mask with a disk of 0.6 D (erases anything narrower, and the bridges),
                # then fit a circle to what is left, trimming points that stick out.
                near = None if near_px is None else (float(near_px[0]) - x0 - bx, float(near_px[1]) - y0 - by)
                fit = _robust_centre(filled, diameter_px, near=near, merged=area > 1.5 * area0)
                if fit is not None:
                    mx, my = fit
                elif area > 1.5 * area0:
                    continue  # the bot merged with something of its size: no trustworthy centre
            # Integrated contrast over a square of 1.5 D around the centroid (the light a
            # blurred bot spreads past its outline), the same whatever the region's size.
            e = int(0.75 * diameter_px)
            ix, iy = int(round(bx + mx)), int(round(by + my))
            mass = float(cv2.sumElems(cv2.max(c[max(iy - e, 0) : iy + e + 1, max(ix - e, 0) : ix + e + 1], 0.0))[0])
            g = float(_gradient_magnitude(c[max(by - 3, 0) : by + bh + 3, max(bx - 3, 0) : bx + bw + 3]).max())
            blur = peak / (g * SQRT_2PI) if g > 0 else float("inf")
            out.append(Blob(x=x0 + bx + mx, y=y0 + by + my, area=area, contrast=peak, ecc=ecc,
                            fill=area / float(bw * bh), blur_px=blur, centroid=centroid, mass=mass))
        return out

    out = blobs_of(contours, mask)
    if not out and len(contours) > 1 and diameter_px >= 24:
        # Several pieces and no bot: close gaps of ~D/10 (the lobes of a lobed bot), retry.
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk_kernel(max(int(0.1 * diameter_px) | 1, 3)))
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        out = blobs_of(contours, mask)
    return out


SQRT_2PI = math.sqrt(2.0 * math.pi)


def _gradient_magnitude(c: np.ndarray) -> np.ndarray:
    """|∇c| (DN per px) after a 3×3 box: the Sobel kernels sum to 8× the central difference."""
    sm = cv2.blur(c, (3, 3))
    gx = cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=3)
    return cv2.magnitude(gx, gy) * np.float32(1.0 / 8.0)


@functools.lru_cache(maxsize=16)
def _disk_kernel(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _robust_centre(mask: np.ndarray, diameter_px: float, iters: int = 5, near=None, merged: bool = False):
    """Centre (x, y) px of a bot in a mask that also holds a touching particle.

    Opening by a 0.6 D disk removes what is narrower than that; a circle is then fitted
    to the remaining outline (algebraic least squares), refitted on the points within
    1.5 px of it.  None when nothing bot-like is left, or when the blob is ``merged`` (as
    large as two bots) and the opening does not split it.
    """
    k = max(int(0.6 * diameter_px) | 1, 3)
    pad = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    opened = cv2.morphologyEx(pad, cv2.MORPH_OPEN, _disk_kernel(k))
    cs, _ = cv2.findContours(opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    disk = math.pi / 4.0 * diameter_px**2
    cs = [c for c in cs if cv2.contourArea(c) > 0.2 * disk] or cs
    if len(cs) == 1 and merged:
        return None  # still one blob of two bots' size: which part is the bot is unknown
    if near is not None and len(cs) > 1:  # the part where the bot is expected
        def dist(c):
            m = cv2.moments(c)
            return math.inf if m["m00"] <= 0 else math.hypot(m["m10"] / m["m00"] - 1.0 - near[0],
                                                             m["m01"] / m["m00"] - 1.0 - near[1])
        best = min(cs, key=dist)
    else:
        best = max(cs, key=cv2.contourArea)
    pts = best.reshape(-1, 2).astype(np.float64) - 1.0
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


def flatten_background(img: np.ndarray, kernel_px: int, polarity: str = "dark") -> np.ndarray:
    """Contrast of objects narrower than ``kernel_px`` over a flattened background (float32 DN).

    The background is the image closed (dark objects) or opened (bright) by a square of
    ``kernel_px``: what remains once everything narrower is removed.  Dark objects'
    contrast is taken relative to it, ``(bg − I)·mean(bg)/bg``, so a bot in a dim corner
    scores like one in the bright centre (bright-field = illumination × transmission);
    bright objects' is ``I − bg``.
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (kernel_px, kernel_px))
    img = img.astype(np.float32, copy=False)
    if polarity == "dark":
        bg = cv2.morphologyEx(img, cv2.MORPH_CLOSE, kernel)
        return (bg - img) * (float(bg.mean()) / cv2.max(bg, 1.0))
    return img - cv2.morphologyEx(img, cv2.MORPH_OPEN, kernel)


def detect_near(gray: np.ndarray, center_px, half_px: float, diameter_px: float, polarity: str = "dark",
                cfg: "TrackerConfig | None" = None) -> list[Blob]:
    """``detect`` within the square of half-size ``half_px`` around ``center_px`` (frame px)."""
    gray = to_gray(gray)
    h, w = gray.shape[:2]
    half = max(float(half_px), 1.5 * diameter_px)
    x0, y0 = max(int(center_px[0] - half), 0), max(int(center_px[1] - half), 0)
    x1, y1 = min(int(center_px[0] + half) + 1, w), min(int(center_px[1] + half) + 1, h)
    if x1 - x0 < diameter_px or y1 - y0 < diameter_px:
        return []
    blobs = detect(gray[y0:y1, x0:x1], diameter_px, polarity, cfg)
    for b in blobs:
        b.x += x0
        b.y += y0
    return blobs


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
    hat = flatten_background(small, k, polarity)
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
