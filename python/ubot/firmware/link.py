"""Serial link to the ubot coil-driver firmware.

Works on a real port (``/dev/ttyACM0``), the emulator's pty (see
``ubot firmware emulate``) and pyserial URLs (``socket://host:port``,
``rfc2217://...``, ``loop://``). Every request gets exactly one reply; the
link retries on timeouts and on NAKs that say the frame was damaged in
transit (CRC, framing, length), reconnects if the port drops, and turns the
coils off when closed::

    from ubot.firmware.link import Link
    with Link("/dev/ttyACM0") as link:
        link.set_field(alpha_rad=0.5, gamma_rad=0.2, f_hz=5.0, amplitude=0.6)
        print(link.status()["duties"])

All commands are idempotent, so a retry after a lost reply is safe.
"""
from __future__ import annotations

import termios
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import serial

from . import protocol as P
from .ports import check_port

__all__ = ["Link", "LinkError", "LinkTimeout", "NakError"]

# What a vanished port raises: pyserial's termios calls (flush, reset_input_buffer) give
# termios.error, which is neither an OSError nor a SerialException.
PORT_ERRORS = (serial.SerialException, OSError, termios.error)

TRANSPORT_ERRORS = {P.ERRORS[n] for n in ("CRC", "FRAMING", "TOO_SHORT", "TOO_LONG")}


class LinkError(Exception):
    """The device could not be reached or answered unexpectedly."""


class LinkTimeout(LinkError):
    """No valid reply after all retries."""


class NakError(LinkError):
    """The device rejected a request (NAK with an error code)."""

    def __init__(self, request: str, error: int, state: int, flags: int) -> None:
        self.request = request
        self.error = error
        self.error_name = P.ERROR_NAME.get(error, "E%d" % error)
        self.state = state
        self.flags = flags
        super().__init__("%s rejected: %s" % (request, self.error_name))


def _flag_names(flags: int) -> list:
    return [name for name, bit in P.FLAGS.items() if flags & (1 << bit)]


