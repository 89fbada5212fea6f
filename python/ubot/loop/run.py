"""``ubot run``: set up rig or twin, run a program on the loop, always end with the coils off.

Output folder (never overwritten): ``config.json`` (the resolved settings, written
first), ``run_log.csv`` (one row per frame, as it happens), ``model.json`` (experiment),
and at the end ``report.json`` with the metrics, the latency distribution and, in the
twin, what the coils did when the run ended.

Teardown, whatever ended the run (its end, an error, Ctrl-C, SIGTERM, SIGHUP): coils off over
the link; if the link is gone, the firmware's command watchdog turns them off, and the
twin runs on until it has (and reports when).  Stop signals are ignored during this
teardown.  A ``kill -9`` skips it: the log loses nothing (every row is flushed), a power
cut at most its last second (fsync period), and the firmware's watchdog still turns the
coils off.
"""
from __future__ import annotations

import gc
import json
import signal
import time
from dataclasses import dataclass, field, fields
from datetime import datetime
from pathlib import Path

import numpy as np

from .. import nominal
from ..experiment import metrics
from ..io import runlog
from ..io.files import atomic_write_text
from ..vision.tracker import Tracker
from . import goals, programs
from .commander import Commander
from .config import DUTY_CEILING, F_LIMIT_HZ, RunConfig, to_dict, to_json
from .inputs import RunInputs
from .rigs import CoilsOffBy, Rig, open_rig
from .session import EXTRA_COLUMNS, TRUTH_COLUMNS, Session, SessionHooks, SessionSettings, StopRequested, bot_columns


class RunError(RuntimeError):
    """A run that could not complete; the message is one line for the user."""


class Terminated(Exception):
    """SIGTERM or SIGHUP: handled like Ctrl-C."""


class Interrupted(KeyboardInterrupt):
    """The run was stopped by Ctrl-C, SIGTERM or SIGHUP; ``coils_off`` says how they went off."""

    def __init__(self, coils_off: dict):
        super().__init__("interrupted")
        self.coils_off = coils_off


