"""Wire protocol of the ubot coil-driver firmware (host side).

The tables and constants come from ``protocol_defs`` (generated from the firmware's
``firmware/ubot_fw/src/wire/protocol_defs.h`` by ``firmware/tools/gen_protocol_py.py``;
a test fails if it is stale). This module adds the framing (COBS, CRC, frames) and the
packing of values. See ``docs/protocol.md`` for the frame layout, every message and every
error code.

Frame before COBS: ``type u8 | seq u8 | payload | crc16 u16 LE``; CRC-16/CCITT-FALSE
over type, seq and payload; on the wire ``COBS(frame) + b"\\x00"``.
"""
from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass
from typing import List, Optional, Tuple

from .protocol_defs import (  # noqa: F401  (re-exported: the protocol's names live here)
    ACK_BODY, AMPLITUDE_MAX_Q15, ANGLE_MAX_URAD, BAUD, BODIES, BODY_FIELDS, COIL_COUNT, CRC16_INIT, CRC16_POLY,
    DUTY_ABS_MAX_Q15, ERRORS, F_MAX_ABS_MHZ, FLAGS, FRAME_CRC_BYTES, FRAME_DELIMITER, FRAME_ENCODED_MAX,
    FRAME_HEADER_BYTES, FRAME_MAX, GAIN_MAX_Q15, MHZ_PER_HZ, MS_PER_S, PAYLOAD_MAX, PHASE_BITS, PROTOCOL_VERSION,
    Q15_ONE, REPLIES, REPLY_FIELDS, REQUEST_FIELDS, REQUESTS, RESET_CAUSES, SLEW_MIN_Q15_PER_MS, STATES,
    TRANSPORT_ERRORS, URAD_PER_RAD, WATCHDOG_MAX_MS, WATCHDOG_MIN_MS)

MSG = {name: v[0] for name, v in REQUESTS.items()}
MSG_NAME = {v[0]: name for name, v in REQUESTS.items()}
ERROR_NAME = {v: k for k, v in ERRORS.items()}
ACK = REPLIES["ACK"][0]
NAK = REPLIES["NAK"][0]
Q15 = Q15_ONE
TRANSPORT_ERROR_CODES = frozenset(ERRORS[n] for n in TRANSPORT_ERRORS)


class ProtocolError(Exception):
    """A reply could not be decoded (framing, CRC, length)."""


def crc16(data: bytes, crc: int = CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, the standard library's CRC-CCITT: binascii.crc_hqx)."""
    return binascii.crc_hqx(data, crc)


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
    return int(round(angle_rad * URAD_PER_RAD))


def hz_to_mhz(f_hz: float) -> int:
    return int(round(f_hz * MHZ_PER_HZ))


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
    body = dict(zip(BODY_FIELDS[kind], values))
    if kind == "TELEMETRY":
        body["duties"] = [body["duty%d_q15" % i] / Q15 for i in range(COIL_COUNT)]
        body["phase_rad"] = body["phase"] / 2**PHASE_BITS * 2 * math.pi
    return Reply(True, req, state, flags, 0, body)