class Link:
    """Client for the firmware protocol (docs/protocol.md).

    ``port``: device path or pyserial URL; or pass an open ``serial_port``.
    ``timeout_s``: time to wait for each reply; ``retries``: extra attempts.
    ``clock``: the time base of ``timeout_s`` (default ``time.monotonic``); ``pump``:
    called while waiting for a reply with nothing to read (the digital twin advances
    the emulated firmware there, and gives its emulated time as ``clock``).
    """

    def __init__(self, port: Optional[str] = None, *, baud: int = 115200, timeout_s: float = 0.5,
                 retries: int = 3, serial_port: Any = None, off_on_close: bool = True,
                 clock: Optional[Callable[[], float]] = None, pump: Optional[Callable[[], None]] = None) -> None:
        if port is None and serial_port is None:
            raise ValueError("give a port name/URL or an open serial_port")
        if timeout_s <= 0:
            raise ValueError("timeout_s must be > 0")
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.port_name = port
        self.baud = int(baud)
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.off_on_close = off_on_close
        self.clock = clock or time.monotonic
        self.pump = pump
        self._seq = 0
        self._reader = P.FrameReader()
        self.stats = {"sent": 0, "retries": 0, "bad_frames": 0, "reconnects": 0, "stray": 0}
        self._ser = serial_port
        if self._ser is None:
            check_port(port)  # a regular file is refused before anything is written to it
            self._open()

    # ------------------------------------------------------------ transport
    def _open(self) -> None:
        name = self.port_name
        if name is None:
            raise LinkError("no port to reopen")
        try:
            if "://" in name:
                self._ser = serial.serial_for_url(name, baudrate=self.baud, timeout=0.02)
            else:
                self._ser = serial.Serial(name, baudrate=self.baud, timeout=0.02)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError("cannot open %s: %s" % (name, exc)) from exc
        self._reader.clear()

    def reconnect(self) -> None:
        """Close and reopen the port (only for links opened by name)."""
        try:
            if self._ser is not None:
                self._ser.close()
        except PORT_ERRORS:
            pass
        self.stats["reconnects"] += 1
        self._open()

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _replies(self, data: bytes):
        """(seq, reply) of each complete frame in ``data`` (and what came before it);
        undecodable frames are counted and skipped."""
        for enc in self._reader.feed(data):
            try:
                mtype, rseq, payload = P.decode_frame(enc)
                yield rseq, P.parse_reply(mtype, payload)
            except P.ProtocolError:
                self.stats["bad_frames"] += 1

    def _read_reply(self, seq: int, deadline: float):
        """Return (kind, reply): kind 'ok' (matching seq), 'damaged' (transport NAK) or None on timeout."""
        while True:
            now = self.clock()
            if now >= deadline:
                return None, None
            n = self._ser.in_waiting if hasattr(self._ser, "in_waiting") else 0
            if n == 0 and self.pump is not None:
                self.pump()
                continue
            data = self._ser.read(n if n > 0 else 1)
            for rseq, reply in self._replies(data):
                if rseq == seq:
                    if not reply.ok and reply.error in TRANSPORT_ERRORS:
                        return "damaged", reply
                    return "ok", reply
                if not reply.ok and reply.error in TRANSPORT_ERRORS:
                    # A damaged request may carry a damaged seq: retry.
                    return "damaged", reply
                self.stats["stray"] += 1

    def request(self, name: str, payload: bytes = b"") -> P.Reply:
        """Send one request and return its reply; raises NakError or LinkTimeout."""
        code = P.MSG[name]
        seq = self._next_seq()
        frame = P.encode_frame(code, seq, payload)
        last = "no reply"
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats["retries"] += 1
            try:
                if self._ser is None:
                    self._open()
                self._ser.reset_input_buffer()
                self._reader.clear()
                # A leading delimiter ends any partial frame left on the line.
                self._ser.write(b"\x00" + frame)
                self._ser.flush()
                self.stats["sent"] += 1
                kind, reply = self._read_reply(seq, self.clock() + self.timeout_s)
            except PORT_ERRORS as exc:
                last = "port error: %s" % exc
                if self.port_name is None:
                    raise LinkError(last) from exc
                try:
                    self.reconnect()
                except LinkError as exc2:
                    last = str(exc2)
                    time.sleep(min(0.2, self.timeout_s))
                continue
            if kind == "ok":
                if not reply.ok:
                    raise NakError(name, reply.error, reply.state, reply.flags)
                return reply
            last = "damaged frame (%s)" % reply.error_name if kind == "damaged" else "timeout"
        raise LinkTimeout("%s: no valid reply after %d attempts (%s)" % (name, self.retries + 1, last))

    # ------------------------------------------------- pipelined (no waiting)
    def send(self, name: str, payload: bytes = b"") -> int:
        """Write one request and return its seq at once; collect the reply with
        ``poll``. For a control loop that must not wait out the round trip."""
        seq = self._next_seq()
        frame = P.encode_frame(P.MSG[name], seq, payload)
        if self._ser is None:
            raise LinkError("link is closed")
        try:
            # pyserial writes straight to the OS; no flush(): its tcdrain would wait for
            # the bytes to leave the UART (~2 ms per frame at 115200 baud) in the loop's
            # latency, and the firmware's ACK says they arrived anyway.
            self._ser.write(b"\x00" + frame)
        except PORT_ERRORS as exc:
            raise LinkError("port error: %s" % exc) from exc
        self.stats["sent"] += 1
        return seq

    def poll(self) -> List[Tuple[int, P.Reply]]:
        """Replies that have arrived, as (seq, reply), without waiting."""
        if self._ser is None:
            raise LinkError("link is closed")
        try:
            n = self._ser.in_waiting
            data = self._ser.read(n) if n > 0 else b""
        except PORT_ERRORS as exc:
            raise LinkError("port error: %s" % exc) from exc
        return list(self._replies(data))

    def wait_ready(self, timeout_s: float = 3.0) -> Dict[str, Any]:
        """Ping until the device answers: opening a Mega's USB port resets it and its
        bootloader needs ~1-2 s before the firmware listens. Returns the PING reply."""
        deadline = self.clock() + timeout_s
        saved = self.retries
        self.retries = 0
        try:
            while True:
                try:
                    return self.ping()
                except LinkTimeout:
                    if self.clock() >= deadline:
                        raise
        finally:
            self.retries = saved

    # ------------------------------------------------------------- commands
    @staticmethod
    def _summary(reply: P.Reply) -> Dict[str, Any]:
        out = dict(reply.body or {})
        out["state"] = next((k for k, v in P.STATES.items() if v == reply.state), str(reply.state))
        out["flags"] = _flag_names(reply.flags)
        return out

    def ping(self) -> Dict[str, Any]:
        """Firmware and protocol version, uptime_ms, baud."""
        return self._summary(self.request("PING"))

    def set_field(self, alpha_rad: float, gamma_rad: float, f_hz: float, amplitude: float) -> Dict[str, Any]:
        """Rotating field of eq. 1: heading alpha_rad, attitude gamma_rad, rotation f_hz
        (negative = reverse; 0 = static field), amplitude 0..1 of full scale."""
        return self._summary(self.request("SET_FIELD", P.pack_set_field(alpha_rad, gamma_rad, f_hz, amplitude)))

    def off(self) -> Dict[str, Any]:
        """Coils off now: amplitude 0, duties 0, bridges disabled."""
        return self._summary(self.request("OFF"))

    def status(self) -> Dict[str, Any]:
        """Telemetry: phase, coil duties (fractions, sign = direction), error counters, uptime."""
        return self._summary(self.request("STATUS"))

    def get_config(self) -> Dict[str, Any]:
        return self._summary(self.request("GET_CONFIG"))

    def set_limits(self, duty_limit: float, watchdog_ms: int = 500, slew_per_s: float = 5.0,
                   f_max_hz: float = 50.0, persist: bool = False) -> Dict[str, Any]:
        """Duty limit (fraction of full PWM, capped by the firmware's ceiling), command
        watchdog timeout, amplitude slew (full scales per second), frequency limit."""
        slew = int(round(slew_per_s * P.Q15 / 1000.0))
        if not (P.SLEW_MIN_Q15_PER_MS <= slew <= 0xFFFF):
            raise ValueError("slew_per_s out of range")
        if not (P.WATCHDOG_MIN_MS <= int(watchdog_ms) <= P.WATCHDOG_MAX_MS):
            raise ValueError("watchdog_ms must be %d..%d" % (P.WATCHDOG_MIN_MS, P.WATCHDOG_MAX_MS))
        f_max = P.hz_to_mhz(f_max_hz)
        if not (0 <= f_max <= 0xFFFFFFFF):
            raise ValueError("f_max_hz out of range")
        payload = struct_pack(P.REQUESTS["SET_LIMITS"][1], P.fraction_to_q15(duty_limit, 0xFFFF),
                              int(watchdog_ms), slew, f_max, 1 if persist else 0)
        return self._summary(self.request("SET_LIMITS", payload))

    def set_calibration(self, gains: Sequence[float] = (1.0, 1.0, 1.0), polarity: int = 0,
                        persist: bool = False) -> Dict[str, Any]:
        """Per-axis gains (0..1, fraction of full duty per unit amplitude) and the coil
        polarity mask (bit i: coil i reversed; both coils of a pair flip together)."""
        if len(gains) != 3:
            raise ValueError("gains needs three values (x, y, z)")
        q = [P.fraction_to_q15(g, P.GAIN_MAX_Q15) for g in gains]
        if not (0 <= int(polarity) <= 0xFF):
            raise ValueError("polarity is a 6-bit mask")
        payload = struct_pack(P.REQUESTS["SET_CALIBRATION"][1], q[0], q[1], q[2], int(polarity), 1 if persist else 0)
        return self._summary(self.request("SET_CALIBRATION", payload))

    def load_defaults(self, persist: bool = False) -> Dict[str, Any]:
        return self._summary(self.request("LOAD_DEFAULTS", bytes([1 if persist else 0])))

    def clear_errors(self) -> Dict[str, Any]:
        return self._summary(self.request("CLEAR_ERRORS"))

    # ------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Turn the coils off (best effort) and close the port."""
        if self._ser is None:
            return
        if self.off_on_close:
            try:
                self.off()
            except (LinkError,) + PORT_ERRORS:
                pass
        try:
            self._ser.close()
        except PORT_ERRORS:
            pass
        finally:
            self._ser = None

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def struct_pack(fmt: str, *values) -> bytes:
    import struct

    try:
        return struct.pack(fmt, *values)
    except struct.error as exc:
        raise ValueError(str(exc)) from exc
