"""The ``ubot-controller`` binary (C++): solves, prints/sends, logs, stops the coils."""
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ubot import control


def controller():
    exe = Path(sys.executable).with_name("ubot-controller")
    if exe.exists():
        return str(exe)
    found = shutil.which("ubot-controller")
    if not found:
        pytest.fail("ubot-controller is not installed beside this Python (pip install . builds it)")
    return found


def _reference(path, n=12, f=None):
    t = np.arange(n) / 30.0
    a = np.linspace(-3, 3, n)
    lines = ["t,vx_des,vy_des" + (",f" if f else "")]
    for ti, ai in zip(t, a):
        lines.append(f"{ti},{30 * np.cos(ai)},{30 * np.sin(ai)}" + (f",{f}" if f else ""))
    path.write_text("\n".join(lines) + "\n")
    return np.column_stack([30 * np.cos(a), 30 * np.sin(a)])


def test_stdout_commands_match_the_python_solver_and_end_with_off(tmp_path, model_file, trained):
    ref = tmp_path / "ref.csv"
    vd = _reference(ref)
    log = tmp_path / "cmd.csv"
    r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout", "--rate", "500",
                        "--log", str(log)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["cmd"] for x in lines] == ["set_field"] * 12 + ["off"]
    alpha = np.array([x["alpha_rad"] for x in lines[:-1]])
    expected = control.HeadingSolver(trained[2], 10.0, backend="python").solve(vd)
    np.testing.assert_allclose(np.angle(np.exp(1j * (alpha - expected))), 0, atol=1e-6)
    rows = log.read_text().splitlines()
    assert rows[0].startswith("t,alpha,f,gamma,phase") and len(rows) == 13


def test_kappa_commands_match_the_python_solver(tmp_path, model_file, trained):
    ref = tmp_path / "ref.csv"
    vd = _reference(ref)
    r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout", "--kappa", "3e4"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    alpha = np.array([json.loads(x)["alpha_rad"] for x in r.stdout.splitlines()[:-1]])
    expected = control.HeadingSolver(trained[2], 10.0, kappa=3e4, backend="python").solve(vd)
    # the same minimum: J where the variance holds a grey-box mean's Laplace uncertainty (by
    # central differences, noisy at ~1e-11 of J) fixes the heading to a few µrad only
    np.testing.assert_allclose(np.angle(np.exp(1j * (alpha - expected))), 0, atol=2e-5)
    j = [float(control.headings.cost(trained[2], a, v, 10.0, 3e4)[0]) for a, v in zip(alpha, vd)]
    j_py = [float(control.headings.cost(trained[2], a, v, 10.0, 3e4)[0]) for a, v in zip(expected, vd)]
    np.testing.assert_allclose(j, j_py, rtol=1e-10)
    plain = control.HeadingSolver(trained[2], 10.0, backend="python").solve(vd)
    assert np.max(np.abs(np.angle(np.exp(1j * (alpha - plain))))) > 1e-4  # κ moved some heading
    for bad, fragment in (("-1", "--kappa: must be >= 0"), ("x", "--kappa: not a finite number")):
        r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout", "--kappa", bad],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr, r.stderr
        assert not r.stdout


def test_bench_prints_latency_percentiles(tmp_path, model_file):
    ref = tmp_path / "ref.csv"
    _reference(ref, 50)
    for path in ("exact", "fast"):
        r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--bench", "--path", path],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out["p50_us"] > 0 and out["p99_us"] >= out["p50_us"] and out["path"] == path


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("t,vx_des\n0,1\n", "row 1: missing column"),
        ("t,vx_des,vy_des\n0,1,2\n0.1,1,x\n", "row 3: column 'vy_des' is not a finite number"),
        ("t,vx_des,vy_des\n0,1,2\n0,1,2\n", "row 3: time does not increase"),
    ],
)
def test_bad_reference_is_a_one_line_error(tmp_path, model_file, content, fragment):
    ref = tmp_path / "ref.csv"
    ref.write_text(content)
    r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr and "ref.csv" in r.stderr


def test_corrupt_model_and_bad_flags(tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text("{")
    ref = tmp_path / "ref.csv"
    _reference(ref)
    r = subprocess.run([controller(), "--model", str(bad), "--reference", str(ref), "--stdout"], capture_output=True, text=True)
    assert r.returncode == 2 and "m.json: corrupt model file" in r.stderr
    r = subprocess.run([controller(), "--model", str(bad), "--reference", str(ref)], capture_output=True, text=True)
    assert r.returncode == 2 and "exactly one of --port DEV or --stdout" in r.stderr
    assert subprocess.run([controller(), "--help"], capture_output=True, text=True).stdout.startswith("usage: ubot-controller")


def test_free_f_needs_a_model_with_f_input(tmp_path, model_file):
    ref = tmp_path / "ref.csv"
    _reference(ref)
    r = subprocess.run([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout", "--free-f"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "more than one frequency" in r.stderr


def test_sigterm_stops_and_sends_off(tmp_path, model_file):
    ref = tmp_path / "ref.csv"
    _reference(ref, 3000)
    p = subprocess.Popen([controller(), "--model", str(model_file), "--reference", str(ref), "--stdout", "--rate", "100"],
                         stdout=subprocess.PIPE, text=True)
    first = p.stdout.readline()
    assert json.loads(first)["cmd"] == "set_field"
    time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    rest, _ = p.communicate(timeout=20)
    assert p.returncode == 130
    assert json.loads(rest.splitlines()[-1])["cmd"] == "off"
