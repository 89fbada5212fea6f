"""The ``ubot`` command line as a user runs it (subprocesses)."""
import json
import subprocess
import sys

import numpy as np
import pytest

COMMANDS = ["demo", "simulate", "train", "solve", "predict"]


def ubot(*args, check=True):
    r = subprocess.run([sys.executable, "-m", "ubot.cli", *map(str, args)], capture_output=True, text=True, timeout=600)
    if check and r.returncode != 0:
        raise AssertionError(f"ubot {' '.join(map(str, args))} failed ({r.returncode}): {r.stderr}")
    return r


def assert_one_line_error(r, *fragments):
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_help(cmd):
    r = ubot(cmd, "--help")
    assert "usage: ubot " + cmd in r.stdout


@pytest.mark.slow
def test_simulate_train_solve_predict(tmp_path):
    log = tmp_path / "learn.csv"
    ubot("simulate", "-o", log, "--learn-steps", 600, "--seed", 1)
    model = tmp_path / "m.json"
    r = ubot("train", log, "-o", model)
    assert "a0_hat" in r.stdout and model.exists()

    out = json.loads(ubot("solve", model, "--vd", 20, -5).stdout)
    assert set(out) >= {"alpha_rad", "v_pred_um_s", "sigma_um_s", "f_hz"}
    assert -np.pi <= out["alpha_rad"] < np.pi
    base = json.loads(ubot("solve", model, "--vd", 20, -5, "--method", "baseline").stdout)
    assert base["alpha_rad"] != out["alpha_rad"]

    batch = tmp_path / "vd.csv"
    batch.write_text("vx_des,vy_des\n20,-5\n0,30\n-25,-10\n")
    out_csv = tmp_path / "alpha.csv"
    ubot("solve", model, "--batch", batch, "-o", out_csv)
    lines = out_csv.read_text().splitlines()
    assert lines[0] == "vx_des,vy_des,alpha" and len(lines) == 4
    assert float(lines[1].split(",")[2]) == pytest.approx(out["alpha_rad"], abs=1e-9)

    cmds = tmp_path / "cmds.csv"
    cmds.write_text("alpha,f\n0.5,10\n-1,10\n")
    pred = tmp_path / "pred.csv"
    ubot("predict", model, "--batch", cmds, "-o", pred)
    assert pred.read_text().splitlines()[0] == "alpha,f,vx_pred,vy_pred,vx_sigma,vy_sigma"


def _log_text(n=40, idle=10):
    rows = ["t,x,y,alpha,f,gamma,phase"]
    for k in range(n):
        phase = "idle" if k < idle else "learn"
        rows.append(f"{k / 30},{k * 0.5},{k * 0.1},{(k % 12) * 0.5 - 3},{0 if phase == 'idle' else 10},1.5708,{phase}")
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize(
    "mutate, fragments",
    [
        (lambda t: t.replace(",idle", ",baseline"), ["no idle rows"]),
        (lambda t: t.replace("0.5,0.1,", "nan,0.1,", 1), ["row 3", "column 'x'", "not a finite number"]),
        (lambda t: t.replace("\n0.1,", "\n0.01,", 1), ["does not increase"]),
        (lambda t: t.replace("t,x,y,alpha,f,gamma,phase", "t,x,y,alpha,f,phase").replace(",1.5708,", ","), ["missing column(s) gamma"]),
        (lambda t: t.replace("0.5,0.1,", "0.5,oops,", 1), ["row 3", "column 'y'", "not a number"]),
    ],
)
def test_bad_logs_give_one_line_error_and_write_nothing(tmp_path, mutate, fragments):
    log = tmp_path / "bad.csv"
    log.write_text(mutate(_log_text()))
    model = tmp_path / "m.json"
    r = ubot("train", log, "-o", model, check=False)
    assert_one_line_error(r, str(log), *fragments)
    assert not model.exists() and not list(tmp_path.glob(".*tmp"))


def test_missing_and_corrupt_model_files(tmp_path):
    r = ubot("solve", tmp_path / "none.json", "--vd", 1, 2, check=False)
    assert_one_line_error(r, "none.json", "cannot read model file")
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "ubot.mismatch-model", "version": 1, "a0_hat_um": ')
    r = ubot("solve", bad, "--vd", 1, 2, check=False)
    assert_one_line_error(r, "bad.json", "corrupt model file")
    r = ubot("predict", bad, "--batch", bad, "-o", tmp_path / "o.csv", check=False)
    assert_one_line_error(r, "bad.json")
    assert not (tmp_path / "o.csv").exists()


def test_bad_batch_input_names_file_and_row(tmp_path, model_file):
    batch = tmp_path / "vd.csv"
    batch.write_text("vx_des,vy_des\n1,2\n3,x\n")
    out = tmp_path / "o.csv"
    r = ubot("solve", model_file, "--batch", batch, "-o", out, check=False)
    assert_one_line_error(r, "vd.csv", "row 3", "vy_des")
    assert not out.exists()


def test_free_f_solve_needs_several_learning_frequencies(tmp_path, model_file):
    r = ubot("solve", model_file, "--vd", 10, 5, "--free-f", check=False)
    assert_one_line_error(r, "more than one frequency")


@pytest.mark.slow
def test_free_f_batch_writes_alpha_and_f(tmp_path):
    log = tmp_path / "multi.csv"
    ubot("simulate", "-o", log, "--learn-steps", 800, "--f-values", 6, 9, 12)
    model = tmp_path / "m.json"
    ubot("train", log, "-o", model)
    batch = tmp_path / "vd.csv"
    batch.write_text("vx_des,vy_des\n20,-5\n0,30\n")
    out = tmp_path / "o.csv"
    ubot("solve", model, "--batch", batch, "-o", out, "--free-f")
    lines = out.read_text().splitlines()
    assert lines[0] == "vx_des,vy_des,alpha,f"
    f = [float(x.split(",")[3]) for x in lines[1:]]
    assert all(6.0 <= v <= 12.0 for v in f)
    # κ with free f: the penalised (α, f), as the solver gives it
    out_k = tmp_path / "ok.csv"
    ubot("solve", model, "--batch", batch, "-o", out_k, "--free-f", "--kappa", 30)
    from ubot.control import FreeFrequencySolver
    from ubot.learn import MismatchModel

    a, fk = FreeFrequencySolver(MismatchModel.load(model), 6.0, 12.0, kappa=30.0).solve([[20.0, -5.0], [0.0, 30.0]])
    rows = [[float(v) for v in x.split(",")] for x in out_k.read_text().splitlines()[1:]]
    np.testing.assert_allclose([r[2] for r in rows], a, atol=1e-9)
    np.testing.assert_allclose([r[3] for r in rows], fk, atol=1e-9)
