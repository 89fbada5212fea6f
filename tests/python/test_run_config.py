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
    assert cfg.rig.port == "/dev/ttyACM0" and cfg.experiment.learn_steps == 900 and cfg.rig.f_hz == 12.5
    assert cfg.experiment.idle_steps == 100 and cfg.camera.spec == "0" and cfg.twin is None
    assert json.loads(config.to_json(cfg))["rig"]["f_hz"] == 12.5


def test_off_is_none_and_pairs_are_tuples():
    cfg = resolve(None, {"twin": True, "twin_drift_change_at_s": 3.0, "twin_drift_step_um_s": "1, -2",
                         "lost_total_max": -1, "camera_gain_db": -1.0, "rig_seed": 4})
    t = cfg.twin
    assert t.drift_change_at_s == 3.0 and t.drift_step_um_s == (1.0, -2.0) and t.drift_ramp_um_s2 == (0.0, 0.0)
    assert t.unplug_at_s is None and t.rig_seed == 4 and cfg.camera.lost_total_max is None
    assert cfg.camera.gain_db is None and cfg.display.dashboard is None and cfg.experiment.online_tau_s is None
    g = resolve(None, {"twin": True, "mode": "goals", "bots": 2, "goals": "g.csv", "learn_f": "3,6,9",
                       "models": "a.json, b.json"}).goals  # files are read when the run opens them
    assert g.learn_f == (3.0, 6.0, 9.0) and g.models == ("a.json", "b.json") and g.file == "g.csv"


def test_the_written_config_reads_back_the_same(tmp_path):
    cfg = resolve(None, {"twin": True, "mode": "follow", "kappa": 0.0, "path": "square", "twin_unplug_at_s": 2.5,
                         "camera_roi": "0,0,64,48", "online_tau_s": -1.0, "dashboard": "127.0.0.1:9000"})
    f = tmp_path / "config.json"
    f.write_text(config.to_json(cfg))
    assert resolve(f) == cfg
    assert resolve(f, {"f_hz": 7.0}).rig.f_hz == 7.0  # flags still beat the file
    toml = tmp_path / "lab.toml"
    toml.write_text('mode = "follow"\n[twin]\nunplug_at_s = 2.0\n[rig]\nf_hz = 6.0\n')
    c = resolve(toml)
    assert c.twin.unplug_at_s == 2.0 and c.rig.f_hz == 6.0 and c.twin.kind == "mismatched"
    toml.write_text('[twin]\nunplugged = 2.0\n')
    with pytest.raises(ConfigError, match=r"lab.toml: unknown setting 'twin.unplugged'"):
        resolve(toml)


def test_validate_reads_no_file_and_open_reads_them(tmp_path):
    from ubot.loop.inputs import RunInputs

    missing = str(tmp_path / "none.csv")
    cfg = resolve(None, {"twin": True, "mode": "follow", "path": missing})  # values only: no I/O
    with pytest.raises(ConfigError, match=r"'path' must be one of .* existing CSV"):
        RunInputs.open(cfg)
    ref = tmp_path / "ref.csv"
    ref.write_text("t_s,x_um,y_um\n0,0,0\n2,10,0\n")
    assert RunInputs.open(with_path(cfg, ref)).path.duration_s == 2.0
    with pytest.raises(ConfigError, match="'port' .*regular file"):
        RunInputs.open(resolve(None, {"port": str(ref), "camera": "opencv:0"}))


def with_path(cfg, path):
    return config.with_overrides(cfg, follow={"path": str(path)})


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
    ('twin_unplug_at_s = 3.0\nport = "/dev/x"\ncamera = "0"\n', r"lab.toml: 'twin_unplug_at_s' .* needs --twin"),
    ('twin = true\nmode = "goals"\nbots = 2\ngoals = "g.csv"\nlearn_f = "8"\n', r"'learn_f' needs two or more"),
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
    assert resolve(f).rig.f_hz == 7.0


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


def test_every_setting_has_help_and_one_key():
    from dataclasses import fields

    assert all(k.help for k in config.KEYS.values())
    for name, cls in config.SECTIONS.items():  # every section field is reachable by exactly one flat key
        for f in fields(cls):
            assert sum(k.section == name and k.field == f.name for k in config.KEYS.values()) == 1, (name, f.name)