class Stopped(Interrupted):
    """The run was stopped from the dashboard (``POST /stop``)."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@dataclass
class RunReport:
    """What a run did (``report.json``; a field left None is not written)."""

    config: dict  # the resolved settings (as config.json)
    out_dir: str
    log: str  # run_log.csv
    # -- what the run opened
    firmware: str | None = None  # the firmware's READY banner
    camera: dict | None = None  # rig: the camera's name, frame rate and the settings it applied
    rig: dict | None = None  # twin: the simulated rig's parameters
    bots: list | None = None  # twin, several bots: each bot's parameters
    twin_cells_um: list | None = None  # twin: the cells on its slide, x_um, y_um, radius_um
    twin_debris: dict | None = None  # twin: the debris dropped (fault injection)
    twin_unplugged_at_s: float | None = None  # twin: when the serial line was cut (fault injection)
    # -- what the program returned (one of them)
    experiment: dict | None = None
    goals: dict | None = None
    follow: dict | None = None
    # -- how it ended
    coils_off: dict = field(default_factory=dict)  # "by" (CoilsOffBy or None) and what the twin saw
    stopped: dict | None = None  # stopped from the dashboard: by whom, and how soon the coils went off
    error: str | None = None
    wall_s: float | None = None
    # -- read back from the session and the log
    latency: dict | None = None  # capture -> sent, ms (Session.latency_summary)
    lost_frames: int | None = None
    refused_frames: int | None = None
    link: dict | None = None  # commands acknowledged, damaged, and the link's counters
    rows: int | None = None
    log_error: str | None = None
    table: dict | None = None  # experiment: Table I (baseline and corrected)
    trials: dict | None = None  # experiment: each trial's metrics per method
    figure: str | None = None  # goals: goals.png
    figure_error: str | None = None
    follow_metrics: dict | None = None  # follow: path error

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, default=_json_default) + "\n"


def _out_dir(cfg: RunConfig) -> Path:
    out = Path(cfg.out_dir or f"runs/{cfg.mode}-{datetime.now():%Y%m%d-%H%M%S}")
    if (out / "run_log.csv").exists():
        raise RunError(f"{out}: holds a run already (run_log.csv); choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _total_frames(cfg: RunConfig):
    """Frames a run will take at least (experiment; the returns to the start come on top)."""
    if cfg.mode != "experiment":
        return None
    e = cfg.experiment
    runs = 3 if cfg.twin is not None and cfg.twin.ceiling else 2
    return e.idle_steps + e.learn_steps + runs * e.trials * e.run_steps


def _progress_bar(cfg: RunConfig):
    if not cfg.display.progress:
        return None
    from tqdm import tqdm

    total = _total_frames(cfg)
    return tqdm(total=total, desc=f"ubot run {cfg.mode}", unit="frame", leave=False, disable=None)  # terminals only


@dataclass
class _Parts:
    """What a run has opened so far (the teardown closes what is there)."""

    rig: Rig | None = None
    session: Session | None = None
    dash: object = None
    view: object = None


def _drive(cfg: RunConfig, inputs: RunInputs, parts: _Parts, out: Path, report: RunReport, say) -> None:
    """Firmware limits, then the program on the loop, one logged row per frame."""
    rig, log_path = parts.rig, Path(report.log)
    report.firmware = rig.link.wait_ready(3.0)
    rig.link.set_limits(duty_limit=DUTY_CEILING, watchdog_ms=cfg.rig.watchdog_ms, f_max_hz=F_LIMIT_HZ)
    rig.link.off()
    bar = _progress_bar(cfg)

    def on_frame(frame):
        if bar is not None:
            bar.update()
        rig.on_frame(frame, report)

    n_bots, dash = cfg.camera.bots, parts.dash
    commander = Commander(rig.link, cfg.rig.link_timeout_s, cfg.rig.amplitude)
    columns = EXTRA_COLUMNS + (TRUTH_COLUMNS if rig.has_truth else ()) + bot_columns(n_bots, rig.has_truth)
    goal_cols = goals.goal_columns(n_bots) if cfg.mode == "goals" else ()
    with runlog.RunLogAppender(log_path, extra=columns + goal_cols) as log:
        settings = SessionSettings(cfg.rig.gamma_rad, cfg.camera.lost_frames_max, cfg.camera.lost_total_max,
                                   nominal.A0_UM, n_bots)
        hooks = SessionHooks(on_frame, parts.view, dash, dash.stop_requested if dash is not None else None)
        session = parts.session = Session(rig.source, Tracker(rig.tracker_cfg), rig.cal, commander, log, settings,
                                          hooks)
        session.row_defaults = dict.fromkeys(goal_cols, 0.0)
        for shown in (parts.view, dash):
            if shown is not None:
                shown.cal = rig.cal
        # Everything set up so far lives for the whole run: keep it out of the
        # collector's full passes, which otherwise show as latency spikes.
        gc.collect()
        gc.freeze()
        session.grab()
        try:
            if cfg.mode == "experiment":
                report.experiment = programs.run_experiment(session, cfg, out, log_path, say=say,
                                                            ceiling=rig.ceiling())
                report.experiment.pop("v_des_um_s", None)
            elif cfg.mode == "goals":
                report.goals = goals.run_goals(session, cfg, inputs, out, log_path, say=say)
            else:
                report.follow = programs.run_follow(session, cfg, inputs, say=say)
        finally:
            if bar is not None:
                bar.close()


def _results(cfg: RunConfig, session, link, report: RunReport) -> None:
    """Latency, link statistics and the run's metrics, read back from the log on disk."""
    if session is not None:
        report.latency = session.latency_summary(1e3 / cfg.camera.fps)
        report.lost_frames = session.lost_frames
        report.refused_frames = int(session.tracker.refused()[0]) if session.tracker.tracks else 0
        report.link = {"acked": session.commander.acked, "damaged": session.commander.damaged,
                       **link.stats} if link is not None else {}
    log_path = Path(report.log)
    if not log_path.exists():
        return
    try:
        log = runlog.read(log_path)
    except runlog.RunLogError as exc:
        report.log_error = str(exc)
        return
    report.rows = len(log)
    if cfg.mode == "experiment":
        res = metrics.trial_metrics(log, (*metrics.METHODS, "oracle"))
        if not res["oracle"]:  # no ceiling runs (a rig, or the twin without --twin-ceiling)
            del res["oracle"]
        if res["baseline"] and res["corrected"]:
            report.table = metrics.summary_table(res)
        report.trials = {m: [{k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in rs]
                         for m, rs in res.items()}
    elif cfg.mode == "goals":
        try:
            goals.goals_figure(log_path, Path(report.out_dir) / "goals.png")
            report.figure = str(Path(report.out_dir) / "goals.png")
        except Exception as exc:  # noqa: BLE001 - the run's results stand without its figure
            report.figure_error = f"{type(exc).__name__}: {exc}"
    else:
        report.follow_metrics = metrics.follow_metrics(log)


def run(cfg: RunConfig, say=print) -> RunReport:
    """Run ``cfg``; returns the report (also in ``report.json``). Raises ``ConfigError``
    before anything starts when a file or the port it names cannot be used, and
    ``RunError`` with the report saved when the run failed part way."""
    inputs = RunInputs.open(cfg)
    out = _out_dir(cfg)
    atomic_write_text(out / "config.json", to_json(cfg))
    report = RunReport(config=to_dict(cfg), out_dir=str(out), log=str(out / "run_log.csv"))
    parts, error = _Parts(), None
    old_handlers = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}

    def _term(*_a):
        raise Terminated()

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGHUP, _term)
    t_wall0 = time.perf_counter()
    try:
        parts.view = _open_view() if cfg.display.view else None  # before anything starts: a headless OpenCV refuses
        parts.dash = _open_dashboard(cfg, say)
        parts.rig = open_rig(cfg, inputs)
        parts.rig.open(report)
        _drive(cfg, inputs, parts, out, report, say)
    except (KeyboardInterrupt, Terminated, StopRequested) as exc:
        error = exc
    except Exception as exc:  # every failure still ends with the coils off, below
        error = exc
    finally:
        # A second Ctrl-C (or a SIGTERM) must not cut short turning the coils off.
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        try:
            report.coils_off = _coils_off(parts)
        except Exception as exc:  # noqa: BLE001 - report it, and still close the rest
            report.coils_off = {"by": None, "teardown_error": f"{type(exc).__name__}: {exc}"}
        if parts.rig is not None:
            parts.rig.close()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        gc.unfreeze()
    dash = parts.dash
    off_at = report.coils_off.pop("host_off_perf_s", None)
    if isinstance(error, StopRequested):
        report.stopped = {"by": "user", "via": "dashboard", "coils_off_by": report.coils_off.get("by"),
                          # the POST to the firmware's acknowledgement of OFF (None: the watchdog did it)
                          "request_to_coils_off_s": off_at - dash.stop_requested_at if off_at else None,
                          "request_to_teardown_done_s": time.perf_counter() - dash.stop_requested_at}
        off_s, asked_s = report.coils_off.get("off_at_s"), dash.stop_requested_frame_s
        if off_s is not None and asked_s is not None:  # the twin: on its own clock, which load does not stretch
            report.stopped["request_to_coils_off_frame_clock_s"] = off_s - asked_s
    if dash is not None:
        dash.finish("stopped" if isinstance(error, StopRequested) else ("failed" if error else "finished"))
        dash.close()
    report.wall_s = time.perf_counter() - t_wall0
    _results(cfg, parts.session, parts.rig.link if parts.rig is not None else None, report)
    if error is not None:
        report.error = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
    atomic_write_text(out / "report.json", report.to_json())
    if isinstance(error, StopRequested):
        raise Stopped(report.coils_off)
    if isinstance(error, (KeyboardInterrupt, Terminated)):
        raise Interrupted(report.coils_off)
    if error is not None:
        raise RunError(_one_line(error, report)) from error
    return report


