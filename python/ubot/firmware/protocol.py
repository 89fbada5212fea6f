"""Wire protocol of the ubot coil-driver firmware (host side).

Mirrors ``firmware/src/protocol_defs.h``; ``tests/firmware/test_fw_protocol_defs.py``
parses that header and fails if the tables here diverge from it. See
``docs/protocol.md`` for the frame layout, every message and every error code.

Frame before COBS: ``type u8 | seq u8 | payload | crc16 u16 LE``; CRC-16/CCITT-FALSE
over type, seq and payload; on the wire ``COBS(frame) + b"\\x00"``.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

PROTOCOL_VERSION = 1
FRAME_DELIMITER = 0x00
PAYLOAD_MAX = 48
FRAME_HEADER_BYTES = 2
FRAME_CRC_BYTES = 2
FRAME_MAX = FRAME_HEADER_BYTES + PAYLOAD_MAX + FRAME_CRC_BYTES
FRAME_ENCODED_MAX = FRAME_MAX + FRAME_MAX // 254 + 1
CRC16_INIT = 0xFFFF
CRC16_POLY = 0x1021

# name -> (code, request payload struct layout, bytes)
REQUESTS: Dict[str, Tuple[int, str, int]] = {
    "PING": (0x01, "<", 0),
    "SET_FIELD": (0x02, "<iiiH", 14),
    "OFF": (0x03, "<", 0),
    "STATUS": (0x04, "<", 0),
    "SET_LIMITS": (0x05, "<HHHIB", 11),
    "GET_CONFIG": (0x06, "<", 0),
    "SET_CALIBRATION": (0x07, "<HHHBB", 8),
    "LOAD_DEFAULTS": (0x08, "<B", 1),
    "CLEAR_ERRORS": (0x09, "<", 0),
}
REPLIES: Dict[str, Tuple[int, str, int]] = {
    "ACK": (0x80, "<BBB", 3),
    "NAK": (0x81, "<BBBB", 4),
}
BODIES: Dict[str, Tuple[str, int]] = {
    "EMPTY": ("<", 0),
    "VERSION": ("<BBBBII", 12),
    "TELEMETRY": ("<IIhhhhhhHHHHHHHHiB", 41),
    "CONFIG": ("<HHHIHHHBHHHB", 24),
}
ERRORS: Dict[str, int] = {
    "NONE": 0,
    "CRC": 1,
    "FRAMING": 2,
    "TOO_LONG": 3,
    "TOO_SHORT": 4,
    "UNKNOWN_MSG": 5,
    "BAD_LENGTH": 6,
    "RANGE": 7,
    "EEPROM": 8,
}
STATES: Dict[str, int] = {"OFF": 0, "RUNNING": 1}
FLAGS: Dict[str, int] = {
    "SETTINGS_DEFAULTS": 0,
    "WATCHDOG_TRIPPED": 1,
    "SLEWING": 2,
    "DUTY_LIMITED": 3,
    "HW_WATCHDOG_RESET": 4,
}
RESET_CAUSES: Dict[str, int] = {"POWER_ON": 0, "EXTERNAL": 1, "BROWN_OUT": 2, "WATCHDOG": 3, "UNKNOWN": 4}

ANGLE_MAX_URAD = 100000000
AMPLITUDE_MAX_Q15 = 32768
WATCHDOG_MIN_MS = 20
WATCHDOG_MAX_MS = 10000
SLEW_MIN_Q15_PER_MS = 1
GAIN_MAX_Q15 = 32768

# Which ACK body follows which request.
ACK_BODY = {
    "PING": "VERSION",
    "SET_FIELD": "EMPTY",
    "OFF": "EMPTY",
    "STATUS": "TELEMETRY",
    "SET_LIMITS": "CONFIG",
    "GET_CONFIG": "CONFIG",
    "SET_CALIBRATION": "CONFIG",
    "LOAD_DEFAULTS": "CONFIG",
    "CLEAR_ERRORS": "EMPTY",
}

MSG = {name: v[0] for name, v in REQUESTS.items()}
MSG_NAME = {v[0]: name for name, v in REQUESTS.items()}
ERROR_NAME = {v: k for k, v in ERRORS.items()}
ACK = REPLIES["ACK"][0]
NAK = REPLIES["NAK"][0]
Q15 = 32768


class ProtocolError(Exception):
    """A reply could not be decoded (framing, CRC, length)."""


def crc16(data: bytes, crc: int = CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC16_POLY) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    out = bytearray([0])
    code_at = 0
    code = 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at = len(out)
            out.append(0)
            code = 1
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at = len(out)
                out.append(0)
                code = 1
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        i += 1
        if code == 0:
            raise ProtocolError("zero byte inside COBS data")
        for _ in range(code - 1):
            if i >= n or data[i] == 0:
                raise ProtocolError("truncated COBS block")
            out.append(data[i])
            i += 1
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """Complete wire bytes (COBS + delimiter) for one frame."""
    if len(payload) > PAYLOAD_MAX:
        raise ValueError("payload of %d bytes exceeds %d" % (len(payload), PAYLOAD_MAX))
    raw = bytes([msg_type & 0xFF, seq & 0xFF]) + payload
    raw += struct.pack("<H", crc16(raw))
    return cobs_encode(raw) + b"\x00"


def decode_frame(encoded: bytes) -> Tuple[int, int, bytes]:
    """Decode one frame (without its delimiter) into (type, seq, payload)."""
    raw = cobs_decode(encoded)
    if len(raw) < FRAME_HEADER_BYTES + FRAME_CRC_BYTES:
        raise ProtocolError("frame too short (%d bytes)" % len(raw))
    if len(raw) > FRAME_MAX:
        raise ProtocolError("frame too long (%d bytes)" % len(raw))
    body, crc = raw[:-2], struct.unpack("<H", raw[-2:])[0]
    if crc16(body) != crc:
        raise ProtocolError("CRC mismatch")
    return body[0], body[1], body[2:]


class FrameReader:
    """Splits a byte stream into frames at 0x00 delimiters."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> List[bytes]:
        frames = []
        for b in data:
            if b == 0:
                if self._buf:
                    frames.append(bytes(self._buf))
                self._buf.clear()
            elif len(self._buf) < 4 * FRAME_ENCODED_MAX:
                self._buf.append(b)
        return frames

    def clear(self) -> None:
        self._buf.clear()


