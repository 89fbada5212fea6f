"""Settings of ``ubot run``: one validated file (TOML or JSON) plus command-line flags.

Precedence: defaults < config file < flags.  Every key is checked: an unknown key, a
wrong type or a value out of range is one error naming the key and the file.  The
resolved settings are written beside the run's log (``config.json``), so every run says
exactly how it ran.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from ..control.references import HEADING_REFERENCES, PATH_SHAPES, from_csv
from ..experiment.schedules import ExperimentSettings
from ..firmware.ports import PortError, check_port
from ..firmware.protocol_defs import BAUD, DUTY_ABS_MAX_Q15, Q15_ONE
from ..sim.physics import RIG_KINDS
from ..vision.cameras import CameraError, parse_roi, parse_spec
from .dashboard import DashboardError, is_loopback, parse_address

MODES = ("experiment", "follow", "goals")
F_LIMIT_HZ = 50.0  # the frequency limit ubot run sets in the firmware (SET_LIMITS f_max)
DUTY_CEILING = DUTY_ABS_MAX_Q15 / Q15_ONE  # the firmware's duty ceiling (0.95): ubot run's duty limit
METHODS = ("corrected", "baseline")
PLANNERS = ("baseline", "corrected", "feedback", "mpc")  # the names of ubot.policies.POLICIES


class ConfigError(ValueError):
    """A bad setting; the message names the key and where it came from."""


def pair(text: str) -> tuple:
    """``"vx,vy"`` as two finite floats."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"must be two finite numbers vx,vy, got {text!r}")
    return vals


@dataclass
class RunConfig(ExperimentSettings):
    """Every setting of ``ubot run`` (units in names; see docs/run.md); the experiment
    mode's protocol is ``ExperimentSettings``' (one trial by default)."""

    mode: str = "experiment"
    out_dir: str = ""  # default: runs/<mode>-<date>-<time>
    progress: bool = True
    view: bool = False  # live window (needs an OpenCV build with GUI support)
    dashboard: str = ""  # [HOST:]PORT of the live page ("" off; --dashboard alone: 127.0.0.1:8765)
    dashboard_remote: bool = False  # allow binding beyond loopback (requests then need the printed token)
    # -- rig: serial port and camera
    port: str = ""
    baud: int = BAUD
    camera: str = ""  # BACKEND:ID (opencv:0, file:PATH, pylon:SERIAL, spinnaker:0, genicam:CTI); "0" / a path still work
    camera_exposure_us: float = 0.0  # 0: the camera's own
    camera_gain_db: float = -1.0  # < 0: the camera's own
    camera_roi: str = ""  # "x,y,width,height" px; empty: the full sensor
    um_per_px: float = 0.0  # 0: from objective
    objective: float = 4.0  # the twin films at 4x too: 1670 x 1263 um holds the learning sweep
    bot_diameter_um: float = 24.0  # the twin uses its rig's bot
    fps: float = 30.0  # frame rate of the loop (the twin's camera; the rig's is the camera's)
    # -- field and firmware
    amplitude: float = 0.8  # fraction of full duty
    gamma_rad: float = math.pi / 2
    watchdog_ms: int = 500
    link_timeout_s: float = 0.25  # a command unanswered this long (frame clock) is a lost link
    lost_frames_max: int = 15  # consecutive frames without the bot (coils off) before the run stops
    lost_total_max: int = -1  # frames without the bot in all before the run stops (-1: no limit)
    # -- experiment mode: returning to the start between trials
    return_tolerance_um: float = 2.0
    return_timeout_s: float = 10.0
    # -- follow mode
    path: str = "circle"  # a built-in shape or a CSV file with t_s, x_um, y_um
    path_size_um: float = 100.0
    model: str = ""  # trained model (ubot train); empty: eq. 7 with the nominal a0
    method: str = "corrected"
    feedback_gain_per_s: float = 0.0  # 0: open loop (the paper); > 0: closed loop
    vary_f: bool = True  # closed loop: f sets the speed too (within 0.25..1.5 f_hz), to catch up or wait
    planner: str = ""  # a policy of ubot.policies (baseline, corrected, feedback, mpc); empty: from method and gain
    kappa: float = 0.0  # eq. 14's κ on the model's variance ((µm/s)² per (µm/s)²): corrected, feedback, mpc
    online_tau_s: float = -1.0  # experiment: < 0 off; 0 the model keeps learning; > 0 ... forgetting over this time constant
    obstacles: str = ""  # follow: cells to avoid (mpc): a CSV x_um,y_um,radius_um (camera frame, µm), or detect
    # -- digital twin
    twin: bool = False
    rig: str = "mismatched"
    rig_seed: int = -1  # >= 0: a random off-model rig
    twin_unplug_at_s: float = -1.0  # >= 0: cut the serial line then (fault injection)
    twin_debris_at_s: float = -1.0  # >= 0: drop debris that looks like the bot onto its path then
    twin_cells: str = ""  # cells on the twin's slide (CSV x_um,y_um,radius_um); empty: the obstacles file's
    twin_drift_change_at_s: float = -1.0  # >= 0: the twin's drift steps then (rig time) and ramps after
    twin_drift_step_um_s: str = "0,0"  # ... by this (vx,vy)
    twin_drift_ramp_um_s2: str = "0,0"  # ... and then changes at this rate (vx,vy per s)
    twin_ceiling: bool = False  # experiment: each trial also plays the twin's true best command (oracle rows)
    # -- goals mode: several bots, one field, each to its own goal (docs/multibot.md)
    bots: int = 1  # bots the tracker follows (goals: >= 2)
    goals: str = ""  # goals: CSV with robot, dx_um, dy_um (or x_um, y_um) [, case]
    models: str = ""  # goals: one model per bot, comma-separated (empty: learn them in the run)
    learn_f: str = "4,12"  # goals: learning frequencies, Hz, both sides of the step-outs
    goal_tolerance_um: float = 3.0  # goals: a case ends when every bot is this close
    goal_timeout_s: float = 120.0  # goals: a case gives up after this
    bot_spacing_um: float = 100.0  # twin, goals: the bots start this far apart along x


