"""CLI commands of the vision side: ``track``, ``import-xlsx``, ``report-fit``, ``render``.

``add_commands(subparsers)`` registers them on the main ``ubot`` parser.  Each command's
work is a plain function (``run_track``, ``run_import_xlsx``, ``run_report_fit``,
``run_render``) with keyword defaults, callable headless from tests.  Bad input raises
a ``ValueError`` subclass naming file, sheet, column or row; the command handlers print
``ubot: error: <message>`` on one line to stderr and exit with status 2.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from . import recordings, runlog

HELD_OUT_BLOCK_S = 2.0


# --------------------------------------------------------------------------- helpers
def _say(msg: str, quiet: bool = False):
    if not quiet:
        print(msg)


class UsageError(ValueError):
    """A bad option value; the message names the option."""


def _known_errors() -> tuple:
    """Errors that mean bad input (reported in one line), not a bug (left to traceback)."""
    from . import learn, render, track

    return (UsageError, runlog.RunLogError, track.TrackError, render.RenderError,
            learn.TrainingError, learn.ModelFileError, OSError)


def _handler(fn):
    """Wrap a command: one-line ``ubot: error: ...`` and exit status 2 on bad input."""

    def run(args):
        try:
            fn(args)
        except _known_errors() as e:  # RecordingError is a RunLogError
            msg = " ".join(str(e).split()) or type(e).__name__
            print(f"ubot: error: {msg}", file=sys.stderr)
            sys.exit(2)
        return 0

    return run


def _robot_path(out: str, robot: int, many: bool) -> Path:
    if "{robot}" in out:
        return Path(out.replace("{robot}", str(robot)))
    if not many:
        return Path(out)
    p = Path(out)
    return p.with_name(f"{p.stem}_robot{robot}{p.suffix or '.csv'}")


# --------------------------------------------------------------------------- import-xlsx
def run_import_xlsx(path, output, robot: int | None = 1, all_robots: bool = False,
                    objective: float | None = None, um_per_px: float | None = None,
                    keep_stuck: bool = False, quiet: bool = False) -> list:
    """Import robot ``robot`` (or every robot) of a workbook to run log(s).

    ``output`` may hold ``{robot}``; with several robots and no ``{robot}`` the files are
    ``<stem>_robot<N>.csv``.  Returns the ``recordings.ImportResult`` list.
    """
    if all_robots:
        results = recordings.import_workbook(path, objective=objective, um_per_px=um_per_px, keep_stuck=keep_stuck)
    else:
        results = [recordings.import_robot(path, int(robot), objective=objective, um_per_px=um_per_px,
                                           keep_stuck=keep_stuck)]
    for r in results:
        out = _robot_path(str(output), r.robot, len(results) > 1)
        runlog.write(out, r.log)
        raw = f" (raw {r.px_per_um_raw:.4f})" if r.px_per_um_raw is not None else ""
        n_idle = int(np.sum(r.log.phase == "idle"))
        n_learn = int(np.sum(r.log.phase == "learn"))
        _say(
            f"robot {r.robot}: {len(r.log)} rows -> {out}; pixel scale {r.px_per_um:.4f} px/um = "
            f"{r.um_per_px:.4f} um/px, {r.scale_source}{raw}; {n_idle} idle, {n_learn} learn, "
            f"{r.rows_stuck} stuck rows, {r.rows_dropped} dropped (no finite position/time)",
            quiet,
        )
    return results


# --------------------------------------------------------------------------- report-fit
def heldout_split(t: np.ndarray, fold: int, block_s: float = HELD_OUT_BLOCK_S, every: int = 3) -> np.ndarray:
    """Held-out mask: 2 s blocks (from the first row) whose index ≡ ``fold`` (mod ``every``)."""
    b = np.floor((t - t[0]) / block_s).astype(int)
    return (b % every) == fold


def fit_heldout(log: runlog.RunLog, fold: int = 2, span: int = 1, block_s: float = HELD_OUT_BLOCK_S,
                **fit_kw) -> dict:
    """Fit on the other blocks' idle+learn rows; errors of both models on the held-out rows.

    Rows whose velocity interval ``[t_k, t_k+1]`` crosses a block edge belong to neither
    set (so no training velocity uses a held-out position).  The velocity of held-out rows
    comes from ``learn.estimate_velocity(log, span)`` on the whole log, the same estimator
    training uses.  Errors are the norm ``|v_pred − v_meas|`` in µm/s, split into
    commanded rows (``learn``, f > 0) and field-off rows (``idle``).
    """
    from . import learn

    held = heldout_split(log.t, fold, block_s)
    h = (span - 1) // 2
    n = len(log)
    # A row's velocity uses rows k-h … k+1+h: all must lie on the same side.
    idx = np.arange(n)
    lo, hi = np.clip(idx - h, 0, n - 1), np.clip(idx + 1 + h, 0, n - 1)
    pure_held = held & held[lo] & held[hi]
    pure_train = ~held & ~held[lo] & ~held[hi]
    phase = log.phase.copy()
    phase[~pure_train] = "heldout"
    train = runlog.RunLog(t=log.t, x=log.x, y=log.y, alpha=log.alpha, f=log.f, gamma=log.gamma,
                          phase=phase, extra={}, source=log.source)
    model = learn.fit_from_log(train, span=span, **fit_kw)
    v = learn.estimate_velocity(log, span=span)
    ok = pure_held & np.isfinite(v).all(1)
    out = {"fold": fold, "model": model}
    for name, mask in (("learn", ok & (log.phase == "learn") & (log.f > 0)), ("idle", ok & (log.phase == "idle"))):
        a, f = log.alpha[mask], log.f[mask]
        if mask.any():
            el = np.linalg.norm(model.predict_velocity(a, f) - v[mask], axis=1)
            ep = np.linalg.norm(model.predict_parametric(a, f) - v[mask], axis=1)
        else:
            el = ep = np.zeros(0)
        out[name] = {"n": int(mask.sum()), "err_learned": el, "err_parametric": ep}
    return out


def _med(x) -> float:
    return float(np.median(x)) if len(x) else math.nan


def run_report_fit(path, robot: int | None = None, folds: str = "all", span: int = 1,
                   objective: float | None = None, um_per_px: float | None = None,
                   quiet: bool = False, **fit_kw) -> list:
    """Held-out comparison of the learned model and the paper's parametric model.

    ``path``: a run log CSV, or an ``.xlsx`` workbook (imported on the fly: robot
    ``robot`` or every robot).  ``folds``: ``"all"`` runs the three offsets of "every
    third 2 s block" (each row held out once, results pooled), or ``"0"``, ``"1"``,
    ``"2"`` one offset.  Returns one dict per log: ``learned``, ``parametric`` (pooled
    median errors on commanded rows, µm/s), ``idle_learned``, ``idle_parametric``,
    ``n`` and per-fold details.
    """
    path = Path(path)
    if path.suffix.lower() in (".xlsx", ".xlsm"):
        if robot is None:
            res = recordings.import_workbook(path, objective=objective, um_per_px=um_per_px)
        else:
            res = [recordings.import_robot(path, int(robot), objective=objective, um_per_px=um_per_px)]
        logs = [(f"{path.name} robot {r.robot} ({r.px_per_um:.4f} px/um, {r.scale_source})", r.log) for r in res]
    else:
        logs = [(path.name, runlog.read(path))]
    if folds == "all":
        fold_list = [0, 1, 2]
    elif str(folds) in ("0", "1", "2"):
        fold_list = [int(folds)]
    else:
        raise UsageError(f"--folds must be 'all', 0, 1 or 2, got {folds!r}")
    reports = []
    _say(
        f"held out: every third {HELD_OUT_BLOCK_S:g} s block (fold k holds out blocks k, k+3, ...); "
        f"velocity: learn.estimate_velocity(span={span}) on every row; "
        f"error: median |v_pred - v_meas| (vector norm, um/s)",
        quiet,
    )
    for name, log in logs:
        per = [fit_heldout(log, fold=k, span=span, **fit_kw) for k in fold_list]
        pooled = {}
        for part in ("learn", "idle"):
            for m in ("err_learned", "err_parametric"):
                pooled[(part, m)] = np.concatenate([p[part][m] for p in per])
        rep = {
            "name": name,
            "n": int(sum(p["learn"]["n"] for p in per)),
            "n_idle": int(sum(p["idle"]["n"] for p in per)),
            "learned": _med(pooled[("learn", "err_learned")]),
            "parametric": _med(pooled[("learn", "err_parametric")]),
            "idle_learned": _med(pooled[("idle", "err_learned")]),
            "idle_parametric": _med(pooled[("idle", "err_parametric")]),
            "folds": [
                {
                    "fold": p["fold"],
                    "n": p["learn"]["n"],
                    "learned": _med(p["learn"]["err_learned"]),
                    "parametric": _med(p["learn"]["err_parametric"]),
                    "a0_hat_um": p["model"].a0_hat_um,
                    "drift_hat_um_s": [float(d) for d in p["model"].drift_hat_um_s],
                    "f_is_input": p["model"].f_is_input,
                }
                for p in per
            ],
        }
        reports.append(rep)
        if not quiet:
            print(f"\n{name}: {len(log)} rows")
            print("  fold  held-out commanded rows  learned  parametric   a0_hat um  f input")
            for fr in rep["folds"]:
                print(f"  {fr['fold']:>4}  {fr['n']:>23}  {fr['learned']:7.2f}  {fr['parametric']:10.2f}"
                      f"   {fr['a0_hat_um']:9.3f}  {'yes' if fr['f_is_input'] else 'no'}")
            better = "learned better" if rep["learned"] < rep["parametric"] else "parametric better"
            print(f"  pooled commanded rows (f > 0, n={rep['n']}): learned {rep['learned']:.2f} um/s, "
                  f"parametric {rep['parametric']:.2f} um/s ({better})")
            print(f"  pooled field-off rows (idle, n={rep['n_idle']}): learned {rep['idle_learned']:.2f} um/s, "
                  f"parametric {rep['idle_parametric']:.2f} um/s")
    return reports


# --------------------------------------------------------------------------- track
def run_track(source, output, um_per_px: float | None = None, objective: float | None = None,
              fps: float | None = None, bots: int = 1, robot: int | None = 1, all_robots: bool = False,
              polarity: str = "auto", diameter_px: float | None = None, diameter_um: float = 22.0,
              commands=None, max_frames: int | None = None, quiet: bool = False):
    """Track bots in a video / camera / image folder and write run log(s).

    Pixel scale: ``um_per_px``, else ``objective`` (``0.28985 × objective`` px/µm), else
    inferred from the measured bot diameter and ``diameter_um`` (printed).  ``robot`` is
    1-based (bots numbered left to right on the first frame); ``all_robots`` writes one
    log per bot.  ``commands``: optional CSV ``t,alpha,f,gamma[,phase]`` merged by time.
    Returns (``track.TrackResult``, list of written paths).
    """
    from . import track

    if um_per_px is not None and not um_per_px > 0:
        raise UsageError(f"--um-per-px must be positive, got {um_per_px}")
    if objective is not None and not objective > 0:
        raise UsageError(f"--objective must be positive, got {objective}")
    if fps is not None and not fps > 0:
        raise UsageError(f"--fps must be positive, got {fps}")
    if bots < 1:
        raise UsageError(f"--bots must be at least 1, got {bots}")
    calib_um_per_px = um_per_px or (1.0 / (track.PX_PER_UM_PER_X * objective) if objective else None)
    if diameter_px is None and calib_um_per_px is not None:
        diameter_px = diameter_um / calib_um_per_px
    cmds = track.read_commands(commands) if commands else None
    frames, src_fps, name = track.open_source(source, fps)
    if not src_fps:
        raise track.TrackError(f"{name}: frame rate unknown: pass --fps")
    cfg = track.TrackerConfig(diameter_px=diameter_px, polarity=polarity, n_bots=bots)
    res = track.track_frames(frames, src_fps, cfg, source=name, max_frames=max_frames)
    how = "given"
    if calib_um_per_px is None:
        calib_um_per_px = diameter_um / res.diameter_px
        how = f"inferred from the bot diameter {res.diameter_px:.1f} px = {diameter_um:g} um"
    calib = track.Calibration(um_per_px=calib_um_per_px)
    found = res.found_fraction()
    _say(f"{name}: {len(res.t)} frames at {src_fps:g} fps; {res.polarity} bots, diameter {res.diameter_px:.1f} px; "
         f"scale {calib_um_per_px:.4f} um/px ({how})", quiet)
    which = range(res.n_bots) if all_robots else [int(robot) - 1]
    written = []
    for b in which:
        if not 0 <= b < res.n_bots:
            raise track.TrackError(f"{name}: --robot {b + 1}: only {res.n_bots} bot(s) tracked (use --bots)")
        log = track.to_runlog(res, b, calib, cmds, source=str(output))
        out = _robot_path(str(output), b + 1, all_robots and res.n_bots > 1)
        runlog.write(out, log)
        written.append(out)
        _say(f"bot {b + 1}: tracked in {100 * found[b]:.1f} % of frames, {len(log)} rows -> {out}", quiet)
    return res, written


# --------------------------------------------------------------------------- render
def run_render(output, frames: int = 120, bots: int = 2, fps: float = 24.0, seed: int = 0,
               width: int = 1936, height: int = 1464, diameter_px: float = 64.0, read_noise: float = 2.0,
               blur_px: float = 1.5, bright: bool = False, log=None, um_per_px: float | None = None,
               truth=None, fourcc: str | None = None, quiet: bool = False) -> np.ndarray:
    """Render a synthetic microscope video; returns the ground truth (T, N, 2) px.

    Without ``log`` the bots roll on random smooth paths; with ``log`` (a run log) one bot
    follows its positions (µm → px by ``um_per_px``, centred in the frame), one frame per
    row.  ``truth``: CSV of ``frame,t,bot,x_px,y_px`` (pixel centres integer, y down).
    """
    from . import render, track

    cfg = render.RenderConfig(width=width, height=height, diameter_px=diameter_px, read_noise=read_noise,
                              blur_sigma_px=blur_px, dark=not bright)
    if frames < 1:
        raise UsageError(f"--frames must be at least 1, got {frames}")
    if log is not None:
        rl = runlog.read(log)
        s = um_per_px or 22.0 / diameter_px
        p = rl.positions_um
        mid = (p.min(0) + p.max(0)) / 2.0
        calib = track.Calibration(um_per_px=s, origin_px=(width / 2.0 - mid[0] / s, height / 2.0 + mid[1] / s))
        traj = calib.to_px(p)[:, None, :]
        t = rl.t - rl.t[0]
        fps = 1.0 / float(np.median(np.diff(rl.t))) if len(rl) > 1 else fps
    else:
        traj = render.random_walk_trajectory(frames, bots, cfg, seed=seed)
        t = np.arange(frames) / fps
    gt = render.render_video(output, traj, fps=fps, cfg=cfg, seed=seed, fourcc=fourcc)
    if truth is not None:
        lines = ["frame,t,bot,x_px,y_px"]
        for k in range(gt.shape[0]):
            for b in range(gt.shape[1]):
                lines.append(f"{k},{float(t[k])!r},{b + 1},{float(gt[k, b, 0])!r},{float(gt[k, b, 1])!r}")
        runlog.atomic_write_text(truth, "\n".join(lines) + "\n")
    _say(f"{output}: {gt.shape[0]} frames {width}x{height} at {fps:g} fps, {gt.shape[1]} bot(s)"
         + (f"; ground truth -> {truth}" if truth else ""), quiet)
    return gt


# --------------------------------------------------------------------------- argparse
def _pos_float(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number: {s!r}")
    return v


def add_commands(subparsers) -> None:
    """Register ``track``, ``import-xlsx``, ``report-fit`` and ``render``."""
    p = subparsers.add_parser(
        "track",
        help="track bots in a microscope video, camera or image folder -> run log",
        description="Detect and follow bright or dark spheres (threshold + connected components in a "
        "region around each bot, sub-pixel centroid, lost state and re-acquisition) and write a run log "
        "(t s, x/y um with y up). Without --commands the command columns are 0 and phase 'run'. "
        "Frames where a bot is lost have no row.",
    )
    p.add_argument("source", help="video file, camera index (0, 1, ...) or folder of images")
    p.add_argument("-o", "--output", required=True, help="run log CSV to write ({robot} is replaced by the bot number)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--um-per-px", type=_pos_float, help="pixel scale, um per px")
    g.add_argument("--objective", type=_pos_float, help="objective magnification; scale 0.28985 x K px/um")
    p.add_argument("--fps", type=_pos_float, help="frame rate (required for image folders; overrides the video's)")
    p.add_argument("--bots", type=int, default=1, help="number of bots to follow (default 1)")
    g2 = p.add_mutually_exclusive_group()
    g2.add_argument("--robot", type=int, default=1, help="which bot to write, 1-based, left to right on the first frame")
    g2.add_argument("--all", dest="all_robots", action="store_true", help="write one log per bot")
    g3 = p.add_mutually_exclusive_group()
    g3.add_argument("--dark", dest="polarity", action="store_const", const="dark", help="bots darker than the background")
    g3.add_argument("--bright", dest="polarity", action="store_const", const="bright", help="bots brighter than the background")
    p.add_argument("--diameter-px", type=_pos_float, help="expected bot diameter in px (default: from the scale, or measured)")
    p.add_argument("--diameter-um", type=_pos_float, default=22.0, help="bot diameter in um, to infer the scale (default 22)")
    p.add_argument("--commands", help="CSV t,alpha,f,gamma[,phase] merged by time (zero-order hold)")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.set_defaults(polarity="auto", func=_handler(lambda a: run_track(
        a.source, a.output, um_per_px=a.um_per_px, objective=a.objective, fps=a.fps, bots=a.bots,
        robot=a.robot, all_robots=a.all_robots, polarity=a.polarity, diameter_px=a.diameter_px,
        diameter_um=a.diameter_um, commands=a.commands, max_frames=a.max_frames)))

    p = subparsers.add_parser(
        "import-xlsx",
        help="import a MagScope/MicroRoboScope tracking workbook -> run log",
        description="Convert one robot of a lab tracking workbook (sheets 'Magnetic Field Actions' and "
        "'Robot N', old or unit-labelled columns) to a run log: time = running sum of 'Times', y flipped "
        "up, pixel scale from --objective/--um-per-px, a 'um2pixel' column or inferred from the 'Vel' "
        "columns (printed). Phase: f = 0 idle, f > 0 learn, 'Stuck?' rows 'stuck'. Rows without a finite "
        "position or time are dropped.",
    )
    p.add_argument("workbook", help=".xlsx file")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", type=int, default=1, help="robot number (sheet 'Robot N'), default 1")
    g.add_argument("--all", dest="all_robots", action="store_true", help="import every robot (one log each)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--objective", type=_pos_float, help="objective magnification; scale 0.28985 x K px/um")
    g.add_argument("--um-per-px", type=_pos_float, help="pixel scale, um per px")
    p.add_argument("--keep-stuck", action="store_true", help="give 'Stuck?' rows their normal phase")
    p.add_argument("-o", "--output", required=True, help="run log CSV ({robot} is replaced by the robot number)")
    p.set_defaults(func=_handler(lambda a: run_import_xlsx(
        a.workbook, a.output, robot=a.robot, all_robots=a.all_robots, objective=a.objective,
        um_per_px=a.um_per_px, keep_stuck=a.keep_stuck)))

    p = subparsers.add_parser(
        "report-fit",
        help="held-out velocity error: learned model vs the paper's parametric model",
        description="Hold out every third 2 s block, fit learn.fit_from_log on the other blocks' idle+learn "
        "rows, and print the median velocity error |v_pred - v_meas| (vector norm, um/s) of the learned "
        "model and of the parametric model (a0, D only) on the held-out commanded rows (and idle rows "
        "separately). By default all three block offsets are run and pooled (every row held out once).",
    )
    p.add_argument("log", help="run log CSV, or an .xlsx workbook (every robot unless --robot)")
    p.add_argument("--robot", type=int, help="for a workbook: only this robot")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--objective", type=_pos_float, help="for a workbook: objective magnification")
    g.add_argument("--um-per-px", type=_pos_float, help="for a workbook: pixel scale, um per px")
    p.add_argument("--folds", default="all", help="'all' (default: the 3 offsets, pooled) or 0, 1, 2")
    p.add_argument("--span", type=int, default=1, help="velocity estimator span (odd, rows; default 1)")
    p.set_defaults(func=_handler(lambda a: run_report_fit(
        a.log, robot=a.robot, folds=a.folds, span=a.span, objective=a.objective, um_per_px=a.um_per_px)))

    p = subparsers.add_parser(
        "render",
        help="render a synthetic microscope video with ground truth",
        description="Blurred disks with shot and read noise, uneven illumination, debris and free particles "
        "at the camera's size (1936x1464 mono by default). Codec FFV1 (lossless) for .avi/.mkv, mp4v for .mp4.",
    )
    p.add_argument("output", help="video file to write (.avi, .mkv, .mp4)")
    p.add_argument("--frames", type=int, default=120, help="number of frames (ignored with --log)")
    p.add_argument("--bots", type=int, default=2, help="number of bots (ignored with --log)")
    p.add_argument("--fps", type=_pos_float, default=24.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=1936)
    p.add_argument("--height", type=int, default=1464)
    p.add_argument("--diameter-px", type=_pos_float, default=64.0, help="bot diameter, px (default 64: 22 um at 10x)")
    p.add_argument("--read-noise", type=float, default=2.0, help="read noise, DN (shot noise is added too)")
    p.add_argument("--blur-px", type=float, default=1.5, help="defocus blur sigma, px")
    p.add_argument("--bright", action="store_true", help="bright bots on a dark background")
    p.add_argument("--log", help="render the positions of this run log instead of random paths")
    p.add_argument("--um-per-px", type=_pos_float, help="scale for --log (default 22 um / diameter)")
    p.add_argument("--truth", help="write ground truth CSV frame,t,bot,x_px,y_px")
    p.add_argument("--fourcc", help="codec FourCC (e.g. MJPG, FFV1)")
    p.set_defaults(func=_handler(lambda a: run_render(
        a.output, frames=a.frames, bots=a.bots, fps=a.fps, seed=a.seed, width=a.width, height=a.height,
        diameter_px=a.diameter_px, read_noise=a.read_noise, blur_px=a.blur_px, bright=a.bright, log=a.log,
        um_per_px=a.um_per_px, truth=a.truth, fourcc=a.fourcc)))


def main(argv=None) -> int:
    """Stand-alone entry (``python -m ubot.vision_cli``) with the same commands."""
    parser = argparse.ArgumentParser(prog="ubot", description="ubot vision commands")
    sub = parser.add_subparsers(dest="command", required=True)
    add_commands(sub)
    args = parser.parse_args(argv)
    args.func(args)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
