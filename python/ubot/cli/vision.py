"""Commands of the vision side: ``track``, ``import-xlsx``, ``export``, ``report-fit``, ``render``."""
from __future__ import annotations

import os

from .common import UsageError, positive_float, positive_int, say


def cmd_track(a) -> int:
    from ..vision.tracklog import TrackSettings, track_to_logs

    settings = TrackSettings(um_per_px=a.um_per_px, objective=a.objective, fps=a.fps, bots=a.bots,
                             robot=None if a.all_robots else a.robot, polarity=a.polarity, diameter_px=a.diameter_px,
                             diameter_um=a.diameter_um, max_frames=a.max_frames, max_speed_um_s=a.max_speed_um_s)
    track_to_logs(a.source, a.output, settings, commands=a.commands, preview=a.preview, force=a.force, say=say)
    return 0


def cmd_import_xlsx(a) -> int:
    from ..vision.recordings import import_to_logs

    import_to_logs(a.workbook, a.output, robot=None if a.all_robots else a.robot, objective=a.objective,
                   um_per_px=a.um_per_px, keep_stuck=a.keep_stuck, force=a.force, say=say)
    return 0


def cmd_export(a) -> int:
    from ..vision.export import export_log

    export_log(a.log, a.output, objective=a.objective, um_per_px=a.um_per_px, force=a.force, say=say)
    return 0


def cmd_report_fit(a) -> int:
    from ..learn.heldout import FOLDS, format_report, report_fit
    from ..vision.recordings import load_logs

    if a.folds == "all":
        folds = FOLDS
    elif str(a.folds) in ("0", "1", "2"):
        folds = (int(a.folds),)
    else:
        raise UsageError(f"--folds must be 'all', 0, 1 or 2, got {a.folds!r}")
    from tqdm import tqdm

    logs = load_logs(a.log, robot=a.robot, objective=a.objective, um_per_px=a.um_per_px)
    # one fit per robot and fold; a bar on terminals only (disable=None), none with --quiet
    bar = tqdm(total=len(logs) * len(folds), desc="ubot report-fit", unit="fit", leave=False,
               disable=True if a.quiet else None)
    try:
        reports = report_fit(logs, folds=folds, span=a.span, bar=bar, jobs=a.jobs)
    finally:
        bar.close()
    say(format_report(reports, span=a.span))
    return 0


def cmd_render(a) -> int:
    from ..vision.render import RenderConfig, VideoSpec, render_to_file

    cfg = RenderConfig(width=a.width, height=a.height, diameter_px=a.diameter_px, read_noise=a.read_noise,
                       blur_sigma_px=a.blur_px, dark=not a.bright)
    render_to_file(a.output, cfg, VideoSpec(a.frames, a.bots, a.fps, a.seed, a.fourcc), log=a.log,
                   um_per_px=a.um_per_px, truth=a.truth, force=a.force, say=say)
    return 0


