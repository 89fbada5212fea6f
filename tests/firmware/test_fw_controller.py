"""ubot-controller (the built binary): against the emulated firmware over its pty and over
socket://, and its refusals of bad input (issue 13 items 1-4, issue 15)."""
import json
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest


def _controller():
    exe = Path(sys.executable).with_name("ubot-controller")
    found = str(exe) if exe.exists() else shutil.which("ubot-controller")
    if found is None:
        pytest.skip("ubot-controller not installed (pip install . builds it)")
    return found


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from ubot import learn
    from ubot.experiment import schedules as experiment
    from ubot.sim import RollingUbotEnv

    env = RollingUbotEnv()
    log = experiment.rollout(env, experiment.concat(experiment.idle_schedule(30), experiment.learn_schedule(200, 10.0, 1)), seed=0)
    path = tmp_path_factory.mktemp("model") / "m.json"
    learn.fit_from_log(log, hyperparameter_points=100).save(path)
    return path


def _reference(path, rows):
    path.write_text("t,vx_des,vy_des\n" + "".join("%r,%r,%r\n" % tuple(map(float, r)) for r in rows))
    return path


def _circle(n=8, speed=30.0, dt=0.05):
    a = np.linspace(-3, 3, n)
    return [(k * dt, speed * np.cos(x), speed * np.sin(x)) for k, x in enumerate(a)]


def run(*args, timeout=120):
    return subprocess.run([_controller(), *map(str, args)], capture_output=True, text=True, timeout=timeout)


def _one_line_error(r, *fragments):
    assert r.returncode != 0, r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], r.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def _coils_off(emu):
    c = emu.coils()
    return all(not k["en_r"] and not k["en_l"] and k["drive"] == 0 for k in c["coils"])


def test_controller_drives_the_emulated_firmware_and_turns_it_off(emu, model, tmp_path):
    ref = _reference(tmp_path / "ref.csv", _circle())
    cmd_log = tmp_path / "cmd.csv"
    r = run("--model", model, "--reference", ref, "--port", emu.port, "--log", cmd_log)
    assert r.returncode == 0, r.stderr
    assert len(cmd_log.read_text().splitlines()) == 9
    assert emu.stats()["max_abs_drive"] > 0, "the commands never drove the coils"
    assert _coils_off(emu)


class _TcpToPty:
    """A TCP server that forwards one connection to the emulator's pty (what ser2net or
    socat do for a rig on another machine)."""

    def __init__(self, pty):
        import serial

        self.srv = socket.socket()
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.port = self.srv.getsockname()[1]
        self.ser = serial.Serial(pty, 115200, timeout=0)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        conn, _ = self.srv.accept()
        with conn:
            while True:
                r, _, _ = select.select([conn, self.ser.fileno()], [], [], 0.5)
                if conn in r:
                    data = conn.recv(4096)
                    if not data:
                        return
                    self.ser.write(data)
                if self.ser.fileno() in r:
                    data = self.ser.read(4096)
                    if data:
                        conn.sendall(data)

    def close(self):
        self.thread.join(timeout=5)
        self.ser.close()
        self.srv.close()


def test_controller_over_a_socket_url(emu, model, tmp_path):
    bridge = _TcpToPty(emu.port)
    try:
        r = run("--model", model, "--reference", _reference(tmp_path / "ref.csv", _circle()),
                "--port", "socket://127.0.0.1:%d" % bridge.port)
    finally:
        bridge.close()
    assert r.returncode == 0, r.stderr
    assert emu.stats()["max_abs_drive"] > 0
    assert _coils_off(emu)


def test_long_steps_keep_the_field_on(emu, model, tmp_path):
    """Between rows 1.5 s apart the controller keeps the firmware's 500 ms watchdog fed."""
    ref = _reference(tmp_path / "ref.csv", [(0.0, 20.0, 0.0), (1.5, 0.0, 20.0)])
    r = run("--model", model, "--reference", ref, "--port", emu.port)
    assert r.returncode == 0, r.stderr
    assert emu.command("stats")["resets"] == 0
    assert "WATCHDOG_TRIPPED" not in _ping_flags(emu)


