"""`ubot run --twin` with debris that looks like the bot dropped onto its path (issue 17):
no command is ever sent from a swapped track.

The twin's microscope drops a piece of debris of the bot's size and contrast 1.6 D ahead
of the bot (0.35 D to its side) 0.5 s into a closed-loop line; the bot rolls into it.
While the two are one blob the tracker has no trustworthy centre: the coils go off (rows
of phase ``lost``, f = 0) and, as the bot then stays against the debris, the run stops
after ``lost_frames_max`` such frames, coils off.  Every row that carried a command was
computed from the bot's own position (the twin logs the truth beside it).
"""
import json
import subprocess
import sys

import numpy as np

from ubot.io import runlog

BOT_D_UM = 24.0


def test_debris_on_the_path_never_steers_from_a_swapped_track(fw_build, tmp_path):
    out = tmp_path / "debris"
    r = subprocess.run([sys.executable, "-m", "ubot.cli", "run", "follow", "--twin", "--path", "line",
                        "--path-size-um", "120", "--feedback-gain-per-s", "2", "--twin-debris-at-s", "0.5",
                        "--lost-frames-max", "10", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    rep = json.loads((out / "report.json").read_text())
    log = runlog.read(out / "run_log.csv")
    debris = np.array([rep["twin_debris"]["x_um"], rep["twin_debris"]["y_um"]])
    true = np.column_stack([log.extra["x_true"], log.extra["y_true"]])
    # the bot did reach the debris: the two touched, a swap was possible
    assert np.min(np.linalg.norm(true - debris, axis=1)) < 1.05 * BOT_D_UM
    # every command came from the bot's own position, never from the debris
    sent = log.f > 0
    assert sent.any()
    err = np.linalg.norm(log.positions_um - true, axis=1)
    assert err[sent].max() < 0.2 * BOT_D_UM
    assert np.all(log.extra["tracked"][sent] == 1)
    # while the tracker did not have the bot the coils were off, each such frame logged
    lost = log.phase == "lost"
    assert lost.sum() >= 10 and np.all(log.f[lost] == 0) and np.all(log.extra["tracked"][lost] == 0)
    # the run stopped on the lost bot (configurable), with the coils off
    if r.returncode != 0:
        assert r.returncode == 1 and "lost the bot" in r.stderr, r.stderr
    assert rep["coils_off"]["coils_on_at_end"] is False
