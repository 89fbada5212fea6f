"""`ubot run` settings: file + flags, validated, one-line errors; reference paths."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ubot.control import references
from ubot.control.references import ReferenceInputError
from ubot.loop import config
from ubot.loop.config import ConfigError, resolve


def test_defaults_then_file_then_flags(tmp_path):
    f = tmp_path / "lab.toml"
    f.write_text('port = "/dev/ttyACM0"\ncamera = "0"\nlearn_steps = 900\nf_hz = 8\n')
    cfg = resolve(f, {"f_hz": 12.5})
    assert cfg.port == "/dev/ttyACM0" and cfg.learn_steps == 900 and cfg.f_hz == 12.5 and cfg.idle_steps == 100
    assert json.loads(config.to_json(cfg))["f_hz"] == 12.5


@pytest.mark.parametrize("text,match", [
    ('twin = true\nlearn_stepz = 3\n', r"lab.toml: unknown setting 'learn_stepz'"),
    ('twin = true\nlearn_steps = "many"\n', r"lab.toml: 'learn_steps' must be an integer"),
    ('twin = true\namplitude = 1.5\n', r"'amplitude' must be in \(0, 0.95\]"),
    ('twin = true\nmode = "dance"\n', r"'mode' must be one of experiment, follow"),
    ('learn_steps = 300\n', r"'port' is needed without --twin"),
    ('twin = true\nlearn_steps = [\n', r"lab.toml: not valid TOML"),
    ('twin = true\nonline_tau_s = -3.0\n', r"'online_tau_s' must be a finite number of seconds >= 0"),
    ('twin = true\nmode = "follow"\nonline_tau_s = 5.0\n', r"'online_tau_s' is for the experiment mode"),
    ('twin = true\ntwin_drift_step_um_s = "2,x"\n', r"'twin_drift_step_um_s' must be two finite numbers vx,vy"),
    ('twin = true\ntwin_drift_ramp_um_s2 = "1"\n', r"'twin_drift_ramp_um_s2' must be two finite numbers"),
    ('twin = true\ntwin_drift_change_at_s = -2.0\n', r"'twin_drift_change_at_s' must be a finite rig time"),
    ('twin = true\nmode = "follow"\ntwin_ceiling = true\n', r"'twin_ceiling' .* needs --twin and mode experiment"),
    ('port = "/dev/ubot-none"\ncamera = "opencv:0"\ntwin_ceiling = true\n', r"'twin_ceiling' .* needs --twin"),
])
def test_bad_settings_name_the_key_and_the_file(tmp_path, text, match):
    f = tmp_path / "lab.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        resolve(f)


def test_json_config_and_bad_types(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"twin": True, "progress": 1}))
    with pytest.raises(ConfigError, match="'progress' must be true or false"):
        resolve(f)
    f.write_text(json.dumps({"twin": True, "f_hz": 7}))
    assert resolve(f).f_hz == 7.0


def test_cli_errors_are_one_line_with_exit_2(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "ubot.cli", "run", *args], capture_output=True, text=True)

    r = run("experiment", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "'port' is needed without --twin" in r.stderr
    r = run("follow", "--twin", "--path", str(tmp_path / "nope.csv"))
    assert r.returncode == 2 and "'path' must be one of" in r.stderr
    r = run("experiment", "--twin", "--online", "soon", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--online" in r.stderr
    r = run("experiment", "--twin", "--online", "--idle-steps", "1", "--out", str(tmp_path / "x"))  # bare --online
    assert r.returncode == 2 and "'idle_steps' must be >= 2" in r.stderr
    r = run("experiment", "--twin", "--config", str(tmp_path / "missing.toml"))
    assert r.returncode == 2 and "missing.toml: cannot read config" in r.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("kind", ["line", "circle", "figure8", "square"])
def test_shapes_start_at_the_origin_and_keep_their_speed(kind):
    ref = references.shape(kind, 100.0, 30.0)
    np.testing.assert_allclose(ref.position(0.0), [0, 0], atol=1e-12)
    ts = np.linspace(0, ref.duration_s, 400, endpoint=False)[1:]
    speeds = [np.linalg.norm(ref.velocity(t)) for t in ts]
    np.testing.assert_allclose(speeds, 30.0, rtol=1e-6)
    if kind != "line":  # closed paths come back
        np.testing.assert_allclose(ref.position(ref.duration_s), [0, 0], atol=1e-9)
    assert np.all(ref.velocity(ref.duration_s + 1) == 0)


def test_circle_has_the_asked_diameter():
    ref = references.shape("circle", 80.0, 20.0)
    assert ref.duration_s == pytest.approx(math.pi * 80.0 / 20.0, rel=1e-5)
    assert ref.position(ref.duration_s / 2)[1] == pytest.approx(80.0, rel=1e-6)


def test_csv_reference(tmp_path):
    f = tmp_path / "path.csv"
    f.write_text("t_s,x_um,y_um\n0,10,10\n2,30,10\n4,30,50\n")
    ref = references.from_csv(f)
    np.testing.assert_allclose(ref.position(1.0), [10, 0])
    np.testing.assert_allclose(ref.velocity(3.0), [0, 20])
    f.write_text("t_s,x_um,y_um\n0,0,0\n2,1,1\n2,2,2\n")
    with pytest.raises(ReferenceInputError, match=r"path.csv: row 4: t_s does not increase"):
        references.from_csv(f)
    f.write_text("t_s,x,y\n0,0,0\n")
    with pytest.raises(ValueError, match="missing column"):
        references.from_csv(f)


def test_every_setting_has_help():
    from dataclasses import fields

    missing = [f.name for f in fields(config.RunConfig) if f.name not in ("mode", "out_dir") and f.name not in config.HELP]
    assert not missing
