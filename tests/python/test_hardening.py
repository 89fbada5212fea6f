"""Issue #13, the host-side items: each test fails on 28b7c70 and passes now.

(1) ports that are not devices are refused before anything is written; (3) a desired
velocity beyond reach gets a warning; (4) outputs are never overwritten unasked, stale
temporary files are cleaned; (5) physical range checks name the row, with no numpy
warnings; (6) a byte-order mark is accepted everywhere; (7) one line, naming the problem.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ubot import cli
from ubot.io import runlog
from ubot.io.files import OutputExistsError, atomic_write_text

GOOD_LOG = ("t,x,y,alpha,f,gamma,phase\n" + "".join(f"{0.1 * k:g},{0.3 * k:g},0,0,0,1.5708,idle\n" for k in range(5)))


def _run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


# ------------------------------------------------------------------ (1) ports

@pytest.mark.parametrize("argv", [["firmware", "ping", "{f}"], ["run", "follow", "--port", "{f}", "--camera", "0",
                                                                 "--out", "{d}/run"]])
def test_a_regular_file_is_refused_as_a_port_and_left_untouched(tmp_path, capsys, argv):
    f = tmp_path / "r.csv"
    f.write_text("t,vx_des,vy_des\n0,3,4\n")
    before = f.read_bytes()
    code, _, err = _run([a.format(f=f, d=tmp_path) for a in argv], capsys)
    assert code == 2 and len(err) == 1 and "not a serial port" in err[0] and "r.csv" in err[0]
    assert f.read_bytes() == before and not (tmp_path / "run").exists()


# ------------------------------------------------------------------ (3) reach

def test_solve_warns_when_the_desired_velocity_is_out_of_reach(model_file, capsys):
    code, out, err = _run(["solve", model_file, "--vd", "5", "0"], capsys)
    assert code == 0 and len(err) == 1 and "warning" in err[0] and "beyond what the model reaches" in err[0]
    res = json.loads(out)
    code, _, err = _run(["solve", model_file, "--vd", *map(str, res["v_pred_um_s"])], capsys)
    assert code == 0 and err == []  # a velocity the model reaches: no warning


# ------------------------------------------------------------------ (4) outputs

@pytest.mark.parametrize("cmd", ["train", "solve", "predict", "simulate", "import-xlsx", "render", "track"])
def test_outputs_are_not_overwritten_unless_forced(tmp_path, capsys, cmd, model_file, log_file, real_path):
    out = tmp_path / ("out.avi" if cmd == "render" else "out.json" if cmd == "train" else "out.csv")
    out.write_text("precious\n")
    batch = tmp_path / "b.csv"
    batch.write_text("vx_des,vy_des,alpha,f\n3,4,0.5,10\n")
    video = tmp_path / "v.avi"
    argv = {
        "train": ["train", log_file, "-o", out],
        "solve": ["solve", model_file, "--batch", batch, "-o", out],
        "predict": ["predict", model_file, "--batch", batch, "-o", out],
        "simulate": ["simulate", "-o", out, "--idle-steps", "3", "--learn-steps", "0"],
        "import-xlsx": ["import-xlsx", real_path("sphere20um_f12_1bot.xlsx"), "-o", out] if cmd == "import-xlsx" else [],
        "render": ["render", out, "--frames", "2", "--width", "96", "--height", "64", "--diameter-px", "12", "--bots", "1"],
        "track": ["track", video, "-o", out],
    }[cmd]
    if cmd == "track":
        assert cli.main(["render", str(video), "--frames", "3", "--width", "160", "--height", "120", "--bots", "1",
                         "--diameter-px", "20"]) == 0
        capsys.readouterr()
    code, _, err = _run(argv, capsys)
    assert code == 2 and len(err) == 1 and "exists already" in err[0] and "--force" in err[0]
    assert out.read_text() == "precious\n"
    code, _, err = _run(argv + ["--force"], capsys)
    assert code == 0 and out.read_bytes() != b"precious\n"


def test_a_file_that_appears_while_writing_is_not_replaced(tmp_path):
    p = tmp_path / "m.json"
    p.write_text("theirs")
    with pytest.raises(OutputExistsError):
        atomic_write_text(p, "mine", overwrite=False)
    assert p.read_text() == "theirs" and os.listdir(tmp_path) == ["m.json"]


def test_a_stale_temporary_file_of_a_killed_writer_is_removed_by_the_next_write(tmp_path, log_file):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".m.json.{int(dead.stdout)}.x1y2z3.tmp"
    stale.write_text("{half a model")
    mine = tmp_path / f".m.json.{os.getpid()}.abcdef.tmp"  # this process: never touched
    mine.write_text("in progress")
    assert cli.main(["train", str(log_file), "-o", str(tmp_path / "m.json")]) == 0
    assert not stale.exists() and mine.exists()


@pytest.mark.slow
def test_kill_9_during_train_leaves_nothing_behind_the_next_write_keeps(tmp_path, log_file):
    """SIGKILL at any moment of `ubot train -o`: the model file is whole or absent, and any
    temporary file left is cleaned by the next write."""
    out = tmp_path / "m.json"
    p = subprocess.Popen([sys.executable, "-m", "ubot.cli", "train", str(log_file), "-o", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import time

    deadline = time.monotonic() + 120
    while not any(n.endswith(".tmp") for n in os.listdir(tmp_path)) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    p.kill()
    p.wait()
    if out.exists():
        json.loads(out.read_text())  # whole, never half
    assert cli.main(["train", str(log_file), "-o", str(tmp_path / "m2.json")]) == 0
    assert cli.main(["train", str(log_file), "-o", str(out), "--force"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["m.json", "m2.json"]


# ------------------------------------------------------------------ (5) ranges

@pytest.mark.parametrize("col, value, fragment", [
    ("x", "1e300", "column 'x' = 1e+300 µm is outside"),
    ("x", "1e308", "column 'x' = 1e+308 µm is outside"),
    ("f", "1e12", "column 'f' = 1e+12 Hz is outside"),
    ("alpha", "1e20", "column 'alpha' = 1e+20 rad is outside"),
    ("gamma", "1e30", "column 'gamma' = 1e+30 rad is outside"),
])
def test_train_names_the_row_of_an_absurd_value_without_numpy_warnings(tmp_path, col, value, fragment):
    cols = GOOD_LOG.splitlines()[0].split(",")
    lines = GOOD_LOG.splitlines()
    row = lines[3].split(",")
    row[cols.index(col)] = value
    lines[3] = ",".join(row)
    p = tmp_path / "log.csv"
    p.write_text("\n".join(lines) + "\n")
    r = subprocess.run([sys.executable, "-W", "error", "-m", "ubot.cli", "train", str(p), "-o", str(tmp_path / "m.json")],
                       capture_output=True, text=True)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "row 4" in err[0] and fragment in err[0], r.stderr
    assert not (tmp_path / "m.json").exists()


# ------------------------------------------------------------------ (6) BOM

def test_a_byte_order_mark_is_accepted_by_every_reader(tmp_path, capsys, model_file, log_file):
    bom = b"\xef\xbb\xbf"
    log = tmp_path / "log.csv"
    log.write_bytes(bom + log_file.read_bytes())
    model = tmp_path / "m.json"
    model.write_bytes(bom + model_file.read_bytes())
    batch = tmp_path / "b.csv"
    batch.write_bytes(bom + b"vx_des,vy_des\n3,4\n")
    assert runlog.read(log).t.size == runlog.read(log_file).t.size
    code, _, err = _run(["solve", model, "--batch", batch, "-o", tmp_path / "o.csv"], capsys)
    assert code == 0, err
    code, _, err = _run(["solve", model, "--vd", "3", "4"], capsys)
    assert code == 0


# ------------------------------------------------------------------ (7) one line

def test_argument_errors_are_one_line(tmp_path, capsys, real_path):
    with pytest.raises(SystemExit) as e:
        cli.main(["import-xlsx", str(real_path("sphere20um_f12_1bot.xlsx")), "--objective", "0", "-o", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "--objective" in err[0]


def test_a_file_that_is_not_a_video_gives_one_line_and_no_ffmpeg_text(tmp_path):
    p = tmp_path / "notvideo.mp4"
    p.write_bytes(b"\x00\x00\x00\x18ftypisom" + bytes(range(256)) * 8)
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "track", str(p), "-o", str(tmp_path / "t.csv")],
                       capture_output=True, text=True)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "notvideo.mp4" in err[0] and "moov" not in r.stderr, r.stderr


def test_a_negative_rolling_frequency_is_named(tmp_path, capsys):
    import pandas as pd

    wb = tmp_path / "w.xlsx"
    n = 30
    with pd.ExcelWriter(wb) as xw:
        pd.DataFrame({"Frame": range(n), "Alpha": np.zeros(n), "Gamma": np.full(n, 1.57),
                      "Rolling Frequency": np.full(n, -3.0)}).to_excel(xw, sheet_name="Magnetic Field Actions", index=False)
        pd.DataFrame({"Frame": range(n), "Times": np.full(n, 0.04), "Pos X": np.arange(n) * 2.0,
                      "Pos Y": np.zeros(n)}).to_excel(xw, sheet_name="Robot 1", index=False)
    code, _, err = _run(["import-xlsx", wb, "--objective", "4", "-o", tmp_path / "x.csv"], capsys)
    assert code == 2 and len(err) == 1 and "'Rolling Frequency' is negative" in err[0] and "row 2" in err[0]
