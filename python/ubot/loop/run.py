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

import dataclasses
import gc
import json
import signal
import time
from datetime import datetime
from enum import Enum
from pathlib import Path

import numpy as np

from .. import nominal
from ..experiment import metrics
from ..firmware.link import Link
from ..io import runlog
from ..io.files import atomic_write_text
from ..sim.physics import make_rig
from ..vision.calibration import Calibration
from ..vision.detect import TrackerConfig
from ..vision.cameras import CameraSettings, open_camera, parse_roi
from ..vision.tracker import Tracker
from . import goals, programs
from .commander import Commander
from .config import DUTY_CEILING, F_LIMIT_HZ, RunConfig, pair, to_json
from .session import EXTRA_COLUMNS, TRUTH_COLUMNS, Session, SessionHooks, SessionSettings, StopRequested, bot_columns

WATCHDOG_GRACE_S = 0.1  # the twin runs this long past the watchdog before judging the coils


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


def _out_dir(cfg: RunConfig) -> Path:
    out = Path(cfg.out_dir or f"runs/{cfg.mode}-{datetime.now():%Y%m%d-%H%M%S}")
    if (out / "run_log.csv").exists():
        raise RunError(f"{out}: holds a run already (run_log.csv); choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    return out


class _Rig:
    """What a run drives: the link, the frame source, the tracker's settings, in the twin
    the world, and the loop's session once it runs.  ``open`` fills them in (a failure
    part way leaves what it opened, for the teardown); ``close`` releases them after the
    coils are off."""

    def __init__(self):
        self.world = self.link = self.source = self.session = None

    def open(self, cfg: RunConfig, report: dict) -> None:
        if cfg.twin:
            from ..twin.camera import TwinCamera
            from ..twin.world import TwinWorld
            from ..vision.render import RenderConfig

            rig = make_rig(cfg.rig, cfg.rig_seed if cfg.rig_seed >= 0 else None)
            if cfg.twin_drift_change_at_s >= 0:
                rig = dataclasses.replace(rig, drift_change_at_s=cfg.twin_drift_change_at_s,
                                          drift_step_um_s=pair(cfg.twin_drift_step_um_s),
                                          drift_ramp_um_s2=pair(cfg.twin_drift_ramp_um_s2))
            scale = Calibration.from_objective(cfg.objective)
            d_px = 2 * rig.radius_um / scale.um_per_px
            rcfg = RenderConfig(diameter_px=d_px)
            self.cal = Calibration(um_per_px=scale.um_per_px, origin_px=(rcfg.width / 2, rcfg.height / 2))
            several = {}
            if cfg.bots > 1:  # the twin's bots: ubot.sim.multi's pair (and more like the second)
                from ..sim.multi import bot_rig, default_pair

                two = default_pair()
                bots = [two[min(k, 1)] for k in range(cfg.bots)]
                x0 = -0.5 * cfg.bot_spacing_um * (cfg.bots - 1)
                several = {"bot_rigs": [bot_rig(rig, b) for b in bots],
                           "starts_um": [(x0 + k * cfg.bot_spacing_um, 0.0) for k in range(cfg.bots)]}
                report["bots"] = [b.__dict__ for b in bots]
            self.world = TwinWorld(rig, seed=cfg.seed, unit_drive=cfg.amplitude, render_cfg=rcfg, calibration=self.cal,
                                   **several)
            cells = cfg.twin_cells or (cfg.obstacles if cfg.obstacles != "detect" else "")
            if cells:  # the cells the planner avoids are on the twin's slide too
                from ..policies import load_obstacles

                cells_um = load_obstacles(cells)
                self.world.microscope.place_cells_um(cells_um)
                report["twin_cells_um"] = cells_um.tolist()
            self.link = Link(self.world.port, timeout_s=0.5, clock=self.world.link_clock, pump=self.world.link_pump)
            self.source = TwinCamera(self.world, cfg.fps)
            self.tracker_cfg = TrackerConfig(diameter_px=d_px, polarity="dark", n_bots=cfg.bots)
            report["rig"] = {k: v for k, v in rig.__dict__.items()}
        else:
            self.cal = (Calibration(um_per_px=cfg.um_per_px) if cfg.um_per_px > 0
                        else Calibration.from_objective(cfg.objective))
            self.link = Link(cfg.port, baud=cfg.baud, timeout_s=0.5)
            self.source = open_camera(cfg.camera, CameraSettings(exposure_us=cfg.camera_exposure_us,
                                                                  gain_db=cfg.camera_gain_db,
                                                                  roi=parse_roi(cfg.camera_roi), fps=cfg.fps))
            report["camera"] = {"name": self.source.name, "fps": self.source.fps,
                                "applied": getattr(self.source, "applied", {})}
            self.tracker_cfg = TrackerConfig(diameter_px=cfg.bot_diameter_um / self.cal.um_per_px, n_bots=cfg.bots)

    def close(self) -> None:
        for part in (self.source, self.world):
            try:
                if part is not None:
                    part.close()
            except Exception:  # noqa: BLE001
                pass


def _total_frames(cfg: RunConfig):
    """Frames a run will take at least (experiment; the returns to the start come on top)."""
    runs = 3 if cfg.twin_ceiling else 2
    return (cfg.idle_steps + cfg.learn_steps + runs * cfg.trials * cfg.run_steps) if cfg.mode == "experiment" else None


def _progress_bar(cfg: RunConfig):
    if not cfg.progress:
        return None
    from tqdm import tqdm

    total = _total_frames(cfg)
    return tqdm(total=total, desc=f"ubot run {cfg.mode}", unit="frame", leave=False, disable=None)  # terminals only


def _drive(cfg: RunConfig, rig: _Rig, view, dash, out: Path, log_path: Path, report: dict, say) -> None:
    """Firmware limits, then the program on the loop, one logged row per frame."""
    report["firmware"] = rig.link.wait_ready(3.0)
    rig.link.set_limits(duty_limit=DUTY_CEILING, watchdog_ms=cfg.watchdog_ms, f_max_hz=F_LIMIT_HZ)
    rig.link.off()
    unplugged = {"done": cfg.twin_unplug_at_s < 0}
    debris = {"done": cfg.twin_debris_at_s < 0}
    bar = _progress_bar(cfg)

    def on_frame(frame):
        if bar is not None:
            bar.update()
        if not debris["done"] and frame.t_s >= cfg.twin_debris_at_s:
            report["twin_debris"] = rig.world.drop_debris_ahead()
            debris["done"] = True
        if not unplugged["done"] and frame.t_s >= cfg.twin_unplug_at_s:
            rig.world.unplug()
            unplugged["done"] = True
            report["twin_unplugged_at_s"] = frame.t_s

    commander = Commander(rig.link, cfg.link_timeout_s, cfg.amplitude)
    columns = EXTRA_COLUMNS + (TRUTH_COLUMNS if cfg.twin else ()) + bot_columns(cfg.bots, cfg.twin)
    goal_cols = goals.goal_columns(cfg.bots) if cfg.mode == "goals" else ()
    with runlog.RunLogAppender(log_path, extra=columns + goal_cols) as log:
        settings = SessionSettings(cfg.gamma_rad, cfg.lost_frames_max,
                                   None if cfg.lost_total_max < 0 else cfg.lost_total_max, nominal.A0_UM,
                                   cfg.bots)
        hooks = SessionHooks(on_frame, view, dash, dash.stop_requested if dash is not None else None)
        session = rig.session = Session(rig.source, Tracker(rig.tracker_cfg), rig.cal, commander, log, settings, hooks)
        session.row_defaults = dict.fromkeys(goal_cols, 0.0)
        for shown in (view, dash):
            if shown is not None:
                shown.cal = rig.cal
        # Everything set up so far lives for the whole run: keep it out of the
        # collector's full passes, which otherwise show as latency spikes.
        gc.collect()
        gc.freeze()
        session.grab()
        try:
            if cfg.mode == "experiment":
                ceiling = None
                if cfg.twin_ceiling:  # the twin knows its rig: the true plant's best command, frame by frame
                    from ..sim.oracle import BestCommand

                    ceiling = BestCommand(rig.world.rig, cfg.gamma_rad, cfg.f_hz)
                report["experiment"] = programs.run_experiment(session, cfg, out, log_path, say=say, ceiling=ceiling)
                report["experiment"].pop("v_des_um_s", None)
            elif cfg.mode == "goals":
                report["goals"] = goals.run_goals(session, cfg, out, log_path, say=say)
            else:
                report["follow"] = programs.run_follow(session, cfg, say=say)
        finally:
            if bar is not None:
                bar.close()


def _results(cfg: RunConfig, log_path: Path, session, link, report: dict) -> None:
    """Latency, link statistics and the run's metrics, read back from the log on disk."""
    if session is not None:
        report["latency"] = session.latency_summary(1e3 / cfg.fps)
        report["lost_frames"] = session.lost_frames
        report["refused_frames"] = int(session.tracker.refused()[0]) if session.tracker.tracks else 0
        report["link"] = {"acked": session.commander.acked, "damaged": session.commander.damaged,
                          **link.stats} if link is not None else {}
    if not log_path.exists():
        return
    try:
        log = runlog.read(log_path)
    except runlog.RunLogError as exc:
        report["log_error"] = str(exc)
        return
    report["rows"] = len(log)
    if cfg.mode == "experiment":
        res = metrics.trial_metrics(log, (*metrics.METHODS, "oracle"))
        if not res["oracle"]:  # no ceiling runs (a rig, or the twin without --twin-ceiling)
            del res["oracle"]
        if res["baseline"] and res["corrected"]:
            report["table"] = metrics.summary_table(res)
        report["trials"] = {m: [{k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in rs]
                            for m, rs in res.items()}
    elif cfg.mode == "goals":
        try:
            goals.goals_figure(log_path, Path(report["out_dir"]) / "goals.png")
            report["figure"] = str(Path(report["out_dir"]) / "goals.png")
        except Exception as exc:  # noqa: BLE001 - the run's results stand without its figure
            report["figure_error"] = f"{type(exc).__name__}: {exc}"
    else:
        report["follow_metrics"] = metrics.follow_metrics(log)


def run(cfg: RunConfig, say=print) -> dict:
    """Run ``cfg``; returns the report (also in ``report.json``). Raises ``RunError`` with
    the report saved when the run failed part way."""
    out = _out_dir(cfg)
    atomic_write_text(out / "config.json", to_json(cfg))
    log_path = out / "run_log.csv"
    report: dict = {"config": json.loads(to_json(cfg)), "out_dir": str(out), "log": str(log_path)}
    rig, error = _Rig(), None
    old_handlers = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}

    def _term(*_a):
        raise Terminated()

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGHUP, _term)
    t_wall0 = time.perf_counter()
    dash = None
    try:
        view = _open_view() if cfg.view else None  # before anything starts: a headless OpenCV refuses
        dash = _open_dashboard(cfg, say)
        rig.open(cfg, report)
        _drive(cfg, rig, view, dash, out, log_path, report, say)
    except (KeyboardInterrupt, Terminated, StopRequested) as exc:
        error = exc
    except Exception as exc:  # every failure still ends with the coils off, below
        error = exc
    finally:
        # A second Ctrl-C (or a SIGTERM) must not cut short turning the coils off.
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        try:
            report["coils_off"] = _coils_off(rig.link, rig.world, cfg,
                                             rig.session.commander if rig.session is not None else None)
        except Exception as exc:  # noqa: BLE001 - report it, and still close the rest
            report["coils_off"] = {"by": None, "teardown_error": f"{type(exc).__name__}: {exc}"}
        rig.close()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        gc.unfreeze()
    if isinstance(error, StopRequested):
        off_at = report["coils_off"].pop("host_off_perf_s", None)
        report["stopped"] = {"by": "user", "via": "dashboard", "coils_off_by": report["coils_off"].get("by"),
                             # the POST to the firmware's acknowledgement of OFF (None: the watchdog did it)
                             "request_to_coils_off_s": off_at - dash.stop_requested_at if off_at else None,
                             "request_to_teardown_done_s": time.perf_counter() - dash.stop_requested_at}
        off_s, asked_s = report["coils_off"].get("off_at_s"), dash.stop_requested_frame_s
        if off_s is not None and asked_s is not None:  # the twin: on its own clock, which load does not stretch
            report["stopped"]["request_to_coils_off_frame_clock_s"] = off_s - asked_s
    if dash is not None:
        dash.finish("stopped" if isinstance(error, StopRequested) else ("failed" if error else "finished"))
        dash.close()
    report.get("coils_off", {}).pop("host_off_perf_s", None)
    report["wall_s"] = time.perf_counter() - t_wall0
    _results(cfg, log_path, rig.session, rig.link, report)
    if error is not None:
        report["error"] = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
    atomic_write_text(out / "report.json", json.dumps(report, indent=2, default=_json_default) + "\n")
    if isinstance(error, StopRequested):
        raise Stopped(report["coils_off"])
    if isinstance(error, (KeyboardInterrupt, Terminated)):
        raise Interrupted(report["coils_off"])
    if error is not None:
        raise RunError(_one_line(error, report)) from error
    return report


