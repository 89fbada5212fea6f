"""Following bots frame by frame (``Tracker``), and whole recordings (``track_frames``).

1. *Motion*: each bot has a constant-velocity Kalman filter (``motion.MotionModel``) fed,
   in a run, the commanded displacement; it predicts where the bot is in the next frame.
2. *Search*: a bot is searched for around its prediction only: in a region of
   ``roi_diameters`` plus its gate (``detect.region_blobs``) while it is tracked, and by a
   detection over its gate (``detect.detect_near``) once it has been lost for
   ``reacquire_after`` frames; never across the frame.  Only a bot never seen yet
   (``n_bots`` more than were on the first frame) is looked for over the whole frame.
3. *Gate and association*: a candidate must pass the filter's Mahalanobis gate, the
   physical bound (no farther from where the bot was last seen than it can roll in that
   time, plus its centroid's wobble) and the appearance gate (area, contrast); tracks and
   candidates are then matched at minimum total cost (Hungarian), the cost being the
   Mahalanobis distance plus the appearance mismatch.
4. *Lost, refused, out*: a bot with no candidate is reported lost (NaN), never swapped
   for the nearest dark blob; ``refused`` when its search held candidates the gate turned
   down (a jump that was not taken); ``out`` when its motion has carried it past the
   frame's edge: it is then searched for where it left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .detect import (Blob, TrackError, TrackerConfig, choose_polarity, detect, detect_near, estimate_diameter,
                     estimate_diameter_safe, region_blobs, to_gray, _sign)
from .motion import MotionConfig, MotionModel

#: Per-frame status of a bot (``Tracker.status()``, ``TrackResult.status``).
UNSEEN, LOST, TRACKED, REFUSED, OUT = -1, 0, 1, 2, 3
STATUS_NAMES = {UNSEEN: "unseen", LOST: "lost", TRACKED: "tracked", REFUSED: "refused", OUT: "out"}
_FAR = 1e9  # cost outside the gate


def _linear_sum_assignment():
    # Imported on first use (SciPy's import costs ~0.5 s); Tracker.__init__ warms it.
    from scipy.optimize import linear_sum_assignment

    return linear_sum_assignment


@dataclass
class _Track:
    id: int
    motion: MotionModel | None = None
    area: float = 0.0
    contrast: float = 0.0
    blur_px: float = math.nan
    ecc: float = 0.0
    mass: float = 0.0
    mass_var: float = 0.15**2  # variance of the log integrated contrast between frames (learned)
    lost: int = 0  # frames in a row without a match
    status: int = UNSEEN
    refused: int = 0  # frames in which the gate turned candidates down (total)
    search: tuple = field(default_factory=tuple)  # (centre, half-size) searched this frame

    @property
    def seen(self) -> bool:
        return self.motion is not None


class Tracker:
    """Follows ``cfg.n_bots`` bots frame by frame; call ``update(frame)`` for each frame.

    ``update`` returns an (n_bots, 2) array of positions (px), NaN for a bot that is lost
    (or not yet found) in that frame; ``status()`` says why.  Identities are fixed at first
    detection, numbered left to right.  ``update(frame, command_px=u)`` tells the motion
    model the displacement the command should cause this frame (px; (2,) for every bot,
    as one global field moves them alike, or (n_bots, 2)).
    """

    def __init__(self, cfg: TrackerConfig | None = None):
        self.cfg = cfg or TrackerConfig()
        self.diameter_px = self.cfg.diameter_px
        self.polarity = self.cfg.polarity
        self.tracks: list[_Track] = []
        self.frame_index = -1
        self.shape = None
        if self.cfg.n_bots > 1:
            _linear_sum_assignment()  # import now, not in the middle of a run

    # -- set-up
    def _setup(self, gray):
        if self.polarity == "auto":
            self.polarity = choose_polarity(gray, self.diameter_px, self.cfg.n_bots)
        if self.diameter_px is None:
            self.diameter_px = estimate_diameter(gray, self.polarity, self.cfg.n_bots)
        _sign(self.polarity)

    def motion_config(self) -> MotionConfig:
        """The motion model's noise and bounds for this bot size."""
        d, c = self.diameter_px, self.cfg
        step = c.max_step_diameters * d
        return MotionConfig(r_px=max(0.5, 0.06 * d), q_pos_px=max(0.5, c.wobble_diameters * d / 3.0),
                            q_vel_px=max(0.3, 0.15 * step), max_step_px=step, margin_px=c.wobble_diameters * d)

    def _start(self, tr: _Track, b: Blob) -> None:
        tr.motion = MotionModel(b.xy, self._mcfg)
        tr.area, tr.contrast, tr.blur_px, tr.ecc, tr.mass = b.area, b.contrast, b.blur_px, b.ecc, b.mass
        tr.lost, tr.status = 0, TRACKED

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
        self._mcfg = self.motion_config()
        blobs.sort(key=lambda b: (b.x, b.y))
        self.tracks = [_Track(id=i) for i in range(self.cfg.n_bots)]
        for tr, b in zip(self.tracks, blobs):
            self._start(tr, b)

    # -- per frame
    def update(self, frame: np.ndarray, command_px=None) -> np.ndarray:
        """Process one frame; (n_bots, 2) positions in px (NaN where not tracked)."""
        gray = to_gray(frame)
        self.frame_index += 1
        self.shape = gray.shape[:2]
        if self.frame_index == 0 or self.diameter_px is None or self.polarity == "auto":
            self._setup(gray)
        if not self.tracks:
            self._initialise(gray)
            return self.positions()
        u = None if command_px is None else np.broadcast_to(np.asarray(command_px, float), (len(self.tracks), 2))
        cands: list[Blob] = []
        for i, tr in enumerate(self.tracks):
            if tr.seen:
                tr.motion.predict(None if u is None else u[i])
                self._keep_in_frame(tr)
                self._search(gray, tr, cands)
        if any(not tr.seen for tr in self.tracks) and self.frame_index % 3 == 0:
            self._add(cands, detect(gray, self.diameter_px, self.polarity, self.cfg))
        self._associate(cands)
        return self.positions()

    def _add(self, cands: list[Blob], blobs) -> None:
        d = 0.5 * self.diameter_px
        for b in blobs:
            if all(math.hypot(b.x - o.x, b.y - o.y) > d for o in cands):
                cands.append(b)

    def _radius(self, tr: _Track) -> float:
        return min(tr.motion.search_radius_px(), self.cfg.reacquire_max_diameters * self.diameter_px)

    def _search(self, gray, tr: _Track, cands: list[Blob]) -> None:
        d, pred = self.diameter_px, tr.motion.xy
        r = self._radius(tr)
        if tr.lost == 0:  # tracked: the bot whole, wherever its gate allows this frame
            half = 0.55 * d + min(r, self._mcfg.max_step_px + self._mcfg.margin_px)
            found = region_blobs(gray, pred, half, d, self.polarity, self.cfg, area_px=tr.area, near_px=pred)
        elif tr.lost < self.cfg.reacquire_after:
            half = self.cfg.roi_diameters * d + r
            found = region_blobs(gray, pred, half, d, self.polarity, self.cfg, area_px=tr.area)
        else:
            half = r + 0.75 * d
            found = detect_near(gray, pred, half, d, self.polarity, self.cfg)
        tr.search = (pred, half)
        self._add(cands, found)

    def _keep_in_frame(self, tr: _Track) -> None:
        """A prediction past the frame's edge stops there: the bot left, and is searched
        for where it left."""
        h, w = self.shape
        m = 0.5 * self.diameter_px
        x, y = tr.motion.p
        cx, cy = min(max(x, -m), w - 1 + m), min(max(y, -m), h - 1 + m)
        if cx != x or cy != y:
            tr.motion.hold((cx, cy))
            tr.status = OUT

    def _appearance(self, tr: _Track, b: Blob, d2: float = math.inf) -> float | None:
        """Appearance cost of a candidate for a track (None: outside the gate).

        The feature that must match is the bot's integrated contrast (``Blob.mass``: the
        light it absorbs, which defocus spreads but does not change).  Its spread is
        learned per bot (a lobed bot's varies as it turns): the gate is 3.5 of its standard
        deviations, within ``mass_ratio``; a candidate right where the motion model puts
        the bot (within 1.5 σ) only needs to be within ``mass_ratio`` (a bot coming back
        into focus).  The area may change more (defocus), within ``area_ratio`` squared.
        """
        la = math.log(max(b.area, 1e-9) / max(tr.area, 1e-9))
        lm = math.log(max(b.mass, 1e-9) / max(tr.mass, 1e-9))
        lo, hi = (math.log(r) for r in self.cfg.mass_ratio)
        sd = math.sqrt(tr.mass_var)
        k = math.inf if d2 <= 1.5**2 else 3.5
        if not (max(lo, -k * sd) <= lm <= min(hi, k * sd)):
            return None
        a_lo, a_hi = (math.log(r) for r in self.cfg.area_ratio)
        if not (2 * a_lo <= la <= 2 * a_hi):
            return None
        return (lm / sd) ** 2 + (la / 0.5) ** 2

    def _cost(self, tr: _Track, b: Blob) -> float:
        z = self._centre(tr, b)
        ok, d2 = tr.motion.gate(z)
        if not ok:
            return _FAR
        if tr.lost and np.linalg.norm(z - tr.motion.xy) > self.cfg.reacquire_max_diameters * self.diameter_px:
            return _FAR
        if tr.lost and self._claimed_by_other(tr, b):
            return _FAR
        app = self._appearance(tr, b, d2)
        return _FAR if app is None else d2 + app

    def _centre(self, tr: _Track, b: Blob) -> np.ndarray:
        """A lobed bot (never round: its eccentricity stays high) is at its centroid, unless
        the blob is much larger than the bot (something touches it); a round one at the
        circle fitted to its outline when something touches it (``Blob.x, y``)."""
        lobed = tr.ecc > 5.0 * self.cfg.max_eccentricity
        if lobed and b.centroid is not None and b.area <= 1.3 * tr.area:
            return np.asarray(b.centroid, dtype=float)
        return b.xy

    def _free_for_new_track(self, b: Blob) -> bool:
        """A never-seen bot only takes a blob outside every other bot's search."""
        for o in self.tracks:
            if o.seen:
                centre, half = o.search if o.search else (o.motion.xy, 0.0)
                if np.max(np.abs(b.xy - centre)) <= half + 0.75 * self.diameter_px:
                    return False
        return True

    def _claimed_by_other(self, tr: _Track, b: Blob) -> bool:
        """A lost bot does not take a blob next to where another bot, seen a moment ago,
        is predicted: that blob is the other bot (identities are never swapped)."""
        for o in self.tracks:
            if o is not tr and o.seen and o.lost <= 2:
                if np.linalg.norm(b.xy - o.motion.xy) < 1.5 * self.diameter_px:
                    return True
        return False

    def _associate(self, cands: list[Blob]):
        n_t, n_c = len(self.tracks), len(cands)
        cost = [[_FAR] * max(n_c, 1) for _ in range(n_t)]
        for i, tr in enumerate(self.tracks):
            for j, b in enumerate(cands):
                if tr.seen:
                    cost[i][j] = self._cost(tr, b)
                elif self._free_for_new_track(b):
                    cost[i][j] = 1e6  # a placeholder takes whatever is left over
        if n_c == 0:
            rows, cols = [], []
        elif n_t == 1:
            rows, cols = [0], [min(range(n_c), key=cost[0].__getitem__)]
        else:
            rows, cols = _linear_sum_assignment()(np.array(cost))
        matched, taken = set(), set()
        for i, j in zip(rows, cols):
            if cost[i][j] >= _FAR:
                continue
            tr, b = self.tracks[i], cands[j]
            if not tr.seen:
                self._start(tr, b)
            else:
                tr.motion.update(self._centre(tr, b))
                lm = math.log(max(b.mass, 1e-9) / max(tr.mass, 1e-9))
                tr.mass = 0.9 * tr.mass + 0.1 * b.mass
                tr.mass_var = min(max(0.95 * tr.mass_var + 0.05 * lm * lm, 0.1**2), 0.5**2)
                tr.area = 0.9 * tr.area + 0.1 * b.area
                if b.area <= 1.1 * tr.area:  # a blob grown by something touching says nothing of the bot's shape
                    tr.ecc = 0.97 * tr.ecc + 0.03 * b.ecc
                tr.contrast = 0.9 * tr.contrast + 0.1 * b.contrast
                tr.blur_px = b.blur_px
                tr.lost, tr.status = 0, TRACKED
            matched.add(i)
            taken.add(j)
        for i, tr in enumerate(self.tracks):
            if i in matched or not tr.seen:
                continue
            tr.lost += 1
            centre, half = tr.search
            turned_down = any(j not in taken and np.max(np.abs(cands[j].xy - centre)) <= half
                              for j in range(n_c))
            if turned_down:
                tr.refused += 1
            if tr.status != OUT:
                tr.status = REFUSED if turned_down else LOST
            elif turned_down:
                tr.status = REFUSED

    # -- results
    def positions(self) -> np.ndarray:
        """(n_bots, 2) current positions, px; NaN for bots not tracked in this frame."""
        out = np.full((len(self.tracks), 2), np.nan)
        for i, tr in enumerate(self.tracks):
            if tr.status == TRACKED:
                out[i] = tr.motion.anchor  # the measured centre, not the filter's
        return out

    def status(self) -> np.ndarray:
        """(n_bots,) status codes of this frame (``TRACKED``, ``LOST``, ``REFUSED``, ``OUT``, ``UNSEEN``)."""
        return np.array([tr.status for tr in self.tracks], dtype=int)

    def predicted(self) -> np.ndarray:
        """(n_bots, 2) where the motion model puts each bot now, px (NaN: never seen)."""
        return np.array([tr.motion.xy if tr.seen else (np.nan, np.nan) for tr in self.tracks]).reshape(-1, 2)

    def blur_px(self) -> np.ndarray:
        """(n_bots,) edge blur σ (px) of each bot when last measured."""
        return np.array([tr.blur_px for tr in self.tracks], dtype=float)

    def refused(self) -> np.ndarray:
        """(n_bots,) frames in which each bot's gate turned candidates down, so far."""
        return np.array([tr.refused for tr in self.tracks], dtype=int)


