"""One command per frame to the firmware, without waiting for its answer.

The loop writes the frame's command and goes on; the firmware's ACK is collected on a
later frame.  A NAK, or a command left unanswered for ``timeout_s`` on the frame clock
(the camera's time, emulated time in the twin), ends the run with ``LinkLost``: the
serial line is gone and only the firmware's watchdog can still turn the coils off.
"""
from __future__ import annotations

from collections import OrderedDict

from ..firmware import protocol as P
from ..firmware.link import TRANSPORT_ERRORS, Link, LinkError


class LinkLost(LinkError):
    """The firmware stopped answering (or refused a command) during a run."""


class Commander:
    def __init__(self, link: Link, timeout_s: float, amplitude: float):
        self.link = link
        self.timeout_s = float(timeout_s)
        self.amplitude = float(amplitude)
        self._pending: OrderedDict[int, tuple] = OrderedDict()  # seq -> (request, frame time)
        self.acked = 0
        self.damaged = 0
        self.last = ("OFF", b"")

    def _send(self, t_s: float, name: str, payload: bytes) -> None:
        seq = self.link.send(name, payload)
        self._pending[seq] = (name, t_s)
        self.last = (name, payload)

    def field(self, t_s: float, alpha_rad: float, gamma_rad: float, f_hz: float) -> None:
        """Eq. 1's field at the run's amplitude; f = 0 turns the coils off (idle)."""
        if f_hz > 0:
            self._send(t_s, "SET_FIELD", P.pack_set_field(alpha_rad, gamma_rad, f_hz, self.amplitude))
        else:
            self._send(t_s, "OFF", b"")

    def repeat(self, t_s: float) -> None:
        """Send the last command again (keeps the watchdog fed while a frame is skipped)."""
        self._send(t_s, *self.last)

    def collect(self) -> None:
        """Count the answers that arrived, raising nothing (at the end of a run: the
        commands still in flight when the coils went off were answered before OFF was)."""
        for seq, reply in self.link.poll():
            if self._pending.pop(seq, None) is not None:
                if reply.ok:
                    self.acked += 1
                elif reply.error in TRANSPORT_ERRORS:
                    self.damaged += 1

    def check(self, t_s: float) -> None:
        """Collect the answers that arrived; raise ``LinkLost`` on a refusal or a timeout."""
        for seq, reply in self.link.poll():
            req = self._pending.get(seq)
            if req is None:
                continue
            if not reply.ok and reply.error in TRANSPORT_ERRORS:
                self.damaged += 1  # a request damaged on the line; the next frame's replaces it
                continue
            if not reply.ok:
                raise LinkLost(f"firmware refused {req[0]} sent at t={req[1]:.3f} s: {reply.error_name} "
                               f"(state {reply.state})")
            self.acked += 1
            # An answer also vouches for the line: older unanswered requests were lost on it.
            while self._pending:
                s, (_n, t_sent) = next(iter(self._pending.items()))
                if t_sent > req[1]:
                    break
                self._pending.popitem(last=False)
        if self._pending:
            name, t_sent = next(iter(self._pending.values()))
            if t_s - t_sent > self.timeout_s:
                raise LinkLost(f"no answer from the firmware for {t_s - t_sent:.2f} s ({name} sent at "
                               f"t={t_sent:.3f} s) on {self.link.port_name}: the serial line is gone")
