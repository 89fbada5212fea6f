"""Synthetic bright-field microscope: frames of rolling µbots with ground truth.

Image model, in camera counts (DN, 0…255):

* illumination: a flat level ``background`` with a radial fall-off (vignetting,
  ``vignetting`` = relative loss at the corners) and a linear tilt ``gradient``;
* transmission: every bot is a disk of ``diameter_px`` that transmits ``1 - absorption``
  (dark bots) or adds ``glow`` (bright bots), with an anti-aliased edge, a small bright
  lensing spot at its centre, and Gaussian defocus blur ``blur_sigma_px``;
* clutter: static debris (small dark specks, fixed per seed) and smaller free particles
  that diffuse between frames;
* noise: shot noise (variance = signal / ``gain`` DN²) plus read noise ``read_noise`` DN,
  then rounding to uint8.

Positions are px with integer pixel centres, x right, y down (``ubot.track`` convention);
µm positions go through ``ubot.track.Calibration``.  ``render_frame`` renders one frame
(fast: the static background is cached); ``Microscope`` also moves the free particles;
``render_video`` writes a video and returns the ground truth.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..io import runlog
from ..io.files import atomic_write_text, check_outputs, publish, temp_beside
from .calibration import Calibration


class RenderError(ValueError):
    """A video that cannot be written; the message names the file."""


@dataclass(frozen=True)
class RenderConfig:
    """Camera and scene settings (px, DN; defaults: 1936×1464 mono, 22 µm bots at 10×)."""

    width: int = 1936
    height: int = 1464
    diameter_px: float = 64.0
    dark: bool = True
    background: float = 170.0
    absorption: float = 0.62  # dark bots: fraction of light absorbed at the centre
    glow: float = 70.0  # bright bots: DN added at the centre
    lens_spot: float = 0.25  # bright centre spot (fraction of the contrast), lensing
    blur_sigma_px: float = 1.5
    vignetting: float = 0.25
    gradient: float = 0.08
    read_noise: float = 2.0
    gain: float = 20.0  # e-/DN: shot-noise variance is signal / gain (DN²)
    n_debris: int = 60
    debris_size_px: tuple = (1.0, 6.0)
    n_particles: int = 6
    particle_diameter_frac: tuple = (0.2, 0.45)
    particle_step_px: float = 0.8  # Brownian step per frame (std, px)
    debris_seed: int = 12345
    lobes: int = 0  # 0: disk bots; n ≥ 2: n lobes of 0.6 D around the centre (their centroid wobbles)
    cell_absorption: float = 0.3  # cells (obstacles): fainter than a bot, fraction of light absorbed

    @property
    def shape(self) -> tuple:
        return (self.height, self.width)


@functools.lru_cache(maxsize=8)
def _static_background(cfg: RenderConfig) -> np.ndarray:
    """Illumination × debris transmission (float32 DN), cached per config."""
    h, w = cfg.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    rx, ry = (xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2)
    r2 = (rx**2 + ry**2) / 2.0  # 1 at the corners
    illum = cfg.background * (1.0 - cfg.vignetting * r2) * (1.0 + cfg.gradient * rx)
    trans = np.ones((h, w), np.float32)
    rng = np.random.default_rng(cfg.debris_seed)
    for _ in range(cfg.n_debris):
        size = rng.uniform(*cfg.debris_size_px)
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        depth = rng.uniform(0.15, 0.6)
        if rng.random() < 0.3:  # elongated fibre-like speck
            L = size * rng.uniform(2, 5)
            th = rng.uniform(0, math.pi)
            p0 = (int(x), int(y))
            p1 = (int(x + L * math.cos(th)), int(y + L * math.sin(th)))
            cv2.line(trans, p0, p1, 1.0 - depth, thickness=max(1, int(size / 3)), lineType=cv2.LINE_AA)
        else:
            _stamp(trans, x, y, size, -depth, blur=0.8, multiplicative=True)
    return (illum * trans).astype(np.float32)


def _disk_patch(cx: float, cy: float, radius: float, blur: float):
    """Anti-aliased blurred disk coverage (0…1) on the patch around (cx, cy); (patch, x0, y0)."""
    m = int(math.ceil(radius + 4 * blur + 2))
    x0, y0 = int(math.floor(cx)) - m, int(math.floor(cy)) - m
    n = 2 * m + 2
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    d = np.hypot(xx + x0 - cx, yy + y0 - cy)
    cov = np.clip(radius - d + 0.5, 0.0, 1.0)
    if blur > 0:
        cov = cv2.GaussianBlur(cov, (0, 0), blur)
    return cov, d, x0, y0


def _stamp(img, cx, cy, diameter, amount, blur, multiplicative, spot=0.0):
    """Add (or multiply by 1 + amount·coverage) a blurred disk into ``img`` in place."""
    cov, d, x0, y0 = _disk_patch(cx, cy, diameter / 2.0, blur)
    if spot:
        # Lensing: a small bright spot at the centre reduces the contrast there.
        sp = np.exp(-0.5 * (d / max(diameter * 0.1, 0.7)) ** 2).astype(np.float32)
        cov = cov * (1.0 - spot * sp)
    h, w = img.shape
    xa, ya = max(x0, 0), max(y0, 0)
    xb, yb = min(x0 + cov.shape[1], w), min(y0 + cov.shape[0], h)
    if xa >= xb or ya >= yb:
        return
    c = cov[ya - y0 : yb - y0, xa - x0 : xb - x0]
    if multiplicative:
        img[ya:yb, xa:xb] *= 1.0 + amount * c
    else:
        img[ya:yb, xa:xb] += amount * c


def _stamp_bot(img, x, y, cfg: RenderConfig, blur: float, angle: float = 0.0, diameter=None) -> None:
    d = cfg.diameter_px if diameter is None else diameter
    if cfg.lobes >= 2:  # lobes of 0.6 D on a circle of 0.22 D: the outline turns as the bot rolls
        for k in range(cfg.lobes):
            a = angle + 2.0 * math.pi * k / cfg.lobes
            lx, ly = x + 0.22 * d * math.cos(a), y + 0.22 * d * math.sin(a)
            if cfg.dark:
                _stamp(img, lx, ly, 0.6 * d, -0.6 * cfg.absorption, blur, True)
            else:
                _stamp(img, lx, ly, 0.6 * d, 0.6 * cfg.glow, blur, False)
        return
    if cfg.dark:
        _stamp(img, x, y, d, -cfg.absorption, blur, True, cfg.lens_spot)
    else:
        _stamp(img, x, y, d, cfg.glow, blur, False, cfg.lens_spot)


def render_frame(
    positions_px,
    rng: np.random.Generator,
    cfg: RenderConfig | None = None,
    particles_px=None,
    blur_px=None,
    angles_rad=None,
    decoys_px=None,
    cells_px=None,
) -> np.ndarray:
    """One uint8 monochrome frame with bots at ``positions_px`` ((N, 2) px, x right, y down).

    ``rng`` draws the noise; ``particles_px`` ((M, 3) x, y, diameter px) optionally adds
    free particles (see ``Microscope``).  Static debris and illumination come from
    ``cfg`` (cached).  The failure modes of real footage: ``blur_px`` ((N,) px) defocuses
    each bot by its own σ (a bot leaving the focal plane); ``angles_rad`` ((N,)) turns
    lobed bots (``cfg.lobes``); ``decoys_px`` ((M, 2) px) adds debris that looks like a bot
    (its size and contrast); a bot partly or wholly past the frame's edge is drawn as
    much as is in the frame.  ``cells_px`` ((M, 3) x, y, radius px) are cells on the slide:
    fainter discs (``cfg.cell_absorption``) the bots roll around.
    """
    cfg = cfg or RenderConfig()
    img = _static_background(cfg).copy()
    if cells_px is not None:
        for x, y, r in np.asarray(cells_px, dtype=float).reshape(-1, 3):
            _stamp(img, x, y, 2 * r, -cfg.cell_absorption if cfg.dark else cfg.cell_absorption,
                   cfg.blur_sigma_px, multiplicative=True)
    if particles_px is not None:
        for x, y, dd in np.asarray(particles_px, dtype=float).reshape(-1, 3):
            _stamp(img, x, y, dd, -0.45 if cfg.dark else 0.45, cfg.blur_sigma_px, multiplicative=True)
    if decoys_px is not None and len(decoys_px):
        plain = RenderConfig(**{**cfg.__dict__, "lobes": 0}) if cfg.lobes else cfg
        for x, y in np.atleast_2d(np.asarray(decoys_px, dtype=float)):
            _stamp_bot(img, x, y, plain, cfg.blur_sigma_px)
    pos = np.atleast_2d(np.asarray(positions_px, dtype=float)).reshape(-1, 2)
    for i, (x, y) in enumerate(pos):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        blur = cfg.blur_sigma_px if blur_px is None else float(np.ravel(blur_px)[i])
        angle = 0.0 if angles_rad is None else float(np.ravel(angles_rad)[i])
        _stamp_bot(img, x, y, cfg, blur, angle)
    # Shot + read noise, Gaussian approximation of Poisson (signal ≫ 1 e-).
    var = cv2.max(img, 0.0) * np.float32(1.0 / cfg.gain) + np.float32(cfg.read_noise**2)
    noise = np.empty_like(img)
    # cv2.randn is ~3x faster than numpy here; seeded from rng, so frames stay reproducible.
    cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
    cv2.randn(noise, 0.0, 1.0)
    img += cv2.sqrt(var) * noise
    return cv2.convertScaleAbs(cv2.max(img, 0.0))  # rounds and saturates to 0…255


class Microscope:
    """A scene that persists between frames (free particles diffuse); ``render(bots_px)``.

    ``calibration`` converts µm positions for ``render_um``.
    """

    def __init__(self, cfg: RenderConfig | None = None, seed: int = 0, calibration: Calibration | None = None):
        self.cfg = cfg or RenderConfig()
        self.rng = np.random.default_rng(seed)
        self.calibration = calibration or Calibration()
        c = self.cfg
        self.particles = np.column_stack(
            [self.rng.uniform(0, c.width, c.n_particles), self.rng.uniform(0, c.height, c.n_particles)]
        )
        self.particle_d = c.diameter_px * self.rng.uniform(*c.particle_diameter_frac, c.n_particles)
        self.decoys: list = []  # debris of a bot's size and contrast (drop_debris)
        self.cells_px = np.zeros((0, 3))  # cells on the slide (place_cells_um)

    def render(self, positions_px, blur_px=None, angles_rad=None) -> np.ndarray:
        """Next frame (uint8) with bots at ``positions_px`` (N, 2) px (see ``render_frame``)."""
        c = self.cfg
        if c.n_particles:
            self.particles += self.rng.normal(0.0, c.particle_step_px, self.particles.shape)
            self.particles[:, 0] %= c.width
            self.particles[:, 1] %= c.height
        particles = np.column_stack([self.particles, self.particle_d]) if c.n_particles else None
        return render_frame(positions_px, self.rng, c, particles, blur_px=blur_px,
                            angles_rad=angles_rad, decoys_px=self.decoys, cells_px=self.cells_px)

    def drop_debris(self, xy_px) -> None:
        """From the next frame on, a piece of debris that looks like a bot lies at ``xy_px``."""
        self.decoys.append((float(xy_px[0]), float(xy_px[1])))

    def place_cells_um(self, cells_um) -> None:
        """Cells ((M, 3) x_um, y_um, radius_um, y up) on the slide, in every frame from the next."""
        c = np.asarray(cells_um, dtype=float).reshape(-1, 3)
        xy = self.calibration.to_px(c[:, :2]) if len(c) else np.zeros((0, 2))
        self.cells_px = np.column_stack([xy, c[:, 2] / self.calibration.um_per_px])

    def render_um(self, positions_um) -> np.ndarray:
        """Next frame with bots at (N, 2) µm positions (y up), via ``calibration``."""
        return self.render(self.calibration.to_px(positions_um))

    def frames(self, trajectory_px) -> Iterator[np.ndarray]:
        """Frames for a (T, N, 2) px trajectory."""
        for pos in np.asarray(trajectory_px, dtype=float):
            yield self.render(pos)


def write_video(path, frames, fps: float, fourcc: str | None = None, overwrite: bool = True) -> int:
    """Write uint8 monochrome frames; returns the count.

    Codec: FFV1 (lossless) for ``.avi``/``.mkv`` unless ``fourcc`` is given (``MJPG`` is
    smaller and lossy).  Frames are written as 3-channel BGR, which every codec accepts.
    The video is written beside ``path`` and moved there when complete (``overwrite=False``
    refuses an existing file).
    """
    path = Path(path)
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise RenderError(f"{path}: no frames to write") from None
    h, w = first.shape[:2]
    code = fourcc or ("mp4v" if path.suffix.lower() == ".mp4" else "FFV1")
    fd, tmp = temp_beside(path, keep_suffix=True)
    os.close(fd)
    try:
        vw = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*code), float(fps), (w, h), True)
        if not vw.isOpened():
            raise RenderError(f"{path}: cannot open a video writer (codec {code})")
        n = 0
        try:
            for fr in _chain(first, it):
                vw.write(cv2.cvtColor(fr, cv2.COLOR_GRAY2BGR) if fr.ndim == 2 else fr)
                n += 1
        finally:
            vw.release()
        publish(tmp, path, overwrite)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return n


def _chain(first, it):
    yield first
    yield from it


def crossing_trajectory(n_frames: int, cfg: RenderConfig, min_gap_diameters: float = 1.5,
                        speed_px: float = 3.0) -> np.ndarray:
    """Two bots that pass each other: (T, 2, 2) px, closest centre distance
    ``min_gap_diameters`` diameters at the middle frame."""
    t = np.arange(n_frames) - (n_frames - 1) / 2.0
    cx, cy = cfg.width / 2.0, cfg.height / 2.0
    off = min_gap_diameters * cfg.diameter_px / 2.0
    a = np.column_stack([cx + speed_px * t, np.full(n_frames, cy - off)])
    b = np.column_stack([cx - speed_px * t, np.full(n_frames, cy + off)])
    return np.stack([a, b], axis=1)


def render_video(path, trajectory_px, fps: float = 24.0, cfg: RenderConfig | None = None,
                 seed: int = 0, fourcc: str | None = None, overwrite: bool = True) -> np.ndarray:
    """Render a (T, N, 2) px trajectory to a video file; returns the ground truth (T, N, 2) px."""
    traj = np.asarray(trajectory_px, dtype=float)
    if traj.ndim == 2:
        traj = traj[:, None, :]
    scope = Microscope(cfg, seed=seed)
    write_video(path, scope.frames(traj), fps, fourcc, overwrite)
    return traj


def random_walk_trajectory(n_frames: int, n_bots: int, cfg: RenderConfig, seed: int = 0,
                           speed_px: float = 2.0, min_gap: float = 2.0) -> np.ndarray:
    """Bots rolling with slowly turning headings, kept inside the frame and at least
    ``min_gap`` diameters apart (they turn back on approach): (T, N, 2) px."""
    rng = np.random.default_rng(seed)
    m = cfg.diameter_px
    if cfg.width <= 2 * m or cfg.height <= 2 * m:
        raise RenderError(f"a {cfg.width}x{cfg.height} px frame cannot hold a {m:g} px bot a diameter from its edges")
    pos = np.empty((0, 2))
    for _ in range(1000 * n_bots):  # start well apart
        p = np.array([rng.uniform(m, cfg.width - m), rng.uniform(m, cfg.height - m)])
        if len(pos) == 0 or np.min(np.linalg.norm(pos - p, axis=1)) > 3 * m:
            pos = np.vstack([pos, p])
            if len(pos) == n_bots:
                break
    else:
        raise RenderError(f"a {cfg.width}x{cfg.height} px frame has no room for {n_bots} bots of {m:g} px "
                          "three diameters apart (use --bots, --width/--height or --diameter-px)")
    head = rng.uniform(-math.pi, math.pi, n_bots)
    out = np.empty((n_frames, n_bots, 2))
    for k in range(n_frames):
        out[k] = pos
        head += rng.normal(0, 0.1, n_bots)
        step = speed_px * np.column_stack([np.cos(head), np.sin(head)])
        nxt = pos + step
        for i in range(n_bots):
            for j in range(i + 1, n_bots):
                if np.linalg.norm(nxt[i] - nxt[j]) < min_gap * m:
                    head[[i, j]] += math.pi  # turn back instead of colliding
                    nxt[[i, j]] = pos[[i, j]] - step[[i, j]]
        pos = nxt
        for ax, lim in ((0, cfg.width), (1, cfg.height)):
            lo, hi = pos[:, ax] < m, pos[:, ax] > lim - m
            head[lo | hi] += math.pi
            pos[:, ax] = np.clip(pos[:, ax], m, lim - m)
    return out


@dataclass(frozen=True)
class VideoSpec:
    """A synthetic video's length and motion (``render_to_file``)."""

    frames: int = 120
    bots: int = 2
    fps: float = 24.0  # a run log's own frame rate replaces it
    seed: int = 0
    fourcc: str | None = None  # the codec (None: by the file's extension)


