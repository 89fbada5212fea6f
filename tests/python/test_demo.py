"""The main job: the paper's in-silico experiment writes its report, and corrected wins."""
import json
import subprocess
import sys

import pytest

from ubot import demo


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    metrics = demo.run(out_dir=str(out), trials=12, progress=False)
    return out, metrics


@pytest.mark.slow
def test_report_folder_holds_everything(demo_run):
    out, metrics = demo_run
    for name in ("trajectories.png", "gp_error.png", "cumulative_drift.png", "metrics.json", "report.html", "model.json", "learn_log.csv"):
        assert (out / name).stat().st_size > 0, name
    html = (out / "report.html").read_text()
    for fig in ("trajectories.png", "gp_error.png", "cumulative_drift.png"):
        assert fig in html
    assert json.loads((out / "metrics.json").read_text())["table"] == metrics["table"]


@pytest.mark.slow
def test_corrected_beats_baseline(demo_run):
    table = demo_run[1]["table"]
    assert table["final_position_error_um"]["corrected"] < table["final_position_error_um"]["baseline"]
    assert table["median_vx_error_um_s"]["corrected"] < table["median_vx_error_um_s"]["baseline"]
    base = table["median_vx_error_um_s"]["baseline"] + table["median_vy_error_um_s"]["baseline"]
    corr = table["median_vx_error_um_s"]["corrected"] + table["median_vy_error_um_s"]["corrected"]
    assert corr < base


@pytest.mark.slow
def test_cli_demo_prints_the_table(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "demo", "--out", str(tmp_path), "--trials", "2",
                        "--learn-steps", "300", "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "Final position error" in r.stdout and "Improvement" in r.stdout
    assert (tmp_path / "report.html").exists()
