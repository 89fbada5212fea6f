"""python/ubot/protocol.py must match firmware/src/protocol_defs.h."""
import re
from pathlib import Path

from ubot.firmware import protocol as P

HEADER = Path(__file__).resolve().parents[2] / "firmware" / "src" / "protocol_defs.h"


def _src():
    return HEADER.read_text()


def _table(name):
    text = _src()
    m = re.search(r"#define %s\(X\)(.*?)(?:\n\s*\n|\n/\*)" % name, text, re.S)
    assert m, name
    return re.findall(r"X\(([^)]*)\)", m.group(1))


def _args(entry):
    return [a.strip() for a in entry.split(",")]


def _define(name):
    m = re.search(r"#define %s\s+([0-9A-Fa-fx]+)L?\b" % name, _src())
    assert m, name
    return int(m.group(1), 0)


def test_requests_match():
    got = {}
    for e in _table("UBOT_REQUEST_TABLE"):
        name, code, layout, size = _args(e)
        got[name] = (int(code, 0), layout.strip('"'), int(size))
    assert got == P.REQUESTS


def test_replies_and_bodies_match():
    got = {}
    for e in _table("UBOT_REPLY_TABLE"):
        name, code, layout, size = _args(e)
        got[name] = (int(code, 0), layout.strip('"'), int(size))
    assert got == P.REPLIES
    bodies = {}
    for e in _table("UBOT_BODY_TABLE"):
        name, layout, size = _args(e)
        bodies[name] = (layout.strip('"'), int(size))
    assert bodies == P.BODIES


def test_layout_sizes_consistent():
    import struct

    for name, (code, layout, size) in P.REQUESTS.items():
        assert struct.calcsize(layout) == size, name
    for name, (layout, size) in P.BODIES.items():
        assert struct.calcsize(layout) == size, name
        assert P.REPLIES["ACK"][2] + size <= P.PAYLOAD_MAX
    for name, (code, layout, size) in P.REPLIES.items():
        assert struct.calcsize(layout) == size, name


def test_codes_match():
    def simple(table):
        return {a[0]: int(a[1], 0) for a in map(_args, _table(table))}

    assert simple("UBOT_ERROR_TABLE") == P.ERRORS
    assert simple("UBOT_STATE_TABLE") == P.STATES
    assert simple("UBOT_FLAG_TABLE") == P.FLAGS
    assert simple("UBOT_RESET_TABLE") == P.RESET_CAUSES


def test_constants_match():
    assert _define("UBOT_PROTOCOL_VERSION") == P.PROTOCOL_VERSION
    assert _define("UBOT_PAYLOAD_MAX") == P.PAYLOAD_MAX
    assert _define("UBOT_CRC16_INIT") == P.CRC16_INIT
    assert _define("UBOT_CRC16_POLY") == P.CRC16_POLY
    assert _define("UBOT_ANGLE_MAX_URAD") == P.ANGLE_MAX_URAD
    assert _define("UBOT_AMPLITUDE_MAX_Q15") == P.AMPLITUDE_MAX_Q15
    assert _define("UBOT_WATCHDOG_MIN_MS") == P.WATCHDOG_MIN_MS
    assert _define("UBOT_WATCHDOG_MAX_MS") == P.WATCHDOG_MAX_MS
    assert _define("UBOT_SLEW_MIN_Q15_PER_MS") == P.SLEW_MIN_Q15_PER_MS
    assert _define("UBOT_GAIN_MAX_Q15") == P.GAIN_MAX_Q15


def test_every_request_has_an_ack_body():
    assert set(P.ACK_BODY) == set(P.REQUESTS)
    assert set(P.ACK_BODY.values()) <= set(P.BODIES)
