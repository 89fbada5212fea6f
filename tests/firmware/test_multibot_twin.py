"""`ubot run goals --twin --bots 2`: the real firmware in simavr drives two bots of one
simulated rig; their models are learned in the run; the cases reach their goals.

``make test`` runs one case (a learning sweep, then the shortest case: 5-10 min of wall time
on a loaded 2-core machine); ``UBOT_TWIN_ALL_CASES=1`` runs all three (10-20 min), as
issue #16's Done-when measures.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ubot.io import multilog, runlog

pytestmark = pytest.mark.slow


CASES = ["0,0,60,-80\n0,1,-70,50\n", "1,0,-50,40\n1,1,60,60\n", "2,0,-40,-60\n2,1,30,-90\n"]


def test_cases_reach_their_goals_through_the_firmware(fw_build, tmp_path):
    cases_run = CASES if os.environ.get("UBOT_TWIN_ALL_CASES") else CASES[2:]  # the last: the shortest (~10 s)
    goals = tmp_path / "goals.csv"
    goals.write_text("case,robot,dx_um,dy_um\n" + "".join(cases_run))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "run", "goals", "--twin", "--bots", "2", "--goals", goals,
                        "--learn-steps", "1200", "--out", out, "--quiet"], capture_output=True, text=True,
                       timeout=3600)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    cases = rep["goals"]["cases"]
    assert len(cases) == len(cases_run)
    for c in cases:  # every bot within 5 µm of its goal where it truly is (the plant's position)
        assert c["reached"] and max(c["final_true_error_um"]) < 5.0, c
    assert rep["coils_off"]["by"] == "host" and rep["coils_off"]["coils_on_at_end"] is False
    # identities kept: each bot's tracked position is its own true one all through the run
    bots = multilog.split(runlog.read(out / "run_log.csv"))
    for b in bots:
        err = np.hypot(b.x - b.extra["x_true"], b.y - b.extra["y_true"])
        assert np.median(err) < 0.1 and err.max() < 2.0
    for k in (0, 1):
        assert (out / f"model_robot{k}.json").is_file()
    assert (out / "goals.png").stat().st_size > 10_000
    assert "time to goal" in r.stdout and "final error per bot" in r.stdout
