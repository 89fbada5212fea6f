"""Host-side framing: COBS, CRC, frame encode/decode, value packing."""
import random
import struct

import pytest

from ubot.firmware import protocol as P


def test_crc_check_value():
    assert P.crc16(b"123456789") == 0x29B1


def test_crc_is_the_bitwise_definition():
    """binascii.crc_hqx (C, issue 15) against CRC-16/CCITT-FALSE bit by bit."""
    def bitwise(data, crc=P.CRC16_INIT):
        for b in data:
            crc ^= b << 8
            for _ in range(8):
                crc = ((crc << 1) ^ P.CRC16_POLY) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        return crc

    rng = random.Random(3)
    for n in list(range(0, 60)) + [300, 1000]:
        data = bytes(rng.randrange(256) for _ in range(n))
        assert P.crc16(data) == bitwise(data)


def test_cobs_round_trip():
    rng = random.Random(7)
    for _ in range(500):
        data = bytes(rng.choice([0, rng.randrange(256)]) for _ in range(rng.randrange(300)))
        enc = P.cobs_encode(data)
        assert 0 not in enc
        assert P.cobs_decode(enc) == data


def test_frame_round_trip_and_crc_error():
    wire = P.encode_frame(P.MSG["PING"], 42, b"\x00\x01\x02")
    assert wire.endswith(b"\x00") and wire.count(0) == 1
    frames = P.FrameReader().feed(wire)
    assert P.decode_frame(frames[0]) == (P.MSG["PING"], 42, b"\x00\x01\x02")
    bad = bytearray(frames[0])
    bad[2] ^= 0x01
    with pytest.raises(P.ProtocolError):
        P.decode_frame(bytes(bad))


def test_set_field_packing_units():
    raw = P.pack_set_field(0.5, -0.25, 12.5, 0.75)
    assert struct.unpack("<iiiH", raw) == (500000, -250000, 12500, 24576)
    for bad in [(0, 0, 1, 1.5), (0, 0, 1, -0.1), (200.0, 0, 1, 0.5), (float("nan"), 0, 1, 0.5)]:
        with pytest.raises(ValueError):
            P.pack_set_field(*bad)


def test_parse_nak_and_bodies():
    r = P.parse_reply(P.NAK, bytes([2, P.ERRORS["RANGE"], 0, 1]))
    assert not r.ok and r.error_name == "RANGE" and r.flag("SETTINGS_DEFAULTS")
    body = struct.pack(P.BODIES["VERSION"][0], 1, 0, 0, 1, 1234, 115200)
    r = P.parse_reply(P.ACK, bytes([P.MSG["PING"], 0, 0]) + body)
    assert r.ok and r.body["uptime_ms"] == 1234 and r.body["baud"] == 115200
    with pytest.raises(P.ProtocolError):
        P.parse_reply(P.ACK, bytes([P.MSG["PING"], 0, 0]) + body[:-1])