_FIELDS = {f.name: f for f in fields(RunConfig)}

HELP = {
    "seed": "noise seed (the twin's rig and camera; the GP optimiser)",
    "progress": "progress bar on the terminal",
    "view": "live window: frame, tracked bot, trajectory, reference (OpenCV with GUI; else --dashboard)",
    "dashboard": "live page in the browser at [HOST:]PORT: frame, path, command, trials, Stop (alone: 127.0.0.1:8765)",
    "dashboard_remote": "let --dashboard bind beyond loopback; every request then needs the token it prints",
    "port": "the firmware's serial port, e.g. /dev/ttyACM0 (rig)",
    "baud": "serial baud rate (the firmware's build setting)",
    "camera": "BACKEND:ID: opencv:0, file:VIDEO, pylon:SERIAL|INDEX, spinnaker:INDEX, genicam:CTI_PATH "
              "(?Feature=value&... sets camera features; `ubot cameras` lists them) (rig)",
    "camera_exposure_us": "camera exposure time, µs (0: the camera's own)",
    "camera_gain_db": "camera gain, dB (< 0: the camera's own)",
    "camera_roi": "camera region of interest x,y,width,height, px (empty: full sensor)",
    "um_per_px": "image scale, µm per px (0: from --objective)",
    "objective": "objective magnification; scale 0.28985 px/µm per ×",
    "bot_diameter_um": "bot diameter, µm (the tracker's expected size)",
    "fps": "loop frame rate, Hz (the twin's camera; a video file's if it has none)",
    "amplitude": f"field amplitude, fraction of full duty (≤ {DUTY_CEILING:.3g}, the firmware's duty ceiling)",
    "gamma_rad": "field attitude γ, rad (π/2: rolling field)",
    "f_hz": "field rotation frequency, Hz",
    "watchdog_ms": "the firmware's command watchdog, ms (coils off without commands)",
    "link_timeout_s": "a command unanswered this long (frame clock, s) ends the run",
    "lost_frames_max": "frames in a row without the bot (lost, or a jump the tracker refused; coils off) before the run stops",
    "lost_total_max": "frames without the bot in all before the run stops (-1: no limit)",
    "idle_steps": "experiment: frames with the field off (drift D̂)",
    "learn_steps": "experiment: frames of the learning sweep",
    "sweeps": "experiment: α sweeps over [−π, π) in the learning frames",
    "run_steps": "experiment: frames of each baseline / corrected run",
    "trials": "experiment: baseline and corrected runs each",
    "reference": "experiment: reference trajectory (circle, scurve, line)",
    "free_f": "experiment: learn at 0.5, 0.625, … 1.25 × f_hz (7 levels) and steer with f too (eq. 7 / core's (α, f) solve)",
    "return_tolerance_um": "experiment: back at the start within this, µm",
    "return_timeout_s": "experiment: give up returning to the start after this, s",
    "path": "follow: line, circle, figure8, square, or a CSV with t_s,x_um,y_um",
    "path_size_um": "follow: size of a built-in path, µm",
    "model": "follow: model JSON (ubot train); none: eq. 7 with the nominal a0",
    "method": "follow: corrected (eq. 14) or baseline (eq. 7)",
    "feedback_gain_per_s": "follow: position feedback gain K, 1/s (0: open loop)",
    "vary_f": "follow, closed loop: f sets the speed too (0.25-1.5 × f_hz)",
    "planner": "follow: baseline, corrected, feedback or mpc (ubot.policies; docs/planner.md); empty: method and gain",
    "online_tau_s": "experiment: the corrected runs' model keeps learning from every frame after training "
                    "(--online alone: forgets nothing; --online TAU_S: a drift that changes, forgotten over TAU_S s; "
                    "structured models only)",
    "kappa": "eq. 14's uncertainty penalty κ on the model's variance (corrected, feedback, mpc; 0: the paper)",
    "obstacles": "follow: cells to avoid (mpc): a CSV x_um,y_um,radius_um, camera frame µm; or detect: dark blobs "
                 "in the frame that are not the bot, found at the start and every 2 s",
    "twin": "digital twin: emulated firmware, simulated rig, synthetic microscope",
    "twin_drift_change_at_s": "twin: the drift steps at this rig time, s, and ramps after (-1: constant drift)",
    "twin_drift_step_um_s": "twin: the drift's step, vx,vy µm/s",
    "twin_drift_ramp_um_s2": "twin: the drift's ramp after the step, vx,vy µm/s²",
    "twin_ceiling": "twin, experiment: each trial also has a run with the true plant's best command (the twin knows "
                    "its rig and drift): Table I's ceiling",
    "rig": "twin: mismatched or nominal rig",
    "rig_seed": "twin: a random off-model rig from this seed (-1: --rig)",
    "twin_unplug_at_s": "twin: cut the serial line at this frame time, s (fault injection)",
    "bots": "bots the tracker follows (goals: 2 or more; the twin's second bot is 30 % larger with half the "
            "step-out frequency)",
    "goals": "goals: CSV with columns robot, dx_um, dy_um (from where the bot is when its case starts) or "
             "x_um, y_um (camera frame); optional case (several cases in a row)",
    "models": "goals: one model per bot (ubot train), comma-separated in the tracker's order; empty: learn them",
    "learn_f": "goals: learning frequencies, Hz, comma-separated (both sides of the step-outs)",
    "goal_tolerance_um": "goals: a case ends when every bot is this close to its goal, µm",
    "goal_timeout_s": "goals: a case gives up after this, s",
    "bot_spacing_um": "twin, goals: the bots start this far apart along x, µm",
    "twin_debris_at_s": "twin: drop debris of the bot's size and contrast onto its path at this time, s (fault injection)",
    "twin_cells": "twin: cells drawn on the synthetic slide, a CSV x_um,y_um,radius_um (empty: the obstacles file's)",
}