def _coils_off(parts: _Parts) -> dict:
    """Turn the coils off; if the link cannot, rely on (and in the twin, check) the watchdog."""
    res = {"by": None}
    rig = parts.rig
    link = rig.link if rig is not None else None
    if link is not None:
        try:
            link.off()
            res["by"] = CoilsOffBy.HOST
            res["host_off_perf_s"] = time.perf_counter()  # when the firmware acknowledged OFF
            if parts.session is not None:
                parts.session.commander.collect()  # the answers OFF's request read past
        except Exception as exc:  # noqa: BLE001 - whatever broke, the watchdog is the fallback
            res["host_error"] = f"{type(exc).__name__}: {exc}"
        finally:
            link.off_on_close = False
            link.close()
    if rig is not None:
        rig.confirm_off(res)
    return res


def _open_dashboard(cfg: RunConfig, say):
    if cfg.display.dashboard is None:
        return None
    from .dashboard import Dashboard, DashboardError

    try:
        dash = Dashboard(cfg.display.dashboard, remote=cfg.display.dashboard_remote, total_frames=_total_frames(cfg),
                         mode=cfg.mode)
    except DashboardError as exc:
        raise RunError(str(exc)) from exc
    say(f"dashboard: {dash.url}" + (" (beyond loopback: requests need this token)" if dash.token else ""))
    return dash