# ---------------------------------------------------------------- scalings

def rad_to_urad(angle_rad: float) -> int:
    return int(round(angle_rad * 1e6))


def hz_to_mhz(f_hz: float) -> int:
    return int(round(f_hz * 1000.0))


def fraction_to_q15(x: float, limit: int = Q15) -> int:
    v = int(round(x * Q15))
    if v < 0 or v > limit:
        raise ValueError("value %r outside 0..%g" % (x, limit / Q15))
    return v


def pack_set_field(alpha_rad: float, gamma_rad: float, f_hz: float, amplitude: float) -> bytes:
    for name, v in (("alpha_rad", alpha_rad), ("gamma_rad", gamma_rad), ("f_hz", f_hz), ("amplitude", amplitude)):
        if not math.isfinite(v):
            raise ValueError("%s must be finite" % name)
    a, g = rad_to_urad(alpha_rad), rad_to_urad(gamma_rad)
    if abs(a) > ANGLE_MAX_URAD or abs(g) > ANGLE_MAX_URAD:
        raise ValueError("angles must be within +-%g rad" % (ANGLE_MAX_URAD / 1e6))
    f = hz_to_mhz(f_hz)
    if abs(f) > 2**31 - 1:
        raise ValueError("frequency out of range")
    return struct.pack(REQUESTS["SET_FIELD"][1], a, g, f, fraction_to_q15(amplitude, AMPLITUDE_MAX_Q15))


@dataclass
class Reply:
    ok: bool
    request: int
    state: int
    flags: int
    error: int = 0
    body: Optional[dict] = None

    @property
    def error_name(self) -> str:
        return ERROR_NAME.get(self.error, "E%d" % self.error)

    def flag(self, name: str) -> bool:
        return bool(self.flags & (1 << FLAGS[name]))


_BODY_FIELDS = {
    "EMPTY": [],
    "VERSION": ["fw_major", "fw_minor", "fw_patch", "protocol_version", "uptime_ms", "baud"],
    "TELEMETRY": ["uptime_ms", "phase"] + ["duty%d_q15" % i for i in range(6)] + [
        "err_crc", "err_framing", "err_too_long", "err_rx_overrun", "err_bad_request", "watchdog_trips",
        "amplitude_now_q15", "amplitude_target_q15", "f_mhz", "reset_cause"],
    "CONFIG": ["duty_limit_q15", "watchdog_ms", "slew_q15_per_ms", "f_max_mhz", "gain_x_q15", "gain_y_q15",
               "gain_z_q15", "polarity", "duty_abs_max_q15", "synth_rate_hz", "pwm_top", "settings_source"],
}


def parse_reply(msg_type: int, payload: bytes) -> Reply:
    """Interpret a decoded reply frame."""
    if msg_type == NAK:
        if len(payload) != REPLIES["NAK"][2]:
            raise ProtocolError("NAK of %d bytes" % len(payload))
        req, err, state, flags = struct.unpack(REPLIES["NAK"][1], payload)
        return Reply(False, req, state, flags, err)
    if msg_type != ACK:
        raise ProtocolError("unexpected reply type 0x%02x" % msg_type)
    hdr = REPLIES["ACK"][2]
    if len(payload) < hdr:
        raise ProtocolError("ACK too short")
    req, state, flags = struct.unpack(REPLIES["ACK"][1], payload[:hdr])
    name = MSG_NAME.get(req)
    kind = ACK_BODY.get(name or "", "EMPTY")
    layout, size = BODIES[kind]
    rest = payload[hdr:]
    if len(rest) != size:
        raise ProtocolError("ACK body for %s has %d bytes, expected %d" % (name, len(rest), size))
    values = struct.unpack(layout, rest) if size else ()
    body = dict(zip(_BODY_FIELDS[kind], values))
    if kind == "TELEMETRY":
        body["duties"] = [body["duty%d_q15" % i] / Q15 for i in range(6)]
        body["phase_rad"] = body["phase"] / 2**32 * 2 * math.pi
    return Reply(True, req, state, flags, 0, body)
