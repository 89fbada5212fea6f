"""What ``ubot run`` drives: the lab's rig (a serial port and a camera) or its digital twin.

Both give the loop the same parts (``Rig``): the firmware's link, a frame source, the
image calibration and the tracker's settings.  The twin also films a world it knows, so
it can inject faults on its own clock (``on_frame``), play the true plant's best command
(``ceiling``) and, when the link is gone, run on until the firmware's watchdog must have
turned the coils off and say when it did (``confirm_off``).
"""
from __future__ import annotations

import dataclasses
from enum import Enum
from typing import Protocol

from ..firmware.link import Link
from ..sim.physics import make_rig
from ..vision.calibration import Calibration
from ..vision.cameras import CameraSettings as CameraRequest
from ..vision.cameras import open_camera
from ..vision.detect import TrackerConfig
from .inputs import RunInputs
from .settings import RunConfig

WATCHDOG_GRACE_S = 0.1  # the twin runs this long past the watchdog before judging the coils


class CoilsOffBy(str, Enum):
    """How the coils went off at a run's end (the report's ``coils_off.by``; None: unknown,
    or they did not).  A ``str``: the report's JSON holds the value."""

    HOST = "host"  # the host's OFF, acknowledged by the firmware
    WATCHDOG = "watchdog"  # the firmware's command watchdog, after the line went quiet (twin: seen)
    ALREADY_OFF = "already off"  # off before the line went quiet (e.g. idle)


class Rig(Protocol):
    """The parts a run drives.  ``open`` fills them in and notes what it opened in the
    report (a failure part way leaves what it opened, for the teardown); ``close``
    releases them after the coils are off."""

    link: Link | None
    source: object  # a frame source (``vision.sources``)
    cal: Calibration
    tracker_cfg: TrackerConfig
    has_truth: bool  # frames carry the true positions (the log gets x_true, y_true)

    def open(self, report) -> None: ...

    def on_frame(self, frame, report) -> None: ...

    def ceiling(self):
        """``(t_s, v_des) -> (alpha, f)``: the true plant's best command, or None."""

    def confirm_off(self, coils_off: dict) -> None: ...

    def close(self) -> None: ...


class HardwareRig:
    """The lab's rig: the firmware on a serial port, a camera."""

    has_truth = False

    def __init__(self, cfg: RunConfig):
        self.cfg = cfg
        self.link = self.source = None
        c = cfg.camera
        self.cal = Calibration(um_per_px=c.um_per_px) if c.um_per_px else Calibration.from_objective(c.objective)
        self.tracker_cfg = TrackerConfig(diameter_px=c.bot_diameter_um / self.cal.um_per_px, n_bots=c.bots)

    def open(self, report) -> None:
        c = self.cfg.camera
        self.link = Link(self.cfg.rig.port, baud=self.cfg.rig.baud, timeout_s=0.5)
        request = CameraRequest(exposure_us=c.exposure_us or 0.0, gain_db=-1.0 if c.gain_db is None else c.gain_db,
                                roi=c.roi or (), fps=c.fps)
        self.source = open_camera(c.spec, request)
        report.camera = {"name": self.source.name, "fps": self.source.fps,
                         "applied": getattr(self.source, "applied", {})}

    def on_frame(self, frame, report) -> None:
        pass

    def ceiling(self):
        return None  # a real rig does not know its own plant

    def confirm_off(self, coils_off: dict) -> None:
        pass  # nothing here sees the coils: the firmware's watchdog is the fallback

    def close(self) -> None:
        _close(self.source)