@dataclass
class TrackResult:
    """Every bot in every frame: ``xy_px`` (frames, bots, 2), NaN when not tracked;
    ``status`` (frames, bots) codes; ``blur_px`` (frames, bots) edge blur σ when tracked;
    ``refused`` (bots,) frames in which a bot's gate turned candidates down."""

    t: np.ndarray
    xy_px: np.ndarray
    diameter_px: float
    polarity: str
    source: str = ""
    status: np.ndarray | None = None
    blur_px: np.ndarray | None = None
    refused: np.ndarray | None = None

    @property
    def n_bots(self) -> int:
        return self.xy_px.shape[1]

    def found_fraction(self) -> np.ndarray:
        """Per bot, the fraction of frames it was tracked in."""
        return np.mean(np.all(np.isfinite(self.xy_px), axis=2), axis=0)


def track_frames(frames: Iterable[np.ndarray], fps: float, cfg: TrackerConfig | None = None,
                 source: str = "", max_frames: int | None = None, on_frame=None) -> TrackResult:
    """Track every frame of an iterable (frame i at time i / fps s).

    ``on_frame(i, image, tracker)`` is called after each frame (e.g. to draw a preview).
    """
    if not (fps and fps > 0):
        raise TrackError(f"{source or 'frames'}: frame rate unknown: pass fps (--fps)")
    tracker = Tracker(cfg)
    xs, st, bl = [], [], []
    for i, fr in enumerate(frames):
        if max_frames is not None and i >= max_frames:
            break
        try:
            xs.append(tracker.update(fr))
        except TrackError as e:
            raise TrackError(f"{source or 'frames'}: frame {i}: {e}") from None
        st.append(tracker.status())
        bl.append(tracker.blur_px())
        if on_frame is not None:
            on_frame(i, fr, tracker)
    if not xs:
        raise TrackError(f"{source or 'frames'}: no frames")
    n = max(len(x) for x in xs)
    arr = np.full((len(xs), n, 2), np.nan)
    status = np.full((len(xs), n), UNSEEN, dtype=int)
    blur = np.full((len(xs), n), np.nan)
    for i, (x, s, b) in enumerate(zip(xs, st, bl)):
        arr[i, : len(x)] = x
        status[i, : len(s)] = s
        blur[i, : len(b)] = np.where(s == TRACKED, b, np.nan)
    refused = np.zeros(n, dtype=int)
    refused[: len(tracker.tracks)] = tracker.refused()
    return TrackResult(t=np.arange(len(xs)) / float(fps), xy_px=arr, diameter_px=float(tracker.diameter_px),
                       polarity=tracker.polarity, source=source, status=status, blur_px=blur, refused=refused)
