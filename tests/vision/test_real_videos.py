"""The tracker on the lab's real microscope videos (``../shared/data/real/video``; skipped
when absent), as ``ubot track VIDEO --objective 10 --bots 1 --dark`` runs it.

No ground truth comes with them; what is checked is what must hold whatever the truth:
* no step between consecutive tracked frames exceeds what the bot can roll in that
  time: ``160 µm/s × Δt + D/4`` (a0 ≤ 16 µm per turn, the largest in the lab's own
  recordings, at the videos' 10 Hz; D/4 = 5.5 µm for the centroid's wobble);
* the bot is tracked in ≥ 85 % of the frames in which it is in the frame (checked by
  eye: in ``rolling_mickey_10hz`` the bot followed leaves the frame at its bottom edge
  after frame 118; the others stay in the frame);
* in ``rolling_mickey_10hz`` the track never moves onto the other bot of the video, whose
  positions were marked by hand (the tracker before issue 17 ended on it: steps of 248
  and 210 µm).
"""
import numpy as np
import pytest

from ubot.vision import calibration, tracklog

pytestmark = pytest.mark.slow

D_UM = 22.0
VIDEOS = {  # name: frames in which the followed bot is in the frame (None: all)
    "rolling_mickey_10hz": range(0, 119),
    "rolling_ras_10hz": None,
    "rolling_4lob_10hz": None,
    "hematite_particles": None,
    "sphere_z": None,
}
# rolling_mickey_10hz: the other bot (it starts at (971, 387) px), marked by hand, frame: (x, y) px.
MICKEY_OTHER_BOT_PX = {362: (1210, 620), 500: (966, 620), 638: (1002, 580)}


@pytest.fixture(scope="module")
def tracked(real_path, tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            video = real_path(f"video/{name}.mp4")
            out = tmp_path_factory.mktemp(name) / "T.csv"
            res, _ = tracklog.track_to_logs(str(video), str(out),
                                            tracklog.TrackSettings(objective=10, bots=1, polarity="dark"))
            cache[name] = res
        return cache[name]

    return get


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_no_step_beyond_what_the_bot_can_roll(tracked, name):
    res = tracked(name)
    q = tracklog.track_quality(res, 0, calibration.Calibration.from_objective(10), tracklog.MAX_SPEED_UM_S, D_UM)
    assert q["steps_over_bound"] == 0, q


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_coverage_where_the_bot_is_in_the_frame(tracked, name):
    res = tracked(name)
    q = tracklog.track_quality(res, 0, calibration.Calibration.from_objective(10), tracklog.MAX_SPEED_UM_S, D_UM,
                               frames=VIDEOS[name])
    assert q["coverage"] >= 0.85, q


def test_mickey_track_never_jumps_to_the_other_bot(tracked):
    res = tracked("rolling_mickey_10hz")
    d_px = D_UM / calibration.Calibration.from_objective(10).um_per_px
    for frame, xy in MICKEY_OTHER_BOT_PX.items():
        p = res.xy_px[frame, 0]
        assert not (np.isfinite(p).all() and np.hypot(*(p - xy)) < 2 * d_px), (frame, p)
