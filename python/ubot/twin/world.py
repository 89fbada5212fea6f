"""The twin's world: the emulated firmware, the rig it drives and the microscope.

Time is the emulator's: the chip runs in lockstep (``ubot_emu`` ``lockstep``), and only
``advance_to`` moves it, executing the real firmware up to that instant and feeding the
coil drives it output (every ``stream_every``-th synthesis tick, 2.5 kHz by default)
into ``CoilPlant``.  So the host's own computing takes no emulated time, and a loop's
latency is measured without the emulator's (slower than real time) execution in it.

The host talks to the firmware over the emulator's pty like over a USB serial port;
``link_clock`` and ``link_pump`` make ``ubot.link.Link``'s blocking requests advance the
world while they wait (1 ms of emulated time per step).
"""
from __future__ import annotations

import numpy as np

from ..firmware.emulator import Emulator, EmulatorError
from ..sim.physics import RigParams
from ..vision.calibration import Calibration
from ..vision.render import Microscope, RenderConfig
from .plant import CoilPlant

PUMP_STEP_S = 1e-3


class TwinWorld:
    """Emulator + coil plant + synthetic microscope; ``port`` is the firmware's serial port.

    ``bot_rigs`` (one ``RigParams`` per bot, ``ubot.sim.multi.bot_rig``) and ``starts_um``
    put several bots under the same coils: each has its own plant fed the same drives,
    they touch as hard spheres, the microscope films them all, and ``capture`` returns
    every true position ((N, 2)) instead of one."""

    def __init__(self, rig: RigParams, seed: int = 0, unit_drive: float = 0.8, stream_every: int = 4,
                 render_cfg: RenderConfig | None = None, calibration: Calibration | None = None, bot_rigs=None,
                 starts_um=None):
        self.rig = rig
        self.render_cfg = render_cfg or RenderConfig()
        c = self.render_cfg
        self.calibration = calibration or Calibration.from_objective(10.0, origin_px=(c.width / 2, c.height / 2))
        self.microscope = Microscope(self.render_cfg, seed=seed, calibration=self.calibration)
        self.multi = bot_rigs is not None
        rigs = list(bot_rigs) if self.multi else [rig]
        starts = list(starts_um) if starts_um is not None else [(0.0, 0.0)] * len(rigs)
        if len(starts) != len(rigs):
            raise ValueError(f"TwinWorld: {len(rigs)} bots but {len(starts)} start positions")
        self.plants = [CoilPlant(r, unit_drive=unit_drive, position_um=p, seed=seed + 7919 + k)
                       for k, (r, p) in enumerate(zip(rigs, starts))]
        self.plant = self.plants[0]
        self._radii_um = np.array([r.radius_um for r in rigs])
        self.emu = Emulator.start(speed=0)  # the build's firmware and emulator (find_build_dir)
        try:
            self.freq_hz = self.emu.freq_hz
            self.emu.stream(stream_every)
            self.cycle0 = self.emu.lockstep(True)
        except Exception:
            self.emu.close()
            raise
        self.t_s = 0.0
        self.last_rx_s: float | None = None
        self.resets = 0
        self.dropped = 0
        self.last_on_s: float | None = None  # last sample with a coil driven
        self.coils_off_at_s: float | None = None  # first sample after it with every coil at 0
        self._captured = None  # the bot's true positions (µm) at the last two captures

    @property
    def port(self) -> str:
        return self.emu.port

    def _seconds(self, cycle) -> float:
        return (float(cycle) - self.cycle0) / self.freq_hz

    def advance_to(self, t_s: float) -> None:
        """Run the firmware and the rig up to ``t_s`` (s since the world started)."""
        if t_s <= self.t_s:
            return
        r = self.emu.run_until(self.cycle0 + int(round(t_s * self.freq_hz)))
        s = np.asarray(r["samples"], dtype=float).reshape(-1, 7)
        if len(s):
            t = (s[:, 0] - self.cycle0) / self.freq_hz
            for plant in self.plants:
                plant.advance(t, s[:, 1:])
            on = np.flatnonzero(np.any(s[:, 1:] != 0.0, axis=1))
            if len(on):
                self.last_on_s = float(t[on[-1]])
                self.coils_off_at_s = float(t[on[-1] + 1]) if on[-1] + 1 < len(t) else None
            elif self.last_on_s is not None and self.coils_off_at_s is None:
                self.coils_off_at_s = float(t[0])
        for plant in self.plants:
            plant.drift_and_diffuse(t_s - self.t_s, t_s)
        if self.multi:
            from ..sim.multi import resolve_contacts

            pos = resolve_contacts([p.position_um for p in self.plants], self._radii_um)
            for plant, q in zip(self.plants, pos):
                plant.position_um = [float(q[0]), float(q[1])]
        self.t_s = t_s
        if r.get("last_rx_cycle"):
            self.last_rx_s = self._seconds(r["last_rx_cycle"])
        self.resets = int(r.get("resets", 0))
        self.dropped += int(r.get("dropped", 0))

    @property
    def coils_on(self) -> bool:
        return self.last_on_s is not None and self.coils_off_at_s is None

    def capture(self) -> tuple:
        """A frame of the bot where it is now, and its true position (µm; (N, 2) with several bots)."""
        p = tuple(self.plant.position_um)
        self._captured = ((self._captured or (p, p))[1], p)
        if self.multi:
            every = np.array([q.position_um for q in self.plants])
            return self.microscope.render_um(every), every
        return self.microscope.render_um([p]), p

    def drop_debris_ahead(self, ahead_diameters: float = 1.6, side_diameters: float = 0.35) -> dict:
        """Drop a piece of debris that looks like the bot (its size and contrast) onto its
        path: ``ahead_diameters`` along the way it last moved, ``side_diameters`` to its
        left, so that the bot rolls into it (fault injection).  Returns where (µm, px)."""
        now = tuple(self.plant.position_um)
        prev = self._captured[0] if self._captured else now
        step = np.subtract(now, prev)
        n = float(np.hypot(*step))
        u = step / n if n > 1e-9 else np.array([1.0, 0.0])
        d_um = 2.0 * self.rig.radius_um
        at_um = np.asarray(now) + d_um * (ahead_diameters * u + side_diameters * np.array([-u[1], u[0]]))
        at_px = self.calibration.to_px(at_um)[0]
        self.microscope.drop_debris(at_px)
        return {"t_s": self.t_s, "x_um": float(at_um[0]), "y_um": float(at_um[1]),
                "x_px": float(at_px[0]), "y_px": float(at_px[1])}

    # -- for ubot.link.Link: its timeouts in emulated time, its waits advance the world
    def link_clock(self) -> float:
        return self.t_s

    def link_pump(self) -> None:
        self.advance_to(self.t_s + PUMP_STEP_S)

    def unplug(self) -> None:
        """Cut the serial line between host and firmware (fault injection)."""
        self.emu.unplug()

    def close(self) -> None:
        try:
            self.emu.close()
        except EmulatorError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
