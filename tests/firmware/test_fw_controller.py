"""ubot-controller (the built binary): against the emulated firmware over its pty and over
socket://, and its refusals of bad input (issue 13 items 1-4, issue 15), with 200+ generated
bad references, model files and flags."""
import json
import random
import select
import shutil
import socket
import subprocess
import sys
import threading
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
    # the paper's learner: a version-1 file, whose keys MODEL_KEYS below damage (version-2
    # files are damaged by tests/python/test_fuzz_inputs.py, through the same C++ loader)
    learn.fit_from_log(log, learner="paper", hyperparameter_points=100).save(path)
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
    from ubot import _core  # built by the same CMake run: the same commit

    assert f"(commit {_core.__git_commit__}, protocol " in r.stdout


# ---------------------------------------------------------------- generated bad input
BAD_NUMBERS = ["", "nan", "inf", "-inf", "x", "1e400", "0x10", "1,5", "--1", "1e", " ", "NaN"]


def _csv(header, rows):
    return ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)


def bad_references(rng, n):
    out = []
    for i in range(n):
        kind = i % 10
        header = ["t", "vx_des", "vy_des"]
        rows = [[f"{k * 0.05:g}", f"{3 + k:g}", f"{-k:g}"] for k in range(6)]
        r = rng.randrange(1, len(rows))
        if kind == 0:    # time does not increase
            rows[r][0] = rows[r - 1][0] if rng.random() < 0.5 else "-1"
        elif kind == 1:  # not a finite number
            rows[r][rng.randrange(3)] = rng.choice(BAD_NUMBERS)
        elif kind == 2:  # a column missing or misnamed
            header[rng.randrange(3)] = rng.choice(["q", "T", "vx", ""])
        elif kind == 3:  # no data rows
            rows = []
        elif kind == 4:  # an absurd speed
            rows[r][rng.randrange(1, 3)] = rng.choice(["1e300", "-1e12", "5e7"])
        elif kind == 5:  # a step far beyond any experiment (would hang)
            rows[r][0] = rng.choice(["1e300", "1e9", "86400"])
        elif kind == 6:  # a row with too few or too many fields
            rows[r] = rows[r][: rng.randrange(1, 3)] if rng.random() < 0.5 else rows[r] + ["1"]
        elif kind == 7:  # an f column with a bad frequency
            header.append("f")
            rows = [row + ["10"] for row in rows]
            rows[r][3] = rng.choice(["0", "-3", "1e9", "nan", "251"])
        out.append((f"ref-{i}-{kind}", _csv(header, rows).encode()))
        if kind == 8:    # binary garbage
            out[-1] = (out[-1][0], bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200))))
        elif kind == 9:  # a BOM does not hide an error
            out[-1] = (out[-1][0], b"\xef\xbb\xbf" + _csv(header, rows[:r] + [["0", "1", "1"]] + rows[r:]).encode())
    return out


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _delete(d, path):
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


MODEL_KEYS = [("schema",), ("version",), ("a0_hat_um",), ("drift_hat_um_s",), ("gamma_rad",), ("f_train_hz",),
              ("features",), ("features", "names"), ("axes",), ("axes", 0, "kernel"), ("axes", 0, "kernel", "constant"),
              ("axes", 1, "kernel", "length_scale"), ("axes", 0, "kernel", "noise_level"), ("axes", 0, "y_mean"),
              ("axes", 1, "y_std"), ("axes", 0, "inputs"), ("axes", 1, "dual_weights")]
# Values of the wrong type for every key (NaN and Infinity as Python writes them: not JSON).
BAD_VALUES = [None, "x", {}, "nan", True, float("nan"), float("inf")]


def bad_models(rng, n, good):
    out = []
    for i in range(n):
        kind = i % 6
        m = json.loads(good)
        key = rng.choice(MODEL_KEYS)
        if kind == 0:
            _delete(m, key)
            text = json.dumps(m)
        elif kind in (1, 2):
            _set(m, key, rng.choice(BAD_VALUES))
            text = json.dumps(m)
        elif kind == 3:  # lengths that disagree
            ax = m["axes"][rng.randrange(2)]
            which = rng.choice(["inputs", "dual_weights"])
            ax[which] = ax[which][: rng.randrange(len(ax[which]))]
            text = json.dumps(m)
        elif kind == 4:  # cut short
            text = good[: rng.randrange(1, len(good) - 1)]
        else:            # not a model at all
            text = rng.choice(["", "nan", "[1, 2]", "{", "\x00\x01", "true", '"model"', "{}", '{"schema": 1}'])
        out.append((f"model-{i}-{kind}", text.encode()))
    return out


BAD_FLAGS = [["--f", v] for v in ("0", "-3", "nan", "inf", "1e9", "x", "")] + \
            [["--rate", v] for v in ("0", "-1", "nan", "1e400", "")] + \
            [["--amplitude", v] for v in ("-0.1", "1.5", "nan")] + \
            [["--path", "slow"], ["--free-f", "--f-min", "0"], ["--free-f", "--f-min", "5", "--f-max", "4"],
             ["--f-min", "4"], ["--baud", "12.5"], ["--baud", "0"], ["--bogus"], ["--f"]]


@pytest.fixture(scope="module")
def bad_cases(model, tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    rng = random.Random(13)
    good_ref = _reference(d / "good.csv", _circle(4))
    items = []
    for name, data in bad_references(rng, 120):
        p = d / f"{name}.csv"
        p.write_bytes(data)
        items.append((name, ["--model", model, "--reference", p]))
    for name, data in bad_models(rng, 90, Path(model).read_text()):
        p = d / f"{name}.json"
        p.write_bytes(data)
        items.append((name, ["--model", p, "--reference", good_ref]))
    for i, flags in enumerate(BAD_FLAGS):
        items.append((f"flags-{i}", ["--model", model, "--reference", good_ref, *flags]))
    return d, items


def test_there_are_over_200_generated_bad_inputs(bad_cases):
    assert len(bad_cases[1]) >= 200


@pytest.mark.slow
def test_every_bad_input_gives_one_line_and_sends_and_writes_nothing(bad_cases):
    """Exit 2, one line on stderr, nothing sent (stdout empty), no crash, no --log created."""
    d, items = bad_cases
    exe = _controller()
    failures = []
    for name, argv in items:
        log = d / "out" / f"{name}.csv"
        log.parent.mkdir(exist_ok=True)
        before = sorted(p.name for p in d.iterdir())
        r = subprocess.run([exe, *map(str, argv), "--stdout", "--log", str(log)], capture_output=True, text=True,
                           timeout=60)
        lines = r.stderr.strip().splitlines()
        if not (r.returncode == 2 and len(lines) == 1 and lines[0].startswith("ubot-controller: error: ")
                and r.stdout == "" and not log.exists() and sorted(p.name for p in d.iterdir()) == before):
            failures.append((name, r.returncode, lines[:3], r.stdout[:80], log.exists()))
        if log.exists():
            log.unlink()
    assert failures == [], failures[:10]
