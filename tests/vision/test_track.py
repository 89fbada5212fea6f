"""Tracker on rendered frames: accuracy, identities, lost state, sources, run logs."""
import cv2
import numpy as np
import pytest

from ubot import cli
from ubot.io import runlog
from ubot.vision import calibration, detect, render, sources, tracker, tracklog

D = 64.0
MID = render.RenderConfig(width=800, height=600, diameter_px=D)


def _track(frames, **kw):
    tr = tracker.Tracker(detect.TrackerConfig(**kw))
    return np.array([tr.update(f) for f in frames]), tr


@pytest.mark.parametrize("read_noise", [2.0, 5.0])
def test_localisation_error_at_realistic_noise(read_noise):
    # Full camera size, shot + read noise, vignetting, debris, free particles.
    cfg = render.RenderConfig(read_noise=read_noise)
    traj = render.random_walk_trajectory(25, 2, cfg, seed=11)
    scope = render.Microscope(cfg, seed=3)
    est, tr = _track(scope.frames(traj), n_bots=2, diameter_px=D)
    truth = traj[:, np.argsort(traj[0, :, 0])]  # ids are numbered left to right
    err = np.linalg.norm(est - truth, axis=2)
    assert np.isfinite(err).all()
    assert np.median(err) <= 0.2
    assert err.max() < 1.0


def test_diameter_and_polarity_found_automatically():
    cfg = render.RenderConfig(width=640, height=480, diameter_px=48.0, dark=False)
    traj = render.random_walk_trajectory(8, 1, cfg, seed=2)
    est, tr = _track(render.Microscope(cfg, seed=1).frames(traj))
    assert tr.polarity == "bright"
    assert tr.diameter_px == pytest.approx(48.0, rel=0.15)
    assert np.median(np.linalg.norm(est[:, 0] - traj[:, 0], axis=1)) < 0.3


@pytest.mark.parametrize("gap", [1.5, 2.0, 3.0])
def test_no_identity_swap_when_bots_pass_close(gap):
    # Centres pass within `gap` diameters (edges 0.5 D apart at 1.5).
    traj = render.crossing_trajectory(70, MID, min_gap_diameters=gap, speed_px=5.0)
    est, _ = _track(render.Microscope(MID, seed=5).frames(traj), n_bots=2, diameter_px=D)
    order = np.argsort(traj[0, :, 0])
    err = np.linalg.norm(est - traj[:, order], axis=2)
    assert np.isfinite(err).all()
    assert err.max() < 1.0  # a swap would be an error of > gap × D


def test_lost_state_instead_of_jump_to_debris():
    cfg = render.RenderConfig(width=640, height=480, diameter_px=D, n_particles=0)
    rng = np.random.default_rng(0)
    particle = np.array([[330.0, 300.0]])  # a smaller particle next to where the bot vanishes
    tr = tracker.Tracker(detect.TrackerConfig(n_bots=1, diameter_px=D))
    out = []
    for k in range(40):
        pos = np.array([[250.0 + 2 * k, 240.0]])
        if 12 <= k < 22:
            pos = np.full((1, 2), np.nan)  # the bot leaves focus / is hidden
        img = render.render_frame(pos, rng, cfg, particles_px=np.append(particle + [0, -0.5 * k], 0.45 * D))
        out.append(tr.update(img)[0])
    out = np.array(out)
    assert np.isfinite(out[:12]).all()
    assert np.isnan(out[12:22]).all()  # lost, not a jump
    assert np.isfinite(out[24:]).all()  # re-acquired
    assert np.linalg.norm(out[30] - [310.0, 240.0]) < 0.5


def test_full_frame_detection_finds_every_bot():
    cfg = render.RenderConfig()
    pos = np.array([[200.0, 300.0], [1500.0, 1200.0], [900.0, 700.0]])
    img = render.Microscope(cfg, seed=9).render(pos)
    blobs = detect.detect(img, D, "dark")
    got = np.array([[b.x, b.y] for b in blobs[:3]])
    for p in pos:
        assert np.min(np.linalg.norm(got - p, axis=1)) < 0.3


def test_video_to_runlog(tmp_path):
    cfg = render.RenderConfig(width=640, height=480, diameter_px=D)
    traj = render.random_walk_trajectory(30, 1, cfg, seed=4)
    video = tmp_path / "bot.avi"
    render.render_video(video, traj, fps=20.0, cfg=cfg, seed=1)
    out = tmp_path / "log.csv"
    s = 22.0 / D  # µm/px
    res, written = tracklog.track_to_logs(str(video), str(out), tracklog.TrackSettings(um_per_px=s))
    log = runlog.read(out)
    assert len(log) == 30 and np.allclose(np.diff(log.t), 0.05)
    assert set(log.phase) == {"run"} and np.all(log.alpha == 0) and np.all(log.f == 0)
    truth_um = calibration.Calibration(s).to_um(traj[:, 0])
    assert np.median(np.linalg.norm(log.positions_um - truth_um, axis=1)) < 0.1  # µm
    # y up: a bot moving down the image moves to smaller y in the log.
    assert np.allclose(log.y, -s * res.xy_px[:, 0, 1])
    # A wrong scale (expected diameter 44 px for 64 px bots) still finds the bot.
    res2, _ = tracklog.track_to_logs(str(video), str(tmp_path / "log2.csv"), tracklog.TrackSettings(um_per_px=0.5))
    assert res2.diameter_px == pytest.approx(D, rel=0.1) and res2.found_fraction()[0] == 1.0