def _open_dashboard(cfg: RunConfig, say):
    if not cfg.dashboard:
        return None
    from .dashboard import Dashboard, DashboardError

    try:
        dash = Dashboard(cfg.dashboard, remote=cfg.dashboard_remote, total_frames=_total_frames(cfg), mode=cfg.mode)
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


def format_summary(report: dict) -> str:
    """What ``ubot run`` prints at the end: the log, the table or path error, the latency."""
    lines = [f"log: {report['log']} ({report.get('rows', 0)} rows)"]
    if "table" in report:
        lines.append(metrics.format_table(report))
    if report.get("goals"):
        lines.append(goals.format_goals(report["goals"]))
    if report.get("follow_metrics"):
        m = report["follow_metrics"]
        lines.append(f"path error: rms {m['rms_error_um']:.2f} um, max {m['max_error_um']:.2f} um, "
                     f"final {m['final_error_um']:.2f} um")
    lat = report.get("latency", {})
    if lat.get("frames"):
        lines.append(f"latency capture->sent: p50 {lat['p50_ms']:.2f} ms, p99 {lat['p99_ms']:.2f} ms, "
                     f"max {lat['max_ms']:.2f} ms ({lat['frames']} frames; budget {lat['frame_budget_ms']:.1f} ms, "
                     f"p99 = {100 * lat['p99_share_of_budget']:.0f} %)")
    lines.append(f"report: {report['out_dir']}/report.json")
    return "\n".join(lines)



