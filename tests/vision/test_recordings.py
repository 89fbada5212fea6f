"""Importer of the lab's tracking workbooks: both column styles, errors, real files."""
import numpy as np
import pandas as pd
import pytest

from ubot import cli, learn
from ubot.io import runlog
from ubot.vision import recordings


def _workbook(path, n=120, new_style=False, objective=10.0, nan_rows=(), stuck_rows=(), times_as_stamp=False,
              um2pixel=False, drop_sheet=None, drop_col=None, seed=0):
    """A small synthetic workbook written like the lab software (``Vel`` a 15-frame difference)."""
    rng = np.random.default_rng(seed)
    dur = 0.042 + 0.002 * rng.standard_normal(n)
    t = np.cumsum(dur)
    f = np.where(np.arange(n) < 30, 0.0, 10.0)
    alpha = np.where(np.arange(n) < 70, 0.5, -2.0)
    s = 0.28985 * objective  # px/µm
    v_um = 3.0 * f[:, None] * np.column_stack([np.cos(alpha), np.sin(alpha)])  # µm/s, y up
    p_um = np.cumsum(v_um * dur[:, None], axis=0) + [100.0, -200.0]
    px, py = p_um[:, 0] * s, -p_um[:, 1] * s  # image px, y down
    lag = 15
    vx, vy = np.zeros(n), np.zeros(n)
    vx[lag:] = (px[lag:] - px[:-lag]) / (t[lag:] - t[:-lag]) / s
    vy[lag:] = (py[lag:] - py[:-lag]) / (t[lag:] - t[:-lag]) / s
    px, py = px.copy(), py.copy()
    for r in nan_rows:
        px[r] = np.nan
    stuck = np.zeros(n, int)
    stuck[list(stuck_rows)] = 1
    frame = np.arange(500, 500 + n)
    field = pd.DataFrame({"Frame": frame, "Bx": 0, "By": 0, "Bz": 0, "Alpha": alpha, "Gamma": np.pi / 2,
                          "Rolling Frequency": f, "Psi": np.pi / 2, "Gradient?": 0, "Acoustic Frequency": 0})
    names = (("Time(s)", "Pos X (px)", "Pos Y (px)", "Vel X (um/s)", "Vel Y (um/s)") if new_style
             else ("Times", "Pos X", "Pos Y", "Vel X", "Vel Y"))
    robot = pd.DataFrame({"Frame": frame, names[0]: t - t[0] if times_as_stamp else dur, names[1]: px,
                          names[2]: py, names[3]: vx, names[4]: vy, "Vel Mag": np.hypot(vx, vy), "Stuck?": stuck})
    if um2pixel:
        robot["um2pixel"] = s
    if drop_col:
        robot = robot.drop(columns=[drop_col])
    sheets = {"Magnetic Field Actions": field, "Robot 1": robot, "Robot 2": robot.assign(**{names[1]: px + 50})}
    if drop_sheet:
        sheets.pop(drop_sheet)
    with pd.ExcelWriter(path, engine="openpyxl") as xw:
        for k, v in sheets.items():
            v.to_excel(xw, sheet_name=k, index=False)
    return dict(t=t - t[0], p_um=p_um, f=f, alpha=alpha, s=s)


@pytest.mark.parametrize("new_style", [False, True])
def test_import_both_column_styles(tmp_path, new_style):
    wb = tmp_path / "w.xlsx"
    truth = _workbook(wb, new_style=new_style, nan_rows=[40, 41], stuck_rows=[80],
                      times_as_stamp=new_style)
    r = recordings.import_robot(wb, 1)
    log = r.log
    assert r.px_per_um == pytest.approx(truth["s"]) and "inferred" in r.scale_source
    assert r.rows_dropped == 2 and len(log) == 118
    keep = np.setdiff1d(np.arange(120), [40, 41])
    # With durations the first frame is t = 0 and t advances by each row's duration.
    assert np.allclose(log.t, truth["t"][keep] - truth["t"][0], atol=1e-9)
    assert np.allclose(log.positions_um, truth["p_um"][keep], atol=1e-6)  # y flipped back up
    assert np.all(np.diff(log.t) > 0)
    assert list(np.unique(log.phase)) == ["idle", "learn", "stuck"]
    assert np.all(log.phase[log.f == 0] == "idle")
    assert log.extra["stuck"].sum() == 1 and log.extra["frame"][0] == 500