def cmd_cameras(a) -> int:
    from ..vision.cameras import list_cameras

    found = 0
    for backend, spec, text in list_cameras():
        if spec is None:
            if a.all:
                say(f"{backend:10s} -  {text}")
            continue
        found += 1
        say(f"{backend:10s} {spec:24s} {text}")
    if not found:
        say("no camera found" + ("" if a.all else " (--all says why for each backend)"))
    return 0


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
    p.add_argument("--force", action="store_true", help="replace output files that exist")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--um-per-px", type=positive_float, help="pixel scale, um per px")
    g.add_argument("--objective", type=positive_float, help="objective magnification; scale 0.28985 x K px/um")
    p.add_argument("--fps", type=positive_float, help="frame rate (required for image folders; overrides the video's)")
    p.add_argument("--bots", type=int, default=1, help="number of bots to follow (default 1)")
    g2 = p.add_mutually_exclusive_group()
    g2.add_argument("--robot", type=int, default=1, help="which bot to write, 1-based, left to right on the first frame")
    g2.add_argument("--all", dest="all_robots", action="store_true", help="write one log per bot")
    g3 = p.add_mutually_exclusive_group()
    g3.add_argument("--dark", dest="polarity", action="store_const", const="dark", help="bots darker than the background")
    g3.add_argument("--bright", dest="polarity", action="store_const", const="bright", help="bots brighter than the background")
    p.add_argument("--diameter-px", type=positive_float, help="expected bot diameter in px (default: from the scale, or measured)")
    p.add_argument("--diameter-um", type=positive_float, default=22.0, help="bot diameter in um, to infer the scale (default 22)")
    p.add_argument("--commands", help="CSV t,alpha,f,gamma[,phase] merged by time (zero-order hold)")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--max-speed-um-s", type=positive_float, default=160.0,
                   help="the fastest a bot can roll, um/s: a track never steps farther than this x dt + D/4 "
                        "(default 160: a0 16 um per turn at 10 Hz)")
    p.add_argument("--preview", metavar="OUT.mp4", help="also write the video with tracks, ids and lost markers drawn")
    p.set_defaults(polarity="auto", func=cmd_track)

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
    g.add_argument("--objective", type=positive_float, help="objective magnification; scale 0.28985 x K px/um")
    g.add_argument("--um-per-px", type=positive_float, help="pixel scale, um per px")
    p.add_argument("--keep-stuck", action="store_true", help="give 'Stuck?' rows their normal phase")
    p.add_argument("-o", "--output", required=True, help="run log CSV ({robot} is replaced by the robot number)")
    p.add_argument("--force", action="store_true", help="replace output files that exist")
    p.set_defaults(func=cmd_import_xlsx)

    p = subparsers.add_parser(
        "export",
        help="write a run log as the lab's workbook (.xlsx, what import-xlsx reads) or as Parquet",
        description="A run log to a MagScope/MicroRoboScope workbook (sheets 'Magnetic Field Actions' and "
        "'Robot 1', image pixels with y down at the given scale, the 15-frame 'Vel' columns) or to Parquet "
        "(every column, units in the file's metadata).",
    )
    p.add_argument("log", help="run log CSV")
    p.add_argument("-o", "--output", required=True, help="OUT.xlsx or OUT.parquet")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--objective", type=positive_float, help="for a workbook: objective magnification")
    g.add_argument("--um-per-px", type=positive_float, help="for a workbook: pixel scale, um per px")
    p.add_argument("--force", action="store_true", help="replace the output file if it exists")
    p.set_defaults(func=cmd_export)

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
    g.add_argument("--objective", type=positive_float, help="for a workbook: objective magnification")
    g.add_argument("--um-per-px", type=positive_float, help="for a workbook: pixel scale, um per px")
    p.add_argument("--folds", default="all", help="'all' (default: the 3 offsets, pooled) or 0, 1, 2")
    p.add_argument("--span", type=int, default=1, help="velocity estimator span (odd, rows; default 1)")
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1,
                   help="fits side by side, one process each (default: the machine's %(default)s cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_report_fit)

    p = subparsers.add_parser(
        "render",
        help="render a synthetic microscope video with ground truth",
        description="Blurred disks with shot and read noise, uneven illumination, debris and free particles "
        "at the camera's size (1936x1464 mono by default). Codec FFV1 (lossless) for .avi/.mkv, mp4v for .mp4.",
    )
    p.add_argument("output", help="video file to write (.avi, .mkv, .mp4)")
    p.add_argument("--force", action="store_true", help="replace output files that exist")
    p.add_argument("--frames", type=int, default=120, help="number of frames (ignored with --log)")
    p.add_argument("--bots", type=int, default=2, help="number of bots (ignored with --log)")
    p.add_argument("--fps", type=positive_float, default=24.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=1936)
    p.add_argument("--height", type=int, default=1464)
    p.add_argument("--diameter-px", type=positive_float, default=64.0, help="bot diameter, px (default 64: 22 um at 10x)")
    p.add_argument("--read-noise", type=float, default=2.0, help="read noise, DN (shot noise is added too)")
    p.add_argument("--blur-px", type=float, default=1.5, help="defocus blur sigma, px")
    p.add_argument("--bright", action="store_true", help="bright bots on a dark background")
    p.add_argument("--log", help="render the positions of this run log instead of random paths")
    p.add_argument("--um-per-px", type=positive_float, help="scale for --log (default 22 um / diameter)")
    p.add_argument("--truth", help="write ground truth CSV frame,t,bot,x_px,y_px")
    p.add_argument("--fourcc", help="codec FourCC (e.g. MJPG, FFV1)")
    p.set_defaults(func=cmd_render)

    p = subparsers.add_parser(
        "cameras", help="list the cameras each backend finds (for ubot run --camera BACKEND:ID)",
        description="Backends: opencv (V4L2/UVC devices), pylon (Basler, pypylon; PYLON_CAMEMU=1 adds an emulated "
        "camera), spinnaker (FLIR, PySpin), genicam (harvesters + a GenTL .cti), file (a recording), and any "
        "registered under the entry-point group ubot.cameras.")
    p.add_argument("--all", action="store_true", help="also the backends that cannot look, and why")
    p.set_defaults(func=cmd_cameras)