def _ping_flags(emu):
    from ubot.firmware.link import Link

    with Link(emu.port, timeout_s=2.0, off_on_close=False) as lk:
        return lk.status()["flags"]


def test_a_port_that_is_a_file_is_refused_and_left_alone(model, tmp_path):
    ref = _reference(tmp_path / "r.csv", _circle())
    before = ref.read_bytes()
    r = run("--model", model, "--reference", ref, "--port", ref)
    _one_line_error(r, "r.csv", "not a serial device")
    assert ref.read_bytes() == before
    r = run("--model", model, "--reference", ref, "--port", tmp_path / "missing")
    _one_line_error(r, "missing")
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("url, fragment", [("rfc2217://localhost:2217", "'rfc2217'"), ("loop://", "'loop'"),
                                           ("socket://localhost", "socket://HOST:PORT"),
                                           ("socket://127.0.0.1:9?timeout=1", "timeout=1")])
def test_port_urls_it_cannot_open_are_one_line_refusals(model, tmp_path, url, fragment):
    _one_line_error(run("--model", model, "--reference", _reference(tmp_path / "r.csv", _circle()), "--port", url),
                    fragment)


def test_a_huge_time_step_is_refused_instead_of_a_hang(model, tmp_path):
    ref = _reference(tmp_path / "r.csv", [(0, 3, 4), (1e300, 3, 4)])
    _one_line_error(run("--model", model, "--reference", ref, "--stdout", timeout=30), "r.csv", "row 3", "time step")


@pytest.mark.parametrize("flags, fragment", [(["--f", "0"], "--f"), (["--f", "-3"], "--f"), (["--rate", "0"], "--rate"),
                                             (["--rate", "-1"], "--rate"), (["--f", "1e9"], "--f"),
                                             (["--free-f", "--f-min", "0"], "--f-min")])
def test_bad_flag_values_are_one_line_errors(model, tmp_path, flags, fragment):
    r = run("--model", model, "--reference", _reference(tmp_path / "r.csv", _circle()), "--stdout", *flags)
    _one_line_error(r, fragment)
    assert r.stdout == ""


def test_an_absurd_speed_is_refused_naming_the_row(model, tmp_path):
    ref = _reference(tmp_path / "r.csv", [(0, 3, 4), (0.1, 1e300, 4)])
    _one_line_error(run("--model", model, "--reference", ref, "--stdout"), "r.csv", "row 3", "vx_des")


def test_a_speed_beyond_reach_is_clipped_with_one_warning(model, tmp_path):
    ref = _reference(tmp_path / "r.csv", [(0, 3, 4), (0.01, 500, 0), (0.02, 0, 5), (0.03, 0, -600)])
    log = tmp_path / "cmd.csv"
    r = run("--model", model, "--reference", ref, "--stdout", "--rate", "500", "--log", log)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "row 3" in lines[0] and "clipped" in lines[0], r.stderr
    rows = [x.split(",") for x in log.read_text().splitlines()[1:]]
    assert [x[-1] for x in rows] == ["ok", "clipped", "ok", "clipped"]
    reach = float(rows[1][5])
    assert 0 < reach < 500 and abs(float(rows[3][6]) + reach) < 1e-6   # same speed, direction kept
    assert [json.loads(x)["cmd"] for x in r.stdout.splitlines()] == ["set_field"] * 4 + ["off"]


def test_log_refuses_an_existing_file_unless_forced(model, tmp_path):
    ref = _reference(tmp_path / "r.csv", _circle(3))
    log = tmp_path / "cmd.csv"
    log.write_text("keep me\n")
    r = run("--model", model, "--reference", ref, "--stdout", "--log", log)
    _one_line_error(r, "cmd.csv", "--force")
    assert log.read_text() == "keep me\n" and r.stdout == ""
    r = run("--model", model, "--reference", ref, "--stdout", "--log", log, "--force")
    assert r.returncode == 0, r.stderr
    assert log.read_text().startswith("t,alpha,f,gamma,phase")


def test_version(model):
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("ubot-controller ")
    from importlib.metadata import version

    assert version("ubot") in r.stdout
