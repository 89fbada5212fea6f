"""Issue #15, one test per convention (the Gymnasium rows are in test_sim.py, the wheel's in
test_wheel.py): export to the lab's workbook and to Parquet, TOML on Python 3.10, the CMake
hint for a missing dependency, typing, and the report a scientist would publish."""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ubot import cli
from ubot.io import runlog
from ubot.vision import recordings

REPO = Path(__file__).resolve().parents[2]


def test_export_to_the_lab_workbook_imports_back(tmp_path, log_file, capsys):
    out = tmp_path / "lab.xlsx"
    assert cli.main(["export", str(log_file), "-o", str(out), "--objective", "4"]) == 0
    orig = runlog.read(log_file)
    back = recordings.import_robot(out, 1, objective=4).log
    assert len(back) == len(orig)
    np.testing.assert_allclose(back.t, orig.t - orig.t[0], atol=1e-9)
    for k in ("alpha", "f", "gamma"):
        np.testing.assert_allclose(getattr(back, k), getattr(orig, k))
    shift = back.positions_um[0] - orig.positions_um[0]
    np.testing.assert_allclose(back.positions_um - shift, orig.positions_um, atol=1e-9)
    assert list(back.phase) == list(np.where(orig.f > 0, "learn", "idle"))  # the lab's file has no phase
    # the lab's own velocity columns agree with the positions at the lab's 4x scale
    r = recordings.import_robot(out, 1)  # scale inferred from 'Vel', as for a real workbook
    assert r.px_per_um == pytest.approx(4 * 0.28985, rel=1e-9) and "inferred" in r.scale_source
    assert cli.main(["export", str(log_file), "-o", str(out), "--objective", "4"]) == 2  # never overwritten
    assert cli.main(["export", str(log_file), "-o", str(tmp_path / "lab2.xlsx")]) == 2  # a workbook needs a scale


def test_export_to_parquet_keeps_every_column_and_the_units(tmp_path, log_file):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "run.parquet"
    assert cli.main(["export", str(log_file), "-o", str(out)]) == 0
    table = pq.read_table(out)
    orig = runlog.read(log_file)
    assert table.column_names == list(orig.columns())
    np.testing.assert_array_equal(np.asarray(table.column("x")), orig.x)
    assert list(table.column("phase").to_pylist()) == list(orig.phase)
    assert b"ubot.units" in table.schema.metadata


def test_toml_settings_load_without_tomllib(tmp_path):
    """Python 3.10 has no tomllib: ubot then reads TOML with tomli (its dependency there)."""
    pytest.importorskip("tomli")
    cfg = tmp_path / "lab.toml"
    cfg.write_text('twin = true\nf_hz = 12.5\nmode = "follow"\n')
    code = ("import sys; sys.modules['tomllib'] = None\n"
            "from ubot.loop.config import resolve\n"
            f"c = resolve({str(cfg)!r})\nassert c.rig.f_hz == 12.5 and c.twin is not None, c\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = (REPO / "pyproject.toml").read_text()
    assert re.search(r"tomli>=[\d.]+; python_version < '3.11'", text)


@pytest.mark.skipif(not shutil.which("cmake"), reason="cmake not on PATH")
def test_a_missing_eigen_names_the_debian_package(tmp_path):
    cmake = shutil.which("cmake", path=str(Path(sys.executable).parent)) or shutil.which("cmake")
    r = subprocess.run([cmake, "-S", str(REPO), "-B", str(tmp_path / "b"), "-DCMAKE_DISABLE_FIND_PACKAGE_Eigen3=TRUE"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    assert "Eigen3 not found. On Debian/Ubuntu: sudo apt-get install libeigen3-dev" in " ".join(r.stderr.split())


def test_the_package_is_typed():
    import ubot

    pkg = Path(ubot.__file__).parent
    assert (pkg / "py.typed").is_file() and (pkg / "_core.pyi").is_file()


@pytest.mark.slow
def test_the_report_has_every_figure_a_header_and_table_one_with_its_spread(tmp_path):
    from ubot import demo
    from ubot.experiment.report import DEMO_FIGURES

    m = demo.run(out_dir=str(tmp_path), trials=4, learn_steps=600, run_steps=90, progress=False)
    page = (tmp_path / "report.html").read_text()
    for name in DEMO_FIGURES:
        f = m["figures"][name]
        assert (tmp_path / f).stat().st_size > 10_000 and f'src="{f}"' in page, name
    assert m["figures"]["cumulative_drift"] == "cumulative_drift.png" and not (tmp_path / "drift.png").exists()
    import ubot

    assert f"ubot {ubot.__version__}" in page and "commit <code>" in page and "Settings" in page
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", page)
    for pct in ("43 %", "40 %", "23 %"):  # the paper's in situ improvements beside ours
        assert pct in page
    row = m["table"]["median_vx_error_um_s"]
    assert row["baseline_spread"]["sd"] > 0 and row["baseline_spread"]["ci95"][0] < row["baseline"]
    assert row["oracle"] <= row["baseline"]  # the ceiling is the true plant's best command
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["build"]["version"] == ubot.__version__
