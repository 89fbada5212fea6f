"""``ubot run``'s session when the tracker does not have the bot: coils off, one ``lost``
row per frame, the run stopped after ``lost_frames_max`` (rendered frames, a recording
link in place of the serial port)."""
import numpy as np
import pytest

from ubot.io import runlog
from ubot.loop.commander import Commander
from ubot.loop.session import EXTRA_COLUMNS, Session, SessionSettings, TrackingLost
from ubot.vision.calibration import Calibration
from ubot.vision.detect import TrackerConfig
from ubot.vision.render import RenderConfig, render_frame
from ubot.vision.sources import Frame
from ubot.vision.tracker import Tracker

D = 40.0


class RecordingLink:
    """What the commander writes, frame by frame (no firmware: nothing answers)."""

    port_name = "recording"

    def __init__(self):
        self.sent = []

    def send(self, name, payload=b""):
        self.sent.append(name)
        return len(self.sent)

    def poll(self):
        return []


class Frames:
    name = "rendered"

    def __init__(self, positions):
        self.cfg = RenderConfig(width=400, height=300, diameter_px=D, n_particles=0)
        self.positions, self.k, self.rng = positions, 0, np.random.default_rng(0)

    def next(self):
        p = self.positions[self.k]
        self.k += 1
        return Frame(self.k / 30.0, render_frame([p], self.rng, self.cfg))


def _session(tmp_path, positions, lost_frames_max=5, lost_total_max=None):
    link = RecordingLink()
    log = runlog.RunLogAppender(tmp_path / "run_log.csv", extra=EXTRA_COLUMNS)
    settings = SessionSettings(gamma_rad=1.57, lost_frames_max=lost_frames_max, lost_total_max=lost_total_max,
                               a0_um=3.0)
    s = Session(Frames(positions), Tracker(TrackerConfig(diameter_px=D, polarity="dark")), Calibration(0.5),
                Commander(link, timeout_s=1e9, amplitude=0.5), log, settings)
    return s, link, log


def test_lost_bot_turns_the_coils_off_and_logs_each_frame(tmp_path):
    pos = [(150.0 + k, 150.0) for k in range(8)] + [(np.nan, np.nan)] * 3 + [(162.0 + k, 150.0) for k in range(10)]
    s, link, log = _session(tmp_path, pos)
    s.grab()
    for _ in range(12):
        s.act("follow", 0.0, 10.0)
    log.close()
    rows = runlog.read(tmp_path / "run_log.csv")
    lost = rows.phase == "lost"
    assert lost.sum() == 3 and np.all(rows.f[lost] == 0) and np.all(rows.extra["tracked"][lost] == 0)
    assert np.all(rows.extra["tracked"][~lost] == 1)
    # the commands: a field per tracked frame, OFF in each frame without the bot
    k = int(np.flatnonzero(lost)[0])
    assert link.sent[k : k + 3] == ["OFF"] * 3 and link.sent[k - 1] == "SET_FIELD" and link.sent[k + 3] == "SET_FIELD"
    assert s.lost_frames == 3


@pytest.mark.parametrize("limit", ["in_a_row", "in_all"])
def test_run_stops_after_the_configured_lost_frames(tmp_path, limit):
    gap = [(np.nan, np.nan)] * 4
    pos = [(150.0, 150.0)] * 3 + gap + [(150.0, 150.0)] * 3 + gap + [(150.0, 150.0)] * 5
    s, link, _ = _session(tmp_path, pos, lost_frames_max=3 if limit == "in_a_row" else 10,
                          lost_total_max=None if limit == "in_a_row" else 6)
    s.grab()
    with pytest.raises(TrackingLost, match="lost the bot"):
        for _ in range(20):
            s.act("follow", 0.0, 0.0)
    assert link.sent[-1] == "OFF"
