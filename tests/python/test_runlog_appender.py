"""Crash-safe logging: a run killed with SIGKILL leaves a log that reads and trains."""
import os
import signal
import subprocess
import sys
import time

import pytest

from ubot.io import runlog

WRITER = r"""
import math, sys, time
from ubot.io import runlog
with runlog.RunLogAppender(sys.argv[1], extra=("vx_des",)) as log:
    k = 0
    while True:
        log.append(t=k / 30, x=math.cos(k / 30), y=math.sin(k / 30), alpha=0.1, f=10.0, gamma=1.57,
                   phase="idle" if k < 30 else "learn", vx_des=1.0)
        if k == 60:
            print("ready", flush=True)
        k += 1
        time.sleep(1 / 300)
"""


def test_sigkill_leaves_a_readable_log(tmp_path):
    path = tmp_path / "run.csv"
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.5)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=10)
    log = runlog.read(path)
    assert len(log) > 60
    assert log.extra["vx_des"][0] == 1.0 and log.phase[0] == "idle"


def test_appender_refuses_bad_rows_and_never_overwrites(tmp_path):
    path = tmp_path / "run.csv"
    with runlog.RunLogAppender(path) as log:
        log.append(t=0.0, x=0, y=0, alpha=0, f=0, gamma=1.57, phase="idle")
        with pytest.raises(runlog.RunLogError, match="row 3: time 0.0 s does not increase"):
            log.append(t=0.0, x=0, y=0, alpha=0, f=0, gamma=1.57, phase="idle")
        with pytest.raises(runlog.RunLogError, match="column 'x' is not a finite number"):
            log.append(t=1.0, x=float("nan"), y=0, alpha=0, f=0, gamma=1.57, phase="idle")
        with pytest.raises(runlog.RunLogError, match="missing column"):
            log.append(t=1.0, x=0)
    assert len(runlog.read(path)) == 1
    with pytest.raises(FileExistsError):
        runlog.RunLogAppender(path)
