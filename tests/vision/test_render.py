"""Synthetic microscope: determinism, geometry, video round trip."""
import numpy as np
import pytest

from ubot.vision import calibration, detect, render, sources


SMALL = render.RenderConfig(width=320, height=240, diameter_px=40.0, n_debris=10, n_particles=2)


def test_render_frame_deterministic_and_shaped():
    a = render.render_frame([[100.0, 120.0]], np.random.default_rng(3), SMALL)
    b = render.render_frame([[100.0, 120.0]], np.random.default_rng(3), SMALL)
    assert a.dtype == np.uint8 and a.shape == (240, 320)
    assert np.array_equal(a, b)
    c = render.render_frame([[100.0, 120.0]], np.random.default_rng(4), SMALL)
    assert not np.array_equal(a, c)  # the noise differs with the seed


def test_default_camera_size():
    img = render.Microscope(render.RenderConfig(), seed=0).render([[500.0, 400.0]])
    assert img.shape == (1464, 1936)


def test_dark_and_bright_bots():
    dark = render.render_frame([[160.0, 120.0]], np.random.default_rng(0), SMALL)
    assert dark[120, 160 - 12] < dark[120, 160 + 60] - 40  # bot (off the lens spot) darker than the background
    bright_cfg = render.RenderConfig(width=320, height=240, diameter_px=40.0, dark=False, n_debris=0, n_particles=0)
    bright = render.render_frame([[160.0, 120.0]], np.random.default_rng(0), bright_cfg)
    assert bright[120, 160] > bright[120, 220] + 40


def test_noise_level_matches_model():
    cfg = render.RenderConfig(width=200, height=200, n_debris=0, n_particles=0, vignetting=0.0, gradient=0.0,
                              read_noise=3.0, gain=20.0)
    img = render.render_frame(np.zeros((0, 2)), np.random.default_rng(1), cfg).astype(float)
    expected = np.sqrt(cfg.background / cfg.gain + cfg.read_noise**2)
    assert abs(img.std() - expected) < 0.15 * expected
    assert abs(img.mean() - cfg.background) < 1.0


def test_video_round_trip_lossless(tmp_path):
    traj = render.random_walk_trajectory(12, 2, SMALL, seed=1)
    path = tmp_path / "v.avi"
    gt = render.render_video(path, traj, fps=24, cfg=SMALL, seed=2)
    assert gt.shape == (12, 2, 2)
    src = sources.open_source(str(path))
    got = [detect.to_gray(f) for f in src]
    assert len(got) == 12 and src.fps == pytest.approx(24.0)
    scope = render.Microscope(SMALL, seed=2)
    assert np.array_equal(got[0], scope.render(traj[0]))  # FFV1 is lossless


def test_calibration_round_trip():
    cal = calibration.Calibration(um_per_px=0.345, origin_px=(10.0, 700.0))
    px = np.array([[10.0, 700.0], [110.0, 600.0]])
    um = cal.to_um(px)
    assert np.allclose(um[0], 0.0)
    assert um[1, 0] > 0 and um[1, 1] > 0  # right and up
    assert np.allclose(cal.to_px(um), px)


def test_render_cli_writes_video_and_truth(tmp_path):
    from ubot import cli

    video, truth = tmp_path / "r.avi", tmp_path / "truth.csv"
    assert cli.main(["render", str(video), "--frames", "6", "--bots", "2", "--width", "320", "--height", "240",
                     "--diameter-px", "30", "--truth", str(truth), "--seed", "4"]) == 0
    rows = truth.read_text().splitlines()
    assert rows[0] == "frame,t,bot,x_px,y_px" and len(rows) == 1 + 6 * 2
    src = sources.open_source(str(video))
    assert src.fps == pytest.approx(24.0) and len(list(src)) == 6
    assert video.stat().st_size < 1_000_000


def test_render_from_runlog(tmp_path):
    from ubot.io import runlog

    n = 8
    log = runlog.from_columns(t=np.arange(n) * 0.05, x=np.linspace(0, 20, n), y=np.zeros(n), alpha=np.zeros(n),
                              f=np.zeros(n), gamma=np.zeros(n), phase="run")
    runlog.write(tmp_path / "run.csv", log)
    gt = render.render_to_file(tmp_path / "v.avi", render.RenderConfig(width=320, height=240, diameter_px=30.0),
                               log=tmp_path / "run.csv", um_per_px=0.5)
    assert gt.shape == (n, 1, 2)
    assert np.allclose(np.diff(gt[:, 0, 0]), 40.0 / (n - 1))  # 20 µm at 0.5 µm/px
    assert np.allclose(gt[:, 0, 0].mean(), 160.0) and np.allclose(gt[:, 0, 1], 120.0)  # centred