def test_scale_given_or_from_um2pixel(tmp_path):
    wb = tmp_path / "w.xlsx"
    truth = _workbook(wb, objective=4.0, um2pixel=True)
    assert recordings.import_robot(wb, 2).scale_source == "um2pixel column"
    r = recordings.import_robot(wb, 1, objective=4)
    assert r.scale_source == "given" and r.px_per_um == pytest.approx(truth["s"])
    r = recordings.import_robot(wb, 1, um_per_px=0.5)
    assert r.px_per_um == 2.0


def test_cli_imports_every_robot(tmp_path, capsys):
    wb = tmp_path / "w.xlsx"
    _workbook(wb)
    cli.main(["import-xlsx", str(wb), "--all", "-o", str(tmp_path / "run_{robot}.csv")])
    out = capsys.readouterr().out
    assert "pixel scale 2.8985 px/um" in out and "inferred" in out
    a, b = runlog.read(tmp_path / "run_1.csv"), runlog.read(tmp_path / "run_2.csv")
    assert np.allclose(b.x - a.x, 50 / 2.8985)


@pytest.mark.parametrize(
    "kind, expect",
    [
        ("no_sheet", "missing sheet 'Magnetic Field Actions'"),
        ("no_robot", "missing sheet 'Robot 7'"),
        ("no_column", "sheet 'Robot 1': missing column 'Pos Y'"),
        ("corrupt", "not a readable .xlsx workbook"),
        ("text_cell", "sheet 'Robot 1': row 6: column 'Pos X' is not a number"),
        ("absent", "no such file"),
    ],
)
def test_bad_workbooks_one_line_error(tmp_path, capsys, kind, expect):
    wb = tmp_path / "w.xlsx"
    robot = "1"
    if kind == "no_sheet":
        _workbook(wb, drop_sheet="Magnetic Field Actions")
    elif kind == "no_robot":
        _workbook(wb)
        robot = "7"
    elif kind == "no_column":
        _workbook(wb, drop_col="Pos Y")
    elif kind == "corrupt":
        _workbook(wb)
        data = wb.read_bytes()
        wb.write_bytes(data[: len(data) // 2])
    elif kind == "text_cell":
        _workbook(wb)
        sheets = pd.read_excel(wb, sheet_name=None)
        sheets["Robot 1"]["Pos X"] = sheets["Robot 1"]["Pos X"].astype(object)
        sheets["Robot 1"].loc[4, "Pos X"] = "lost"
        with pd.ExcelWriter(wb, engine="openpyxl") as xw:
            for k, v in sheets.items():
                v.to_excel(xw, sheet_name=k, index=False)
    out = tmp_path / "log.csv"
    assert cli.main(["import-xlsx", str(wb), "--robot", robot, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ubot import-xlsx: error: ")
    assert expect in err[0] and "w.xlsx" in err[0]
    assert not out.exists()


# ----------------------------------------------------------------------------- real files
def _heading_deviation(log):
    v = learn.estimate_velocity(log, span=5)
    ok = (log.phase == "learn") & np.isfinite(v).all(1) & (np.hypot(v[:, 0], v[:, 1]) > 5)
    d = np.angle(np.exp(1j * (np.arctan2(v[ok, 1], v[ok, 0]) - log.alpha[ok])))
    return float(np.median(np.abs(d)))


def test_real_sweep_every_robot(sweep_results):
    assert [r.robot for r in sweep_results] == [1, 2, 3, 4]
    for r in sweep_results:
        assert r.px_per_um == pytest.approx(0.28985 * 4)  # 4x objective, inferred
        assert r.px_per_um_raw == pytest.approx(1.159, rel=0.02)
        assert len(r.log) == 4476 and r.rows_dropped == 0
        assert (r.log.phase == "idle").sum() > 500 and (r.log.phase == "learn").sum() > 3000
        assert set(np.unique(r.log.f)) == set(range(23))
        assert _heading_deviation(r.log) < 0.35  # with y up the bots roll along alpha


def test_real_f12(f12_results):
    (r,) = f12_results
    assert r.px_per_um == pytest.approx(0.28985 * 10)
    assert len(r.log) == 909 and set(np.unique(r.log.f)) == {0.0, 12.0}
    assert _heading_deviation(r.log) < 0.35