def render_to_file(output, cfg: RenderConfig = RenderConfig(), video: VideoSpec = VideoSpec(), log=None,
                   um_per_px: float | None = None, truth=None, force: bool = False,
                   say=lambda msg: None) -> np.ndarray:
    """Render a synthetic microscope video (``ubot render``) through the microscope ``cfg``;
    returns the ground truth (T, N, 2) px.

    Without ``log`` the bots roll on random smooth paths; with ``log`` (a run log) one bot
    follows its positions (µm → px by ``um_per_px``, centred in the frame), one frame per
    row.  ``truth``: CSV of ``frame,t,bot,x_px,y_px`` (pixel centres integer, y down).
    """
    frames, bots, fps, seed, fourcc = video.frames, video.bots, video.fps, video.seed, video.fourcc
    width, height, diameter_px = cfg.width, cfg.height, cfg.diameter_px
    check_outputs([output] + ([truth] if truth is not None else []), force)
    if frames < 1:
        raise RenderError(f"--frames must be at least 1, got {frames}")
    if log is not None:
        rl = runlog.read(log)
        s = um_per_px or 22.0 / diameter_px
        p = rl.positions_um
        mid = (p.min(0) + p.max(0)) / 2.0
        calib = Calibration(um_per_px=s, origin_px=(width / 2.0 - mid[0] / s, height / 2.0 + mid[1] / s))
        traj = calib.to_px(p)[:, None, :]
        t = rl.t - rl.t[0]
        fps = 1.0 / float(np.median(np.diff(rl.t))) if len(rl) > 1 else fps
    else:
        traj = random_walk_trajectory(frames, bots, cfg, seed=seed)
        t = np.arange(frames) / fps
    gt = render_video(output, traj, fps=fps, cfg=cfg, seed=seed, fourcc=fourcc, overwrite=force)
    if truth is not None:
        lines = ["frame,t,bot,x_px,y_px"]
        for k in range(gt.shape[0]):
            for b in range(gt.shape[1]):
                lines.append(f"{k},{float(t[k])!r},{b + 1},{float(gt[k, b, 0])!r},{float(gt[k, b, 1])!r}")
        atomic_write_text(truth, "\n".join(lines) + "\n", overwrite=force)
    say(f"{output}: {gt.shape[0]} frames {width}x{height} at {fps:g} fps, {gt.shape[1]} bot(s)"
        + (f"; ground truth -> {truth}" if truth else ""))
    return gt
