import numpy as np
import pytest

from ubot.io import runlog


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = "t,x,y,alpha,f,gamma,phase\n0,0,0,0,0,1.57,idle\n0.1,1,1,0.5,10,1.57,learn\n0.2,2,2,0.5,10,1.57,learn\n"


def test_round_trip_keeps_every_column(tmp_path):
    log = runlog.read(_write(tmp_path, GOOD.replace("phase\n", "phase,vx_des\n").replace("idle\n", "idle,1\n").replace("learn\n", "learn,2\n")))
    out = tmp_path / "out.csv"
    runlog.write(out, log)
    back = runlog.read(out)
    np.testing.assert_array_equal(back.t, log.t)
    np.testing.assert_array_equal(back.extra["vx_des"], [1, 2, 2])
    assert list(back.phase) == ["idle", "learn", "learn"]
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "text, message",
    [
        (GOOD.replace("0.1,1,1", "0.1,nan,1"), r"row 3: column 'x' is not a finite number"),
        (GOOD.replace("0.2,2,2", "0.05,2,2"), r"row 4: time 0.05 s does not increase"),
        (GOOD.replace(",gamma", ""), r"row 1: missing column\(s\) gamma"),
        (GOOD.replace("0.1,1,1,0.5", "0.1,1,abc,0.5"), r"row 3: column 'y' is not a number \('abc'\)"),
        (GOOD.replace("0.1,1,1,0.5,10,1.57,learn", "0.1,1,1,0.5,10,1.57"), r"row 3: has 6 fields"),
        ("", r"row 1: empty file"),
    ],
)
def test_bad_logs_name_file_row_and_problem(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(runlog.RunLogError, match=message) as e:
        runlog.read(p)
    assert str(p) in str(e.value)
    assert "\n" not in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(runlog.RunLogError, match="cannot open"):
        runlog.read(tmp_path / "nope.csv")


def test_write_refuses_invalid_log_and_leaves_old_file(tmp_path):
    out = tmp_path / "keep.csv"
    out.write_text("old\n")
    bad = runlog.RunLog(t=np.array([0.0, 0.0]), x=np.zeros(2), y=np.zeros(2), alpha=np.zeros(2), f=np.zeros(2),
                        gamma=np.zeros(2), phase=np.array(["run", "run"], dtype=object))
    with pytest.raises(runlog.RunLogError):
        runlog.write(out, bad)
    assert out.read_text() == "old\n"
