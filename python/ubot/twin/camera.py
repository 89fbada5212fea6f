"""The twin's camera: frames of the simulated rig, on the emulated clock."""
from __future__ import annotations

from ..vision.sources import Frame


class TwinCamera:
    """Each ``next()`` advances the world one frame period (the firmware and the rig run
    in emulated time) and renders the bot; the same ``Frame``s as a rig's camera."""

    def __init__(self, world, fps: float):  # world: ubot.twin.world.TwinWorld
        self.world = world
        self.period_s = 1.0 / fps
        self.name = "twin microscope"
        self._t_next = world.t_s

    def next(self) -> Frame:
        self._t_next = max(self._t_next, self.world.t_s)
        self.world.advance_to(self._t_next)
        self._t_next += self.period_s
        image, truth = self.world.capture()
        return Frame(self.world.t_s, image, truth, t_camera_s=self.world.t_s)  # the emulated clock is its "hardware" clock

    def resync(self) -> None:
        pass

    def close(self) -> None:
        pass
