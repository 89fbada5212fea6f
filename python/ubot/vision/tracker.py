"""Following bots frame by frame (``Tracker``), and whole recordings (``track_frames``).

1. *Region tracking*: every followed bot is searched for in a region around its predicted
   position (``detect.region_blobs``).
2. *Association*: tracks and candidates are matched by minimum total distance
   (Hungarian), each within a gate of the distance a bot can travel since it was last
   seen; so two bots passing close keep their identities and debris is never jumped to.
3. *Lost state*: a track with no candidate in its gate keeps its last position, is
   marked lost (no run-log row), and its gate grows with the frames lost; after
   ``reacquire_after`` frames a full-frame detection (``detect.detect``) is run to
   re-acquire it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .detect import (Blob, TrackError, TrackerConfig, choose_polarity, detect, estimate_diameter,
                     estimate_diameter_safe, region_blobs, to_gray, _sign)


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