def test_image_folder_commands_and_all_bots(tmp_path):
    cfg = render.RenderConfig(width=640, height=480, diameter_px=D)
    traj = render.random_walk_trajectory(12, 2, cfg, seed=8)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, img in enumerate(render.Microscope(cfg, seed=2).frames(traj)):
        cv2.imwrite(str(folder / f"f{k:04d}.png"), img)
    cmds = tmp_path / "cmd.csv"
    cmds.write_text("t,alpha,f,gamma,phase\n0.0,0,0,1.5708,idle\n0.25,1.0,10,1.5708,learn\n")
    with pytest.raises(detect.TrackError, match="frame rate"):
        tracklog.track_to_logs(str(folder), str(tmp_path / "x.csv"))
    _, written = tracklog.track_to_logs(str(folder), str(tmp_path / "log.csv"),
                                        tracklog.TrackSettings(fps=10, bots=2, robot=None, objective=10),
                                        commands=str(cmds))
    assert [p.name for p in written] == ["log_robot1.csv", "log_robot2.csv"]
    log = runlog.read(written[0])
    assert list(log.phase[:3]) == ["idle", "idle", "idle"] and log.phase[3] == "learn"
    assert log.f[2] == 0 and log.f[3] == 10 and log.alpha[3] == 1.0


@pytest.mark.parametrize("kind", ["missing", "not_video"])
def test_unreadable_video_one_line_error(tmp_path, capsys, kind):
    path = tmp_path / "broken.avi"
    if kind == "not_video":
        path.write_bytes(b"this is not a video\n" * 10)
    assert cli.main(["track", str(path), "-o", str(tmp_path / "log.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ubot track: error: ") and "broken.avi" in err[0]
    assert not (tmp_path / "log.csv").exists()


def test_particle_touching_the_bot_does_not_pull_it():
    cfg = render.RenderConfig(width=400, height=300, diameter_px=D, n_particles=0, n_debris=0)
    bot = np.array([200.3, 150.6])
    errs = []
    for k, angle in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False)):
        # A particle of 0.4 D overlapping the bot's edge, in eight directions.
        p = bot + 0.65 * D * np.array([np.cos(angle), np.sin(angle)])
        img = render.render_frame([bot], np.random.default_rng(k), cfg, particles_px=np.append(p, 0.4 * D))
        (b,) = [b for b in detect.region_blobs(img, bot, D, D, "dark", detect.TrackerConfig())]
        errs.append(np.hypot(b.x - bot[0], b.y - bot[1]))
    assert max(errs) < 0.5


def test_source_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(detect.TrackError, match="folder has no images"):
        sources.open_source(str(tmp_path / "empty"))
    with pytest.raises(detect.TrackError, match="camera 97: cannot be opened"):
        sources.open_source("97")
    bad = tmp_path / "cmd.csv"
    bad.write_text("t,alpha,f\n0,0,0\n")
    with pytest.raises(detect.TrackError, match="missing column"):
        tracklog.read_commands(bad)


def test_preview_video_and_its_refusals(tmp_path, capsys):
    cfg = render.RenderConfig(width=320, height=240, diameter_px=32.0)
    video = tmp_path / "bot.avi"
    render.render_video(video, render.random_walk_trajectory(12, 1, cfg, seed=3), fps=10.0, cfg=cfg, seed=1)
    pv = tmp_path / "preview.avi"
    assert cli.main(["track", str(video), "-o", str(tmp_path / "log.csv"), "--um-per-px", "0.7",
                     "--preview", str(pv)]) == 0
    cap = cv2.VideoCapture(str(pv))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    assert "preview: 12 frames" in capsys.readouterr().out
    before = video.read_bytes()
    assert cli.main(["track", str(video), "-o", str(tmp_path / "log2.csv"), "--preview", str(video)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "write over the video" in err[0]
    assert video.read_bytes() == before
    # an existing preview is kept unless --force
    assert cli.main(["track", str(video), "-o", str(tmp_path / "log3.csv"), "--preview", str(pv)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["track", str(video), "-o", str(tmp_path / "log3.csv"), "--preview", str(pv), "--force"]) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".preview")]  # no temporary left
