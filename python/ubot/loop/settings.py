"""What ``ubot run`` can be told: ``RunConfig`` and its sections, each field with its
default, its one help text and the flat key users write (``loop.config`` reads them).

Nested by what a setting is about: the display, the rig's link and field, the camera and
what it looks for, the twin (``None``: the real rig), the experiment's protocol, how to
steer, the path to follow and the goals.  A setting that can be off is ``None`` when it
is.  Units are in the names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from ..experiment.schedules import ExperimentSettings
from ..firmware.protocol_defs import BAUD, DUTY_ABS_MAX_Q15, Q15_ONE
from ..vision.cameras import parse_roi

MODES = ("experiment", "follow", "goals")
F_LIMIT_HZ = 50.0  # the frequency limit ubot run sets in the firmware (SET_LIMITS f_max)
DUTY_CEILING = DUTY_ABS_MAX_Q15 / Q15_ONE  # the firmware's duty ceiling (0.95): ubot run's duty limit
METHODS = ("corrected", "baseline")
PLANNERS = ("baseline", "corrected", "feedback", "mpc")  # the names of ubot.policies.POLICIES
MAX_BOTS = 8


class _Always:
    """The ``off`` of a setting that cannot be off."""

    def __repr__(self) -> str:
        return "ALWAYS"


ALWAYS = _Always()


def _items(text) -> list:
    """A comma list's items (a list or tuple from a table as it is)."""
    return list(text) if isinstance(text, (list, tuple)) else str(text).split(",")


def pair(text) -> tuple:
    """``"vx,vy"`` (or a two-element list) as two finite floats."""
    parts = _items(text)
    try:
        vals = tuple(float(p) for p in parts)
    except (TypeError, ValueError):
        vals = ()
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"must be two finite numbers vx,vy, got {text!r}")
    return vals