def _open_view():
    from .view import LiveView, ViewUnavailable

    try:
        return LiveView()
    except ViewUnavailable as exc:
        raise RunError(str(exc)) from exc


def format_summary(report: RunReport) -> str:
    """What ``ubot run`` prints at the end: the log, the table or path error, the latency."""
    lines = [f"log: {report.log} ({report.rows or 0} rows)"]
    if report.table is not None:
        lines.append(metrics.format_table(report.to_dict()))
    if report.goals:
        lines.append(goals.format_goals(report.goals))
    if report.follow_metrics:
        m = report.follow_metrics
        lines.append(f"path error: rms {m['rms_error_um']:.2f} um, max {m['max_error_um']:.2f} um, "
                     f"final {m['final_error_um']:.2f} um")
    lat = report.latency or {}
    if lat.get("frames"):
        lines.append(f"latency capture->sent: p50 {lat['p50_ms']:.2f} ms, p99 {lat['p99_ms']:.2f} ms, "
                     f"max {lat['max_ms']:.2f} ms ({lat['frames']} frames; budget {lat['frame_budget_ms']:.1f} ms, "
                     f"p99 = {100 * lat['p99_share_of_budget']:.0f} %)")
    lines.append(f"report: {report.out_dir}/report.json")
    return "\n".join(lines)


def _one_line(error: BaseException, report: RunReport) -> str:
    msg = str(error) or type(error).__name__
    off = report.coils_off
    if off.get("coils_on_at_end"):
        msg += "; WARNING: the coils are still on"
    elif off.get("by") == CoilsOffBy.WATCHDOG:
        msg += (f"; coils turned off by the firmware watchdog {1e3 * off['off_after_last_byte_s']:.0f} ms after "
                "the last byte it received")
    elif off.get("by") == CoilsOffBy.HOST:
        msg += "; coils turned off"
    elif off.get("by") == CoilsOffBy.ALREADY_OFF:
        msg += "; the coils were off"
    else:
        msg += "; could not reach the firmware to turn the coils off: its command watchdog does"
    return msg


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    return str(o)