def _coerce(key: str, value, where: str):
    default = getattr(RunConfig, key)
    typ = type(default)
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: '{key}' must be true or false, not {value!r}")
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: '{key}' must be an integer, not {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where}: '{key}' must be a finite number, not {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise ConfigError(f"{where}: '{key}' must be a string, not {value!r}")
    return value


def read_file(path) -> dict:
    """Settings from a ``.toml`` or ``.json`` file (a flat table of keys)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config: {exc.strerror or exc}") from exc
    try:
        if p.suffix == ".json":
            data = json.loads(text)
        else:
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10: the same parser, from PyPI
                import tomli as tomllib

            data = tomllib.loads(text)
    except (ValueError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{p}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the config must be a table of keys")
    return data


def resolve(file_path=None, overrides: dict | None = None) -> RunConfig:
    """Defaults, then the file's keys, then ``overrides`` (flags given); validated."""
    values = {}
    sources = [(str(file_path), read_file(file_path))] if file_path else []
    sources.append(("command line", overrides or {}))
    for where, data in sources:
        for key, value in data.items():
            if key not in _FIELDS:
                raise ConfigError(f"{where}: unknown setting '{key}'")
            values[key] = _coerce(key, value, where)
    cfg = RunConfig(**values)
    validate(cfg)
    return cfg


def validate(cfg: RunConfig, where: str = "config") -> None:
    def bad(key, why):
        raise ConfigError(f"{where}: '{key}' {why} (got {getattr(cfg, key)!r})")

    if cfg.mode not in MODES:
        bad("mode", f"must be one of {', '.join(MODES)}")
    if cfg.rig not in RIG_KINDS:
        bad("rig", f"must be one of {', '.join(RIG_KINDS)}")
    if cfg.method not in METHODS:
        bad("method", f"must be one of {', '.join(METHODS)}")
    if cfg.mode == "experiment" and cfg.reference not in HEADING_REFERENCES:
        bad("reference", f"must be one of {', '.join(HEADING_REFERENCES)}")
    positive = ("fps", "f_hz", "objective", "bot_diameter_um", "link_timeout_s", "return_tolerance_um",
                "path_size_um")
    for key in positive:
        if not getattr(cfg, key) > 0:
            bad(key, "must be > 0")
    if cfg.f_hz * 1.5 > F_LIMIT_HZ:
        bad("f_hz", f"must be <= {F_LIMIT_HZ / 1.5:.1f} Hz (the firmware's {F_LIMIT_HZ:g} Hz limit, with room for vary_f)")
    if not 0 < cfg.amplitude <= DUTY_CEILING:
        bad("amplitude", f"must be in (0, {DUTY_CEILING:.3g}] (the firmware's duty ceiling)")
    if not 100 <= cfg.watchdog_ms <= 10000:
        bad("watchdog_ms", "must be 100..10000")
    if cfg.um_per_px < 0:
        bad("um_per_px", "must be >= 0 (0: from the objective)")
    if cfg.return_timeout_s < 0:
        bad("return_timeout_s", "must be >= 0")
    for key, lo in (("idle_steps", 2), ("learn_steps", 10), ("sweeps", 1), ("run_steps", 2), ("trials", 1),
                    ("lost_frames_max", 1), ("baud", 1)):
        if getattr(cfg, key) < lo:
            bad(key, f"must be >= {lo}")
    if cfg.lost_total_max < -1:
        bad("lost_total_max", "must be >= -1 (-1: no limit)")
    if cfg.feedback_gain_per_s < 0:
        bad("feedback_gain_per_s", "must be >= 0")
    for key in ("twin_drift_step_um_s", "twin_drift_ramp_um_s2"):
        try:
            pair(getattr(cfg, key))
        except ValueError as e:
            bad(key, str(e))
    if not (math.isfinite(cfg.twin_drift_change_at_s) and (cfg.twin_drift_change_at_s >= 0
                                                           or cfg.twin_drift_change_at_s == -1.0)):
        bad("twin_drift_change_at_s", "must be a finite rig time >= 0 s, or -1 (constant drift)")
    if not (math.isfinite(cfg.online_tau_s) and (cfg.online_tau_s >= 0 or cfg.online_tau_s == -1.0)):
        bad("online_tau_s", "must be a finite number of seconds >= 0 (0: no forgetting), or -1 (off)")
    if cfg.online_tau_s >= 0 and cfg.mode != "experiment":
        bad("online_tau_s", "is for the experiment mode (its model is trained in the run)")
    if not (math.isfinite(cfg.kappa) and cfg.kappa >= 0):
        bad("kappa", "must be a finite number >= 0")
    if cfg.kappa and cfg.mode == "follow" and not cfg.model:
        bad("kappa", "weighs a trained model's variance: needs --model")
    if cfg.kappa and cfg.mode == "follow" and (cfg.planner == "baseline" or (not cfg.planner and cfg.method == "baseline")):
        bad("kappa", "eq. 7 (baseline) has no model variance to weigh")
    try:
        parse_roi(cfg.camera_roi)
    except CameraError as e:
        raise ConfigError(f"{where}: 'camera_roi' {e}") from None
    if cfg.camera_exposure_us < 0:
        bad("camera_exposure_us", "must be >= 0 (0: the camera's own)")
    if cfg.dashboard:
        try:
            host, _ = parse_address(cfg.dashboard)
        except DashboardError as e:
            raise ConfigError(f"{where}: 'dashboard' {e}") from None
        if not is_loopback(host) and not cfg.dashboard_remote:
            bad("dashboard", "is beyond loopback: give --dashboard-remote too (requests then need its access token)")
    if not cfg.twin:
        if not cfg.port:
            bad("port", "is needed without --twin (the firmware's serial port)")
        try:  # a file that is not a device is refused now; a missing one when the link opens
            if "://" in cfg.port or Path(cfg.port).exists():
                check_port(cfg.port)
        except PortError as e:
            raise ConfigError(f"{where}: 'port' {e}") from None
        if not cfg.camera:
            bad("camera", "is needed without --twin (BACKEND:ID, e.g. opencv:0 or pylon:0; `ubot cameras` lists them)")
        try:
            parse_spec(cfg.camera)
        except CameraError as e:
            raise ConfigError(f"{where}: {e}") from None
    if cfg.mode == "follow" and cfg.path not in PATH_SHAPES:
        if not Path(cfg.path).is_file():
            bad("path", f"must be one of {', '.join(PATH_SHAPES)} or an existing CSV file")
        try:
            from_csv(cfg.path)  # read it now: a broken reference stops the run before it starts
        except ValueError as e:
            raise ConfigError(f"{where}: 'path' {e}") from None
    if cfg.mode == "follow" and cfg.model and not Path(cfg.model).is_file():
        bad("model", "is not a file")
    if cfg.planner and cfg.planner not in PLANNERS:
        bad("planner", f"must be one of {', '.join(PLANNERS)} (or empty)")
    if cfg.planner == "mpc" and cfg.mode == "follow" and not cfg.model:
        bad("planner", "mpc needs a trained model (--model)")
    if not 1 <= cfg.bots <= 8:
        bad("bots", "must be 1..8")
    if cfg.mode == "goals":
        from .goals import GoalsError, check_goals_config

        try:
            check_goals_config(cfg, where, F_LIMIT_HZ)
        except GoalsError as e:
            raise ConfigError(str(e)) from None
    from ..policies import load_obstacles

    for key in ("obstacles", "twin_cells"):
        value = getattr(cfg, key)
        if not value or (key == "obstacles" and value == "detect"):
            continue
        if not Path(value).is_file():
            bad(key, "must be an existing CSV file with x_um,y_um,radius_um" + (" (or detect)" if key == "obstacles" else ""))
        try:
            load_obstacles(value)
        except ValueError as e:
            raise ConfigError(f"{where}: '{key}' {e}") from None
    if cfg.twin_ceiling and not (cfg.twin and cfg.mode == "experiment"):
        bad("twin_ceiling", "plays the twin's true best command in the experiment: needs --twin and mode experiment")
    if cfg.twin_cells and not cfg.twin:
        bad("twin_cells", "draws cells in the twin's microscope: needs --twin")


def to_json(cfg: RunConfig) -> str:
    return json.dumps(asdict(cfg), indent=2) + "\n"
