"""ubot-controller against the emulated firmware: real frames over the pty, coils off at the end."""
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def _controller():
    exe = Path(sys.executable).with_name("ubot-controller")
    return str(exe) if exe.exists() else shutil.which("ubot-controller")


def test_controller_drives_the_emulated_firmware_and_turns_it_off(emu, tmp_path):
    exe = _controller()
    if exe is None:
        pytest.skip("ubot-controller not installed (pip install . builds it)")
    from ubot import learn
    from ubot.experiment import schedules as experiment
    from ubot.sim import RollingUbotEnv

    env = RollingUbotEnv()
    log = experiment.rollout(env, experiment.concat(experiment.idle_schedule(30), experiment.learn_schedule(200, 10.0, 1)), seed=0)
    model = tmp_path / "m.json"
    learn.fit_from_log(log, hyperparameter_points=100).save(model)
    ref = tmp_path / "ref.csv"
    a = np.linspace(-3, 3, 8)
    ref.write_text("t,vx_des,vy_des\n" + "".join(f"{k * 0.05},{30 * np.cos(x)},{30 * np.sin(x)}\n" for k, x in enumerate(a)))
    cmd_log = tmp_path / "cmd.csv"
    r = subprocess.run([exe, "--model", str(model), "--reference", str(ref), "--port", emu.port, "--log", str(cmd_log)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert len(cmd_log.read_text().splitlines()) == 9
    assert emu.stats()["max_abs_drive"] > 0, "the commands never drove the coils"
    c = emu.coils()
    assert all(not k["en_r"] and not k["en_l"] and k["drive"] == 0 for k in c["coils"]), c