class TwinRig:
    """The digital twin: the firmware binary in simavr, the simulated rig and coils, the
    synthetic microscope; faults injected at their frame times."""

    has_truth = True

    def __init__(self, cfg: RunConfig, inputs: RunInputs):
        self.cfg, self.inputs = cfg, inputs
        self.world = self.link = self.source = None
        t = cfg.twin
        rig = make_rig(t.kind, t.rig_seed)
        if t.drift_change_at_s is not None:
            rig = dataclasses.replace(rig, drift_change_at_s=t.drift_change_at_s, drift_step_um_s=t.drift_step_um_s,
                                      drift_ramp_um_s2=t.drift_ramp_um_s2)
        self.rig = rig
        from ..vision.render import RenderConfig

        scale = Calibration.from_objective(cfg.camera.objective)
        d_px = 2 * rig.radius_um / scale.um_per_px
        self.render_cfg = RenderConfig(diameter_px=d_px)
        self.cal = Calibration(um_per_px=scale.um_per_px,
                               origin_px=(self.render_cfg.width / 2, self.render_cfg.height / 2))
        self.tracker_cfg = TrackerConfig(diameter_px=d_px, polarity="dark", n_bots=cfg.camera.bots)
        self._unplug_at_s, self._debris_at_s = t.unplug_at_s, t.debris_at_s

    def open(self, report) -> None:
        from ..twin.camera import TwinCamera
        from ..twin.world import TwinWorld

        cfg, n = self.cfg, self.cfg.camera.bots
        several = {}
        if n > 1:  # the twin's bots: ubot.sim.multi's pair (and more like the second)
            from ..sim.multi import bot_rig, default_pair

            two = default_pair()
            bots = [two[min(k, 1)] for k in range(n)]
            spacing = cfg.twin.bot_spacing_um
            x0 = -0.5 * spacing * (n - 1)
            several = {"bot_rigs": [bot_rig(self.rig, b) for b in bots],
                       "starts_um": [(x0 + k * spacing, 0.0) for k in range(n)]}
            report.bots = [b.__dict__ for b in bots]
        self.world = TwinWorld(self.rig, seed=cfg.seed, unit_drive=cfg.rig.amplitude, render_cfg=self.render_cfg,
                               calibration=self.cal, **several)
        if self.inputs.cells_um is not None:
            self.world.microscope.place_cells_um(self.inputs.cells_um)
            report.twin_cells_um = self.inputs.cells_um.tolist()
        self.link = Link(self.world.port, timeout_s=0.5, clock=self.world.link_clock, pump=self.world.link_pump)
        self.source = TwinCamera(self.world, cfg.camera.fps)
        report.rig = dict(self.rig.__dict__)

    def on_frame(self, frame, report) -> None:
        if self._debris_at_s is not None and frame.t_s >= self._debris_at_s:
            report.twin_debris = self.world.drop_debris_ahead()
            self._debris_at_s = None
        if self._unplug_at_s is not None and frame.t_s >= self._unplug_at_s:
            self.world.unplug()
            self._unplug_at_s = None
            report.twin_unplugged_at_s = frame.t_s

    def ceiling(self):
        if not self.cfg.twin.ceiling:
            return None
        from ..sim.oracle import BestCommand

        return BestCommand(self.world.rig, self.cfg.rig.gamma_rad, self.cfg.rig.f_hz)

    def confirm_off(self, res: dict) -> None:
        """Run the world on until the coils must be off, and note how they went off."""
        world = self.world
        if world is None:
            return
        try:
            if res["by"] == CoilsOffBy.HOST:
                world.advance_to(world.t_s + 0.01)
            else:  # run the world on until the watchdog must have acted
                last = world.last_rx_s if world.last_rx_s is not None else world.t_s
                world.advance_to(max(world.t_s, last + self.cfg.rig.watchdog_ms / 1e3 + WATCHDOG_GRACE_S))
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

    def close(self) -> None:
        _close(self.source)
        _close(self.world)


def open_rig(cfg: RunConfig, inputs: RunInputs) -> Rig:
    """The twin when ``cfg.twin`` is set, else the lab's rig (not opened yet)."""
    return TwinRig(cfg, inputs) if cfg.twin is not None else HardwareRig(cfg)


def _close(part) -> None:
    try:
        if part is not None:
            part.close()
    except Exception:  # noqa: BLE001 - closing is best effort once the coils are off
        pass
