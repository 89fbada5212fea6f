"""Integration tests: the real firmware ELF on the simavr emulator, driven
through the pty with ubot.link, coil outputs read from the emulated registers.

Timing assertions use emulated CPU cycles, never wall time.
"""
import math
import random
import time

import numpy as np
import pytest

from ubot.firmware import protocol as P
from ubot.firmware.emulator import Emulator
from ubot.firmware.link import Link, NakError

RATE_HZ = 10000          # UBOT_SYNTH_RATE_HZ
PERIOD = 1024            # PWM counts
DEFAULT_LIMIT = 26214 / 32768.0


def eq1(alpha, gamma, theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([
        math.cos(gamma) * math.cos(alpha) * c + math.sin(alpha) * s,
        -math.cos(gamma) * math.sin(alpha) * c + math.cos(alpha) * s,
        math.sin(gamma) * c,
    ])


def wait_amplitude(link, timeout_s=30.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        st = link.status()
        if st["amplitude_now_q15"] == st["amplitude_target_q15"]:
            return st
        time.sleep(0.02)
    raise AssertionError("amplitude did not settle")


def wait_coils_off(emu, timeout_s=90.0):
    """The first `coils` reading with every bridge disabled (wall time only bounds a stuck emulator)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        c = emu.coils()
        if not any(k["en_r"] or k["en_l"] for k in c["coils"]):
            return c
        time.sleep(0.01)
    raise AssertionError("coils still on")


def test_ping_version_and_boot_off(link, emu):
    v = link.ping()
    assert v["protocol_version"] == P.PROTOCOL_VERSION
    assert v["baud"] == P.BAUD
    assert v["state"] == "OFF"
    c = emu.coils()
    assert all(not k["en_r"] and not k["en_l"] and k["drive"] == 0 for k in c["coils"])
    cfg = link.get_config()
    assert cfg["synth_rate_hz"] == RATE_HZ and cfg["pwm_top"] == PERIOD - 1


@pytest.mark.parametrize("alpha,gamma,f_hz,amp", [(0.6, 0.3, 5.0, 0.6), (-2.1, 1.1, -10.0, 0.4)])
def test_duties_follow_eq1_over_full_rotation(link, emu, alpha, gamma, f_hz, amp):
    link.set_limits(duty_limit=0.95, watchdog_ms=5000, slew_per_s=1000.0, f_max_hz=50.0)
    link.set_field(alpha, gamma, f_hz, amp)
    wait_amplitude(link)
    ticks_per_turn = int(round(RATE_HZ / abs(f_hz)))
    samples = np.array(emu.trace(ticks_per_turn + 10, 1))
    link.ping()
    assert samples.shape == (ticks_per_turn + 10, 7)
    drive = samples[:, 1:]
    # both coils of a pair carry the same signed drive (wiring not opposed)
    assert np.array_equal(drive[:, 0], drive[:, 1])
    assert np.array_equal(drive[:, 2], drive[:, 3])
    assert np.array_equal(drive[:, 4], drive[:, 5])
    axes = drive[:, ::2]
    # consecutive ISR exits are consecutive ticks: theta_k = theta0 + w k
    k = np.arange(len(samples))
    w = 2 * math.pi * f_hz / RATE_HZ
    # (exit times jitter by a few cycles when another interrupt or a masked
    # section delays the tick, but no tick is ever lost)
    assert np.all(np.abs(np.diff(samples[:, 0]) - 16000000 // RATE_HZ) < 400)
    # and the tick rate is exact (crystal-exact frequency): 1600 cycles per tick on average
    mean_period = (samples[-1, 0] - samples[0, 0]) / (len(samples) - 1)
    assert abs(mean_period / (16000000 / RATE_HZ) - 1) < 1e-3

    def model(theta0):
        b = eq1(alpha, gamma, theta0 + w * k).T * amp * (32767 / 32768)
        # inverted fast PWM outputs |counts| - 1 (see docs/firmware.md)
        return np.sign(b) * np.maximum(np.abs(b) - 1.0 / PERIOD, 0.0)

    grid = np.linspace(0, 2 * math.pi, 1440, endpoint=False)
    errs = [np.sum((model(t) - axes) ** 2) for t in grid]
    t0 = grid[int(np.argmin(errs))]
    fine = np.linspace(t0 - 0.01, t0 + 0.01, 201)
    t0 = fine[int(np.argmin([np.sum((model(t) - axes) ** 2) for t in fine]))]
    worst = float(np.max(np.abs(model(t0) - axes)))
    tol = amp * math.pi / 1024 + 3.0 / PERIOD   # table phase step + rounding
    assert worst <= tol, (worst, tol)
    # the rotation really turns: each axis crosses zero
    for a in range(3):
        if np.max(np.abs(axes[:, a])) > 0.05:
            assert np.any(axes[:, a] > 0) and np.any(axes[:, a] < 0)


def test_command_watchdog_turns_coils_off(link, emu):
    link.set_limits(duty_limit=0.8, watchdog_ms=500, slew_per_s=1000.0)
    link.set_field(0.3, 0.2, 2.0, 0.5)
    c0 = emu.cycle()
    assert any(k["en_r"] for k in emu.coils()["coils"])
    c = wait_coils_off(emu)
    off_s = (c["cycle"] - c0) / emu.freq_hz
    assert 0.40 <= off_s <= 0.65, off_s
    assert all(k["drive"] == 0 for k in c["coils"])
    st = link.status()
    assert st["state"] == "OFF" and "WATCHDOG_TRIPPED" in st["flags"]
    assert st["watchdog_trips"] == 1
    assert st["duties"] == [0.0] * 6


def test_off_command_and_no_duty_above_limit(link, emu):
    link.set_limits(duty_limit=0.5, watchdog_ms=2000, slew_per_s=1000.0)
    link.set_calibration(gains=(1.0, 1.0, 1.0))
    emu.reset_stats()
    link.set_field(0.0, 0.7, 20.0, 1.0)   # asks for more than the limit
    st = wait_amplitude(link)
    assert "DUTY_LIMITED" in st["flags"]
    time.sleep(0.15)
    s = emu.stats()
    assert s["max_channel_duty"] <= 0.5 + 1e-9
    assert s["max_channel_duty"] >= 0.45
    link.off()
    c = emu.coils()
    assert all(not k["en_r"] and k["drive"] == 0 for k in c["coils"])


def _storm(emu, n_bytes, seed):
    """Write n_bytes of seeded random bytes to the pty, wait until the emulated
    UART has taken all of them (emulated time, however slow the host is)."""
    import serial

    rng = random.Random(seed)
    data = bytes(rng.randrange(256) for _ in range(n_bytes))
    before = emu.stats()["rx_bytes"]
    with serial.Serial(emu.port, P.BAUD, timeout=0.05) as s:
        for i in range(0, len(data), 256):
            s.write(data[i:i + 256])
            s.read(4096)   # keep the reply stream drained
        t_end = time.monotonic() + 120.0
        while emu.stats()["rx_bytes"] - before < n_bytes:
            assert time.monotonic() < t_end, "emulated UART stopped taking bytes"
            s.read(4096)
        s.read(4096)


def test_byte_storm_with_coils_off_never_moves_them(link, emu):
    emu.reset_stats()
    _storm(emu, 3000, seed=11)
    v = link.ping()
    assert v["state"] == "OFF"
    s = emu.stats()
    assert s["max_channel_duty"] == 0.0
    st = link.status()
    assert st["err_crc"] + st["err_framing"] + st["err_too_long"] + st["err_bad_request"] > 0


def test_byte_storm_while_running_stays_under_limit(link, emu):
    link.set_limits(duty_limit=DEFAULT_LIMIT, watchdog_ms=500, slew_per_s=1000.0)
    emu.reset_stats()
    link.set_field(1.0, 0.4, 10.0, 1.0)
    c_start = emu.cycle()
    _storm(emu, 4000, seed=12)
    # no valid frame for > 500 ms of emulated time: the command watchdog must trip
    t_end = time.monotonic() + 90
    while emu.cycle() - c_start < 0.6 * emu.freq_hz:
        assert time.monotonic() < t_end
        time.sleep(0.01)
    v = link.ping()
    assert v["uptime_ms"] > 500
    s = emu.stats()
    assert 0.3 < s["max_channel_duty"] <= DEFAULT_LIMIT + 1e-9
    assert link.status()["state"] == "OFF"   # the storm starved the watchdog


def test_nak_codes_through_the_link(link, emu):
    with pytest.raises(NakError) as e:
        link.set_field(0.0, 0.0, 80.0, 0.5)      # above f_max (50 Hz default)
    assert e.value.error_name == "RANGE"
    with pytest.raises(NakError):
        link.set_limits(duty_limit=0.99)         # above the compile-time ceiling
    with pytest.raises(NakError):
        link.set_calibration(polarity=0x01)      # splits pair x
    r = link.request("GET_CONFIG")
    assert r.ok
    # a damaged frame gets a CRC NAK, and the link retries transparently
    import serial

    with serial.Serial(emu.port, P.BAUD, timeout=0.5) as s:
        bad = bytearray(P.encode_frame(P.MSG["PING"], 5))
        bad[1] ^= 0x40
        s.write(bytes(bad))
        frames = []
        reader = P.FrameReader()
        t_end = time.monotonic() + 20.0
        while not frames and time.monotonic() < t_end:
            frames = reader.feed(s.read(64))
        t, seq, payload = P.decode_frame(frames[0])
        rep = P.parse_reply(t, payload)
        assert not rep.ok and rep.error_name == "CRC"
    assert link.ping()["state"] == "OFF"


def test_settings_persist_in_eeprom(link):
    cfg = link.set_limits(duty_limit=0.6, watchdog_ms=800, slew_per_s=2.0, f_max_hz=30.0, persist=True)
    assert cfg["settings_source"] == 0 and cfg["watchdog_ms"] == 800
    cfg = link.set_calibration(gains=(1.0, 0.5, 0.25), polarity=0x30, persist=True)
    assert cfg["gain_z_q15"] == 8192 and cfg["polarity"] == 0x30
    assert "SETTINGS_DEFAULTS" not in link.ping()["flags"]
    cfg = link.load_defaults(persist=False)
    assert cfg["watchdog_ms"] == 500


def test_link_over_pyserial_url_and_off_on_close(emu):
    with Link(emu.port, timeout_s=1.0) as lk:
        lk.set_field(0.2, 0.1, 3.0, 0.3)
        assert lk.status()["state"] == "RUNNING"
    c = emu.coils()
    assert all(not k["en_r"] for k in c["coils"])   # close() sent OFF
    # same device through a pyserial URL handler (spy:// wraps the port)
    with Link("spy://%s?file=/dev/null" % emu.port, timeout_s=1.0) as lk:
        assert lk.ping()["protocol_version"] == P.PROTOCOL_VERSION


def test_hung_main_loop_is_reset_by_avr_watchdog_into_coils_off(link, emu):
    link.set_limits(duty_limit=0.8, watchdog_ms=5000, slew_per_s=1000.0)
    link.set_field(0.3, 0.2, 5.0, 0.5)
    assert emu.command("hang")["ok"]        # main loop spins; the ISR keeps running
    c0 = emu.cycle()
    c = wait_coils_off(emu)
    off_s = (c["cycle"] - c0) / emu.freq_hz
    assert off_s < 0.40, off_s               # AVR watchdog (250 ms), long before the 5 s command watchdog
    assert emu.stats()["resets"] >= 1
    v = link.ping()
    assert v["state"] == "OFF" and "HW_WATCHDOG_RESET" in v["flags"]
    assert link.status()["reset_cause"] == P.RESET_CAUSES["WATCHDOG"]
    assert all(k["drive"] == 0 for k in emu.coils()["coils"])


class _CorruptFirstWrites:
    """pyserial stand-in that flips a bit in the first n frames written."""

    def __init__(self, ser, n):
        self._ser, self._n = ser, n

    def write(self, data):
        if self._n > 0 and len(data) > 4:
            self._n -= 1
            data = bytearray(data)
            data[3] ^= 0x04 if data[3] != 0x04 else 0x08
            data = bytes(data)
        return self._ser.write(data)

    def __getattr__(self, name):
        return getattr(self._ser, name)


def test_link_retries_after_damaged_frames(emu):
    import serial

    raw = serial.Serial(emu.port, P.BAUD, timeout=0.02)
    wrapper = _CorruptFirstWrites(raw, 0)
    lk = Link(serial_port=wrapper, timeout_s=1.0, retries=3)
    try:
        lk.ping()                       # device up (a frame sent during boot may be lost)
        lk.clear_errors()
        retries0 = lk.stats["retries"]
        wrapper._n = 2                  # damage the next two frames on the wire
        assert lk.ping()["protocol_version"] == P.PROTOCOL_VERSION
        assert lk.stats["retries"] - retries0 == 2
        st = lk.status()
        assert st["err_crc"] + st["err_framing"] == 2, st
    finally:
        lk.close()


def test_static_field_with_gains_and_polarity(link, emu):
    link.set_limits(duty_limit=0.95, watchdog_ms=5000, slew_per_s=1000.0)
    link.set_calibration(gains=(1.0, 0.5, 0.25), polarity=0x0C)   # pair y wired reversed
    alpha, gamma, amp = 0.9, 0.5, 0.8
    link.set_field(alpha, gamma, 0.0, amp)                          # f = 0: static field
    st = wait_amplitude(link)
    theta = st["phase"] / 2**32 * 2 * math.pi                       # held phase
    b = eq1(alpha, gamma, np.array([theta]))[:, 0]
    want = amp * b * np.array([1.0, -0.5, 0.25]) * (32767 / 32768)
    coils = emu.coils()["coils"]
    got = np.array([coils[0]["drive"], coils[2]["drive"], coils[4]["drive"]])
    assert np.all(np.abs(got - want) <= 3.0 / PERIOD), (got, want)
    assert coils[1]["drive"] == coils[0]["drive"] and coils[3]["drive"] == coils[2]["drive"]
    # telemetry reports the same duties (register counts, before the 1-count dead zone)
    duties = np.array(link.status()["duties"])
    assert np.all(np.abs(duties[::2] - got) <= 2.0 / PERIOD)
    link.set_calibration(gains=(1.0, 1.0, 1.0), polarity=0)


def test_link_reconnects_after_port_loss(emu):
    with Link(emu.port, timeout_s=1.0) as lk:
        lk.ping()
        lk._ser.close()                 # the port goes away under the link
        assert lk.ping()["protocol_version"] == P.PROTOCOL_VERSION
        assert lk.stats["reconnects"] == 1


def _symbols(elf):
    import subprocess

    out = subprocess.run(["avr-nm", "-S", str(elf)], capture_output=True, text=True).stdout
    syms = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            syms[parts[3]] = (int(parts[0], 16) & 0xFFFF, int(parts[1], 16))
    return syms


_TABLE = [round(32767 * math.sin(2 * math.pi * (i + 0.5) / 1024)) for i in range(1280)]


def _model_ocr(phase, inc_u_w):
    """Bit-exact model of synth_isr.S (same as synth_tick() in synth.h) -> 12 OCR values."""
    table = _TABLE
    _inc, u0, u1, u2, w0, w1 = inc_u_w

    def term(a, b):
        return (a >> 8) * (b >> 8) * 256 + (a >> 8) * (b & 0xFF) + (a & 0xFF) * (b >> 8)

    idx = phase >> 22
    s, c = table[idx], table[idx + 256]
    v = [(0x80 + term(u0, c) + term(w0, s)) >> 8, (0x80 + term(u1, c) + term(w1, s)) >> 8,
         (0x80 + term(u2, c)) >> 8]
    out = []
    for a in range(3):
        r, l = (1024 - v[a], 1024) if v[a] >= 0 else (1024, 1024 + v[a])
        out += [r, l, r, l]      # both coils of the pair (wiring not opposed)
    return out


def test_isr_assembly_is_bit_exact_with_the_c_model(link, emu, fw_build):
    import struct

    syms = _symbols(fw_build / "avr" / "ubot_fw.elf")
    if "synth_phase" not in syms or "synth_params" not in syms:
        pytest.skip("avr-nm found no synth symbols")
    lo = min(syms["synth_phase"][0], syms["synth_params"][0])
    hi = max(syms["synth_phase"][0] + 4, syms["synth_params"][0] + 14)
    if hi - lo > 64:
        pytest.skip("synth_phase and synth_params are not within 64 bytes")
    link.set_limits(duty_limit=0.95, watchdog_ms=5000, slew_per_s=1000.0, f_max_hz=50.0)
    link.set_field(-0.8, 0.6, 37.0, 0.9)
    wait_amplitude(link)
    r = emu.trace_full(3000, 1, lo, hi - lo)
    link.ping()
    checked = 0
    for ocr, mem in zip(r["ocr"], r["mem"]):
        raw = bytes(mem)
        p0 = syms["synth_phase"][0] - lo
        q0 = syms["synth_params"][0] - lo
        phase = struct.unpack_from("<I", raw, p0)[0]
        params = struct.unpack_from("<Ihhhhh", raw, q0)
        assert ocr == _model_ocr(phase, params)
        checked += 1
    assert checked == 3000


# ---- issue 13: the host regains control right after line noise; the watchdog's promise

def _noise(n_bytes, seed, kind):
    """Seeded line noise: uniform random bytes (a 0x00 every 256 on average, so mostly
    overlong runs), or short damaged frames (a 0x00 every ~3 bytes: the most NAK traffic)."""
    rng = random.Random(seed)
    if kind == "uniform":
        return bytes(rng.randrange(256) for _ in range(n_bytes))
    return bytes(0 if rng.random() < 0.3 else rng.randrange(1, 256) for _ in range(n_bytes))


def _send_storm(emu, ser, data):
    """Write the storm and keep the replies drained until the emulated UART has taken it all."""
    before = emu.stats()["rx_bytes"]
    for i in range(0, len(data), 256):
        ser.write(data[i:i + 256])
        ser.read(4096)
    t_end = time.monotonic() + 300.0
    while emu.stats()["rx_bytes"] - before < len(data):
        assert time.monotonic() < t_end, "emulated UART stopped taking bytes"
        ser.read(4096)


@pytest.fixture
def fast_emu(fw_build):
    """The emulator unthrottled: a 64 KB storm is 12 s of emulated UART time."""
    e = Emulator.start(elf=fw_build / "avr" / "ubot_fw.elf", emulator=fw_build / "ubot_emu", speed=0)
    yield e
    e.close()


@pytest.mark.parametrize("kind", ["uniform", "short_frames"])
def test_ping_after_a_64k_storm_is_answered_within_half_a_second(fast_emu, kind):
    """One PING, no retry, right behind 64 KB of noise: answered, and its ACK has left the
    UART within 0.5 s (emulated) of the PING's last byte arriving. Before transport NAKs
    were coalesced, the short-frame storm kept the firmware blocked on NAKs and the PING
    was lost to receive overruns."""
    import serial

    emu = fast_emu
    with serial.Serial(emu.port, P.BAUD, timeout=0.02) as s:
        _send_storm(emu, s, _noise(65536, 21, kind))
        s.write(b"\x00" + P.encode_frame(P.MSG["PING"], 77))
        reader, answered = P.FrameReader(), False
        t_end = time.monotonic() + 60.0
        while not answered and time.monotonic() < t_end:
            for f in reader.feed(s.read(4096)):
                try:
                    t, seq, payload = P.decode_frame(f)
                except P.ProtocolError:
                    continue
                answered = answered or (seq == 77 and t == P.ACK)
        assert answered, "the PING after the storm got no reply"
        st = emu.stats()
        answer_s = (st["last_tx_cycle"] - st["last_rx_isr_cycle"]) / emu.freq_hz
        assert 0 < answer_s < 0.5, answer_s


def test_link_ping_succeeds_on_the_first_call_after_a_storm(fast_emu):
    """NAKs for other sequence numbers (the noise's, still coming out of the firmware) no
    longer count against the request: one attempt is enough."""
    import serial

    emu = fast_emu
    with serial.Serial(emu.port, P.BAUD, timeout=0.02) as s:
        _send_storm(emu, s, _noise(16384, 22, "short_frames"))
        with Link(emu.port, timeout_s=5.0, retries=0, off_on_close=False) as lk:
            v = lk.ping()
            assert v["protocol_version"] == P.PROTOCOL_VERSION
            assert lk.stats["retries"] == 0


def _wait_watchdog_off(emu, timeout_s=120.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        s = emu.stats()
        if s["coils_off_cycle"] > max(s["coils_on_cycle"], s["last_rx_isr_cycle"]):
            return s
        time.sleep(0.01)
    raise AssertionError("coils still on")


@pytest.mark.parametrize("watchdog_ms", [20, 500])
def test_command_watchdog_turns_coils_off_within_one_tick_of_its_time(link, emu, watchdog_ms):
    """Off between watchdog_ms - 1 tick and watchdog_ms + 1 tick (0.1 ms) after the receive
    interrupt of the last accepted request's last byte (was up to 0.8 ms late here)."""
    link.set_limits(duty_limit=0.8, watchdog_ms=watchdog_ms, slew_per_s=1000.0)
    tick = emu.freq_hz // RATE_HZ
    for alpha in (0.3, -1.2, 2.0):
        link.set_field(alpha, 0.2, 2.0, 0.5)
        s = _wait_watchdog_off(emu)
        off = s["coils_off_cycle"] - s["last_rx_isr_cycle"]
        want = watchdog_ms * emu.freq_hz // 1000
        assert want - tick <= off <= want + tick, (off - want) / tick


def test_refused_requests_do_not_feed_the_command_watchdog(link, emu):
    """A host stuck resending an out-of-range SET_FIELD loses the field after watchdog_ms."""
    link.set_limits(duty_limit=0.8, watchdog_ms=500, slew_per_s=1000.0, f_max_hz=50.0)
    link.set_field(0.3, 0.2, 2.0, 0.5)
    accepted = emu.stats()["last_rx_isr_cycle"]
    t_end = time.monotonic() + 120
    while any(k["en_r"] for k in emu.coils()["coils"]):
        assert time.monotonic() < t_end
        with pytest.raises(NakError):
            link.set_field(0.3, 0.2, 80.0, 0.5)      # above f_max: refused
    s = emu.stats()
    off_s = (s["coils_off_cycle"] - accepted) / emu.freq_hz
    assert 0.4999 <= off_s <= 0.5001, off_s
    st = link.status()
    assert st["watchdog_trips"] == 1 and st["err_bad_request"] >= 1