class CoilsOffBy(str, Enum):
    """How the coils went off at a run's end (the report's ``coils_off.by``; None: unknown,
    or they did not).  A ``str``: the report's JSON holds the value."""

    HOST = "host"  # the host's OFF, acknowledged by the firmware
    WATCHDOG = "watchdog"  # the firmware's command watchdog, after the line went quiet (twin: seen)
    ALREADY_OFF = "already off"  # off before the line went quiet (e.g. idle)


def _coils_off(link, world, cfg: RunConfig, commander=None) -> dict:
    """Turn the coils off; if the link cannot, rely on (and in the twin, check) the watchdog."""
    res = {"by": None}
    if link is not None:
        try:
            link.off()
            res["by"] = CoilsOffBy.HOST
            res["host_off_perf_s"] = time.perf_counter()  # when the firmware acknowledged OFF
            if commander is not None:
                commander.collect()  # the answers OFF's request read past
        except Exception as exc:  # noqa: BLE001 - whatever broke, the watchdog is the fallback
            res["host_error"] = f"{type(exc).__name__}: {exc}"
        finally:
            link.off_on_close = False
            link.close()
    if world is not None:
        try:
            if res["by"] == CoilsOffBy.HOST:
                world.advance_to(world.t_s + 0.01)
            else:  # run the world on until the watchdog must have acted
                last = world.last_rx_s if world.last_rx_s is not None else world.t_s
                world.advance_to(max(world.t_s, last + cfg.watchdog_ms / 1e3 + WATCHDOG_GRACE_S))
        except Exception as exc:  # noqa: BLE001
            res["twin_error"] = f"{type(exc).__name__}: {exc}"
        res["coils_on_at_end"] = world.coils_on
        res["last_byte_s"], res["off_at_s"] = world.last_rx_s, world.coils_off_at_s
        if res["by"] is None and not world.coils_on:
            off, last = world.coils_off_at_s, world.last_rx_s
            if world.last_on_s is None or (off is not None and last is not None and off <= last):
                res["by"] = CoilsOffBy.ALREADY_OFF
            elif off is not None and last is not None:
                res["by"] = CoilsOffBy.WATCHDOG
                res["off_after_last_byte_s"] = off - last
    return res


def _one_line(error: BaseException, report: dict) -> str:
    msg = str(error) or type(error).__name__
    off = report.get("coils_off", {})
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
