"""Progress bars: on a terminal only (the commands that take seconds), never in a pipe."""
import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time

import pytest


def _on_a_terminal(args, timeout_s=600):
    """Run ``ubot ARGS`` with stderr on a pseudo-terminal; returns (exit code, what it showed)."""
    master, slave = pty.openpty()
    # a terminal 100 columns wide (a fresh pty has 0, in which tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "ubot.cli", *map(str, args)], stdout=subprocess.DEVNULL,
                            stderr=slave, stdin=subprocess.DEVNULL)
    # the slave stays open here until the end: what the child wrote stays readable after it exits
    out, deadline = b"", time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                out += os.read(master, 65536)
            elif proc.poll() is not None:
                break
        rc = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(slave)
        os.close(master)
    return rc, out.decode(errors="replace")


@pytest.mark.parametrize("quiet", [False, True])
def test_simulate_and_report_fit_show_a_bar_on_a_terminal(tmp_path, quiet):
    log = tmp_path / "sim.csv"
    q = ["--quiet"] if quiet else []
    rc, shown = _on_a_terminal(["simulate", "-o", log, "--idle-steps", "60", "--learn-steps", "400", *q])
    assert rc == 0
    assert ("ubot simulate" in shown) != quiet
    rc, shown = _on_a_terminal(["report-fit", log, "--folds", "0", *q])
    assert rc == 0, shown
    assert ("ubot report-fit" in shown) != quiet


def test_no_bar_in_a_pipe(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "simulate", "-o", str(tmp_path / "s.csv"),
                        "--idle-steps", "10", "--learn-steps", "50"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stderr == ""