def _floats(text) -> tuple:
    """``"4,12"`` (or a list) as finite floats."""
    parts = _items(text)
    try:
        vals = tuple(float(p) for p in parts)
    except (TypeError, ValueError):
        raise ValueError(f"must be a comma list of numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"must be finite numbers, got {text!r}")
    return vals


def _paths(text) -> tuple:
    """``"a.json,b.json"`` (or a list) as a tuple of non-empty names."""
    return tuple(str(p).strip() for p in _items(text) if str(p).strip())


def _roi(text) -> tuple | None:
    roi = tuple(int(v) for v in text) if isinstance(text, (list, tuple)) else parse_roi(text)
    parse_roi(",".join(map(str, roi)))  # checks a list as it checks the text
    return roi or None


def _setting(default, help: str, key: str = "", off=ALWAYS, parse: Callable | None = None):
    """A section field: its default, its one help text, its flat key (default: the field's
    name), the flat value that means ``None`` (off), and how a flat string becomes it."""
    return field(default=default, metadata={"help": help, "key": key, "off": off, "parse": parse})


# -- sections -------------------------------------------------------------------------

@dataclass(frozen=True)
class DisplaySettings:
    """What the user sees while a run runs."""

    progress: bool = _setting(True, "progress bar on the terminal")
    view: bool = _setting(False, "live window: frame, tracked bot, trajectory, reference (OpenCV with GUI; "
                                 "else --dashboard)")
    dashboard: str | None = _setting(None, "live page in the browser at [HOST:]PORT: frame, path, command, "
                                           "trials, Stop (alone: 127.0.0.1:8765)", off="")
    dashboard_remote: bool = _setting(False, "let --dashboard bind beyond loopback; every request then needs the "
                                             "token it prints")


@dataclass(frozen=True)
class RigSettings:
    """The firmware's link and the field it drives."""

    port: str = _setting("", "the firmware's serial port, e.g. /dev/ttyACM0 (rig)")
    baud: int = _setting(BAUD, "serial baud rate (the firmware's build setting)")
    watchdog_ms: int = _setting(500, "the firmware's command watchdog, ms (coils off without commands)")
    link_timeout_s: float = _setting(0.25, "a command unanswered this long (frame clock, s) ends the run")
    amplitude: float = _setting(0.8, f"field amplitude, fraction of full duty (≤ {DUTY_CEILING:.3g}, the "
                                     "firmware's duty ceiling)")
    gamma_rad: float = _setting(math.pi / 2, "field attitude γ, rad (π/2: rolling field)")
    f_hz: float = _setting(10.0, "field rotation frequency, Hz")


@dataclass(frozen=True)
class CameraSettings:
    """The camera, its image scale, and the bots the tracker looks for in it."""

    spec: str = _setting("", "BACKEND:ID: opencv:0, file:VIDEO, pylon:SERIAL|INDEX, spinnaker:INDEX, "
                             "genicam:CTI_PATH (?Feature=value&... sets camera features; `ubot cameras` lists "
                             "them) (rig)", key="camera")
    exposure_us: float | None = _setting(None, "camera exposure time, µs (0: the camera's own)",
                                         key="camera_exposure_us", off=0.0)
    gain_db: float | None = _setting(None, "camera gain, dB (-1: the camera's own)", key="camera_gain_db", off=-1.0)
    roi: tuple | None = _setting(None, "camera region of interest x,y,width,height, px (empty: full sensor)",
                                 key="camera_roi", off="", parse=_roi)
    um_per_px: float | None = _setting(None, "image scale, µm per px (0: from --objective)", off=0.0)
    # the twin films at 4x too: 1670 x 1263 µm holds the learning sweep
    objective: float = _setting(4.0, "objective magnification; scale 0.28985 px/µm per ×")
    fps: float = _setting(30.0, "loop frame rate, Hz (the twin's camera; a video file's if it has none)")
    bot_diameter_um: float = _setting(24.0, "bot diameter, µm (the tracker's expected size; the twin uses its "
                                            "rig's bot)")
    bots: int = _setting(1, "bots the tracker follows (goals: 2 or more; the twin's second bot is 30 % larger "
                            "with half the step-out frequency)")
    lost_frames_max: int = _setting(15, "frames in a row without the bot (lost, or a jump the tracker refused; "
                                        "coils off) before the run stops")
    lost_total_max: int | None = _setting(None, "frames without the bot in all before the run stops (-1: no limit)",
                                          off=-1)


@dataclass(frozen=True)
class TwinSettings:
    """The digital twin: emulated firmware, simulated rig, synthetic microscope, and the
    faults it can inject."""

    kind: str = _setting("mismatched", "twin: mismatched or nominal rig", key="rig")
    rig_seed: int | None = _setting(None, "twin: a random off-model rig from this seed (-1: --rig)", off=-1)
    bot_spacing_um: float = _setting(100.0, "twin, goals: the bots start this far apart along x, µm")
    unplug_at_s: float | None = _setting(None, "twin: cut the serial line at this frame time, s (fault injection)",
                                         key="twin_unplug_at_s", off=-1.0)
    debris_at_s: float | None = _setting(None, "twin: drop debris of the bot's size and contrast onto its path at "
                                               "this time, s (fault injection)", key="twin_debris_at_s", off=-1.0)
    cells: str = _setting("", "twin: cells drawn on the synthetic slide, a CSV x_um,y_um,radius_um (empty: the "
                              "obstacles file's)", key="twin_cells")
    drift_change_at_s: float | None = _setting(None, "twin: the drift steps at this rig time, s, and ramps after "
                                                     "(-1: constant drift)", key="twin_drift_change_at_s", off=-1.0)
    drift_step_um_s: tuple = _setting((0.0, 0.0), "twin: the drift's step, vx,vy µm/s",
                                      key="twin_drift_step_um_s", parse=pair)
    drift_ramp_um_s2: tuple = _setting((0.0, 0.0), "twin: the drift's ramp after the step, vx,vy µm/s²",
                                       key="twin_drift_ramp_um_s2", parse=pair)
    ceiling: bool = _setting(False, "twin, experiment: each trial also has a run with the true plant's best "
                                    "command (the twin knows its rig and drift): Table I's ceiling",
                             key="twin_ceiling")


_PROTOCOL = ExperimentSettings()


@dataclass(frozen=True)
class ExperimentRunSettings:
    """The experiment mode: the paper's protocol (``ExperimentSettings``, one trial by
    default), learning online after it, and the returns to the start between trials."""

    idle_steps: int = _setting(_PROTOCOL.idle_steps, "experiment: frames with the field off (drift D̂)")
    learn_steps: int = _setting(_PROTOCOL.learn_steps, "experiment: frames of the learning sweep")
    sweeps: int = _setting(_PROTOCOL.sweeps, "experiment: α sweeps over [−π, π) in the learning frames")
    run_steps: int = _setting(_PROTOCOL.run_steps, "experiment: frames of each baseline / corrected run")
    trials: int = _setting(_PROTOCOL.trials, "experiment: baseline and corrected runs each")
    reference: str = _setting(_PROTOCOL.reference, "experiment: reference trajectory (circle, scurve, line)")
    free_f: bool = _setting(_PROTOCOL.free_f, "experiment: learn at 0.5, 0.625, … 1.25 × f_hz (7 levels) and "
                                              "steer with f too (eq. 7 / core's (α, f) solve)")
    online_tau_s: float | None = _setting(None, "experiment: the corrected runs' model keeps learning from every "
                                                "frame after training (--online alone: forgets nothing; --online "
                                                "TAU_S: a drift that changes, forgotten over TAU_S s; structured "
                                                "models only)", off=-1.0)
    return_tolerance_um: float = _setting(2.0, "experiment: back at the start within this, µm")
    return_timeout_s: float = _setting(10.0, "experiment: give up returning to the start after this, s")


@dataclass(frozen=True)
class SteerSettings:
    """How the commands are chosen (experiment's corrected runs, follow)."""

    method: str = _setting("corrected", "follow: corrected (eq. 14) or baseline (eq. 7)")
    planner: str = _setting("", "follow: baseline, corrected, feedback or mpc (ubot.policies; docs/planner.md); "
                                "empty: method and gain")
    feedback_gain_per_s: float = _setting(0.0, "follow: position feedback gain K, 1/s (0: open loop)")
    vary_f: bool = _setting(True, "follow, closed loop: f sets the speed too (0.25-1.5 × f_hz)")
    kappa: float = _setting(0.0, "eq. 14's uncertainty penalty κ on the model's variance (corrected, feedback, "
                                 "mpc; 0: the paper)")


@dataclass(frozen=True)
class FollowSettings:
    """The follow mode's path, model and obstacles."""

    path: str = _setting("circle", "follow: line, circle, figure8, square, or a CSV with t_s,x_um,y_um")
    path_size_um: float = _setting(100.0, "follow: size of a built-in path, µm")
    model: str = _setting("", "follow: model JSON (ubot train); none: eq. 7 with the nominal a0")
    obstacles: str = _setting("", "follow: cells to avoid (mpc): a CSV x_um,y_um,radius_um, camera frame µm; or "
                                  "detect: dark blobs in the frame that are not the bot, found at the start and "
                                  "every 2 s")


@dataclass(frozen=True)
class GoalsSettings:
    """The goals mode: several bots, one field, each to its own goal (docs/multibot.md)."""

    file: str = _setting("", "goals: CSV with columns robot, dx_um, dy_um (from where the bot is when its case "
                             "starts) or x_um, y_um (camera frame); optional case (several cases in a row)",
                         key="goals")
    models: tuple = _setting((), "goals: one model per bot (ubot train), comma-separated in the tracker's order; "
                                 "empty: learn them", parse=_paths)
    learn_f: tuple = _setting((4.0, 12.0), "goals: learning frequencies, Hz, comma-separated (both sides of the "
                                           "step-outs)", parse=_floats)
    tolerance_um: float = _setting(3.0, "goals: a case ends when every bot is this close to its goal, µm",
                                   key="goal_tolerance_um")
    timeout_s: float = _setting(120.0, "goals: a case gives up after this, s", key="goal_timeout_s")


@dataclass(frozen=True)
class RunConfig:
    """Every setting of ``ubot run`` (units in names; docs/run.md)."""

    mode: str = "experiment"
    out_dir: str = ""  # default: runs/<mode>-<date>-<time>
    seed: int = 0  # noise seed (the twin's rig and camera; the GP optimiser)
    display: DisplaySettings = DisplaySettings()
    rig: RigSettings = RigSettings()
    camera: CameraSettings = CameraSettings()
    twin: TwinSettings | None = None  # None: the real rig (--port, --camera)
    experiment: ExperimentRunSettings = ExperimentRunSettings()
    steer: SteerSettings = SteerSettings()
    follow: FollowSettings = FollowSettings()
    goals: GoalsSettings = GoalsSettings()

    def protocol(self) -> ExperimentSettings:
        """The experiment's schedule settings (``experiment.schedules``)."""
        e = self.experiment
        return ExperimentSettings(seed=self.seed, idle_steps=e.idle_steps, learn_steps=e.learn_steps, sweeps=e.sweeps,
                                  run_steps=e.run_steps, trials=e.trials, reference=e.reference, f_hz=self.rig.f_hz,
                                  free_f=e.free_f)

    def follow_method(self) -> str:
        """The follow mode's method: ``steer.method``, but eq. 7 (baseline) without a model."""
        return self.steer.method if self.follow.model else "baseline"

    def planner_name(self) -> str:
        """The follow policy's name: ``planner``, else feedback when a gain is given, else
        ``follow_method``."""
        return self.steer.planner or ("feedback" if self.steer.feedback_gain_per_s > 0 else self.follow_method())


SECTIONS = {"display": DisplaySettings, "rig": RigSettings, "camera": CameraSettings, "twin": TwinSettings,
            "experiment": ExperimentRunSettings, "steer": SteerSettings, "follow": FollowSettings,
            "goals": GoalsSettings}
TOP_HELP = {"mode": "experiment, follow or goals", "out_dir": "output folder (default: runs/MODE-DATE-TIME)",
            "seed": "noise seed (the twin's rig and camera; the GP optimiser)",
            "twin": "digital twin: emulated firmware, simulated rig, synthetic microscope"}
