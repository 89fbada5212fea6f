"""Tracks to run logs: the commands of a recording merged by time, one log per bot."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io import runlog
from ..io.files import check_outputs, per_robot_path
from ..io.table import read_table
from .calibration import PX_PER_UM_PER_X, Calibration
from .detect import TrackError, TrackerConfig
from .sources import open_source
from .tracker import TrackResult, track_frames


def read_commands(path) -> dict:
    """A commands CSV (``t,alpha,f,gamma[,phase]``; s, rad, Hz, rad) as arrays, sorted by t.

    Other columns are ignored; ``phase`` defaults to ``run``.
    """
    cols = ("t", "alpha", "f", "gamma")
    tab = read_table(path, required=cols, numeric_columns=cols, error=TrackError, expected="header")
    out = {c: tab[c] for c in cols}
    out["phase"] = tab["phase"] if "phase" in tab else np.full(len(out["t"]), "run", dtype=object)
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
    extra = {}
    if result.blur_px is not None:
        blur = result.blur_px[ok, bot]
        extra["blur_px"] = np.where(np.isfinite(blur), blur, -1.0)  # -1: not measured
    return runlog.from_columns(source=source, t=t, x=um[:, 0], y=um[:, 1], alpha=alpha, f=f,
                               gamma=gamma, phase=phase, frame=frame, **extra)


#: The fastest the lab's bots roll: a0 ≤ 16 µm per field turn (the largest a0 in its
#: recordings is 15.9 µm) at the videos' 10 Hz.
MAX_SPEED_UM_S = 160.0


def step_bound_um(dt_s, max_speed_um_s: float, diameter_um: float, wobble_diameters: float = 0.25):
    """How far a bot can move in ``dt_s``: rolling at ``max_speed_um_s`` plus its centroid's
    wobble (``wobble_diameters`` × D: localisation, a lobed bot's centroid as it turns)."""
    return max_speed_um_s * np.asarray(dt_s, dtype=float) + wobble_diameters * diameter_um


def track_quality(result: TrackResult, bot: int, calib: Calibration, max_speed_um_s: float,
                  diameter_um: float, frames=None) -> dict:
    """Coverage, refused re-acquisitions and steps of one bot (0-based) against the bound.

    ``frames``: the frames that count for coverage (e.g. where the bot is in the frame);
    default all.  Steps are between consecutive tracked frames, however far apart.
    """
    xy = result.xy_px[:, bot]
    ok = np.all(np.isfinite(xy), axis=1)
    sel = np.zeros(len(ok), bool)
    sel[np.arange(len(ok)) if frames is None else np.asarray(frames, int)] = True
    idx = np.flatnonzero(ok)
    um = calib.to_um(xy[idx]) if len(idx) else np.zeros((0, 2))
    step = np.linalg.norm(np.diff(um, axis=0), axis=1)
    dt = np.diff(result.t[idx])
    bound = step_bound_um(dt, max_speed_um_s, diameter_um)
    over = step > bound
    worst = int(np.argmax(step / bound)) if len(step) else -1
    return {"frames": int(len(ok)), "coverage": float(ok[sel].mean()) if sel.any() else float("nan"),
            "tracked_frames": int(ok.sum()),
            "refused": int(result.refused[bot]) if result.refused is not None else 0,
            "largest_step_um": float(step.max()) if len(step) else 0.0,
            "steps_over_bound": int(over.sum()),
            "worst_step_um": float(step[worst]) if worst >= 0 else 0.0,
            "worst_bound_um": float(bound[worst]) if worst >= 0 else 0.0,
            "worst_frame": int(idx[worst + 1]) if worst >= 0 else -1}


@dataclass(frozen=True)
class TrackSettings:
    """How ``ubot track`` reads a recording (units in the names).

    Pixel scale: ``um_per_px``, else ``objective`` (``0.28985 × objective`` px/µm), else
    inferred from the measured bot diameter and ``diameter_um`` (said).  ``robot`` is
    1-based (bots numbered left to right on the first frame); None: one log per bot.
    ``max_speed_um_s``: the fastest a bot can roll (the tracker's physical gate)."""

    um_per_px: float | None = None
    objective: float | None = None
    fps: float | None = None  # None: the recording's own
    bots: int = 1
    robot: int | None = 1
    polarity: str = "auto"
    diameter_px: float | None = None
    diameter_um: float = 22.0
    max_frames: int | None = None
    max_speed_um_s: float = MAX_SPEED_UM_S


def track_to_logs(source, output, settings: TrackSettings = TrackSettings(), commands=None, preview=None,
                  force: bool = False, say=lambda msg: None):
    """Track bots in a video / camera / image folder and write run log(s) (``ubot track``).

    ``settings``: ``TrackSettings``.  ``commands``: optional CSV ``t,alpha,f,gamma[,phase]``
    merged by time.  ``preview``: a video to write with the tracks, ids and lost markers
    drawn.  Existing outputs (logs, preview) are refused before any work unless ``force``.
    Returns (``TrackResult``, list of written paths).
    """
    s = settings
    um_per_px, objective, fps, bots, polarity = s.um_per_px, s.objective, s.fps, s.bots, s.polarity
    diameter_px, diameter_um, max_speed_um_s = s.diameter_px, s.diameter_um, s.max_speed_um_s
    all_robots = s.robot is None
    for name, v in (("--um-per-px", um_per_px), ("--objective", objective), ("--fps", fps),
                    ("--max-speed-um-s", max_speed_um_s)):
        if v is not None and not v > 0:
            raise TrackError(f"{name} must be positive, got {v}")
    if bots < 1:
        raise TrackError(f"--bots must be at least 1, got {bots}")
    which = range(bots) if all_robots else [int(s.robot) - 1]
    check_outputs([per_robot_path(str(output), b + 1, all_robots and bots > 1) for b in which], force)
    calib_um_per_px = um_per_px or (1.0 / (PX_PER_UM_PER_X * objective) if objective else None)
    if diameter_px is None and calib_um_per_px is not None:
        diameter_px = diameter_um / calib_um_per_px
    if preview is not None:
        from pathlib import Path

        pv = Path(preview).resolve()
        if Path(str(source)).exists() and pv == Path(str(source)).resolve():
            raise TrackError(f"{preview}: --preview would write over the video being tracked")
        if pv.suffix.lower() == ".csv" or pv == Path(str(output)).resolve():
            raise TrackError(f"{preview}: --preview must be a video file (.mp4, .avi), not the log")
        check_outputs([preview], force)
    cmds = read_commands(commands) if commands else None
    src = open_source(source, fps)
    if not src.fps:
        src.close()
        raise TrackError(f"{src.name}: frame rate unknown: pass --fps")
    cfg = TrackerConfig(diameter_px=diameter_px, polarity=polarity, n_bots=bots,
                        max_step_diameters=max_speed_um_s / src.fps / diameter_um)
    writer = None
    if preview is not None:
        from .preview import PreviewWriter

        writer = PreviewWriter(preview, src.fps, scale=0.5 if getattr(src, "is_file", False) else 1.0,
                               overwrite=force)
    try:
        res = track_frames(src, src.fps, cfg, source=src.name, max_frames=s.max_frames,
                           on_frame=None if writer is None else (lambda i, img, tr: writer.add(img, tr)))
    except BaseException:
        if writer is not None:
            writer.close(complete=False)
        raise
    if writer is not None:
        writer.close()
    if writer is not None:
        say(f"preview: {writer.frames} frames -> {preview}")
    how = "given"
    if calib_um_per_px is None:
        calib_um_per_px = diameter_um / res.diameter_px
        how = f"inferred from the bot diameter {res.diameter_px:.1f} px = {diameter_um:g} um"
    calib = Calibration(um_per_px=calib_um_per_px)
    found = res.found_fraction()
    say(f"{src.name}: {len(res.t)} frames at {src.fps:g} fps; {res.polarity} bots, diameter {res.diameter_px:.1f} px; "
        f"scale {calib_um_per_px:.4f} um/px ({how})")
    written = []
    for b in which:
        if not 0 <= b < res.n_bots:
            raise TrackError(f"{src.name}: --robot {b + 1}: only {res.n_bots} bot(s) tracked (use --bots)")
        log = to_runlog(res, b, calib, cmds, source=str(output))
        out = per_robot_path(str(output), b + 1, all_robots and res.n_bots > 1)
        runlog.write(out, log, overwrite=force)
        written.append(out)
        q = track_quality(res, b, calib, max_speed_um_s, diameter_um)
        say(f"bot {b + 1}: tracked in {100 * found[b]:.1f} % of frames, {len(log)} rows -> {out}; "
            f"{q['refused']} refused re-acquisitions; largest step {q['largest_step_um']:.1f} um, "
            f"{q['steps_over_bound']} over the bound {max_speed_um_s:g} um/s x dt + {0.25 * diameter_um:.1f} um")
    return res, written
