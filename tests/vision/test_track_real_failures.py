"""The failure modes of real footage, on rendered frames: debris that looks like the bot,
a bot that leaves the frame and comes back, defocus, lobed bots whose centroid wobbles.
A bot the tracker cannot find is reported lost, never swapped for another blob."""

import numpy as np
import pytest

from ubot.vision import detect, render, tracker

D = 64.0


def _scene(**kw):
    base = dict(width=800, height=600, diameter_px=D, n_particles=0)
    base.update(kw)
    return render.RenderConfig(**base)


def _run(cfg, frames, tcfg, decoys_px=None, decoys_from=3):
    """Track rendered frames, look-alike debris dropped in from frame ``decoys_from`` on
    (the bot is the one on the first frame); (positions (T, N, 2), statuses (T, N), blur
    (T, N), tracker)."""
    tr = tracker.Tracker(tcfg)
    rng = np.random.default_rng(1)
    out, st, bl = [], [], []
    for k, pos in enumerate(frames):
        img = render.render_frame(pos, rng, cfg, decoys_px=decoys_px if k >= decoys_from else None)
        out.append(tr.update(img))
        st.append(tr.status())
        bl.append(tr.blur_px())
    return np.array(out), np.array(st), np.array(bl), tr


def test_hidden_bot_is_lost_not_swapped_for_lookalike_debris():
    cfg = _scene()
    decoy = np.array([[420.0 + D, 300.0 + 1.6 * D]])  # a bot-like speck 1.9 D from where the bot hides
    frames = []
    for k in range(50):
        p = np.array([[300.0 + 4.0 * k, 300.0]])
        if 30 <= k < 42:
            p[:] = np.nan  # hidden (out of focus, under debris)
        frames.append(p)
    tcfg = detect.TrackerConfig(diameter_px=D, polarity="dark", max_step_diameters=0.1)
    est, st, _, _ = _run(cfg, frames, tcfg, decoys_px=decoy)
    assert np.isnan(est[30:42, 0]).all()  # lost while hidden ...
    assert (st[30:42, 0] == tracker.REFUSED).any()  # ... and the look-alike was turned down
    near_decoy = np.linalg.norm(est[:, 0] - decoy[0], axis=1) < D
    assert not near_decoy.any()
    truth = np.array([f[0] for f in frames])
    ok = np.isfinite(truth).all(1)
    found = np.isfinite(est[:, 0]).all(1)
    assert found[ok][-5:].all()  # found again where it reappeared
    assert np.nanmax(np.linalg.norm(est[ok, 0] - truth[ok], axis=1)) < 1.0


def test_bot_leaving_the_frame_is_out_and_found_where_it_comes_back():
    cfg = _scene()
    xs = np.concatenate([np.linspace(600, 900, 40), np.linspace(900, 600, 40)])  # out past x = 800 and back
    frames = [np.array([[x, 250.0]]) for x in xs]
    decoy = np.array([[760.0, 250.0 + 4.6 * D]])  # look-alike at the edge, beyond the 4 D search
    tcfg = detect.TrackerConfig(diameter_px=D, polarity="dark")
    est, st, _, _ = _run(cfg, frames, tcfg, decoys_px=decoy)
    gone = xs > 800 + D
    assert (st[gone, 0] == tracker.OUT).any()
    assert np.isnan(est[xs > 800 - D / 2, 0]).all()  # a bot cut by the edge is not measured
    inside = xs < 800 - D
    assert np.isfinite(est[inside, 0]).all(1).mean() > 0.9
    back = np.flatnonzero(inside)[-10:]
    err = np.linalg.norm(est[back, 0] - np.array([[x, 250.0] for x in xs[back]]), axis=1)
    assert err.max() < 1.0
    assert not (np.linalg.norm(est[:, 0] - decoy[0], axis=1) < D).any()


def test_defocus_is_followed_and_measured():
    cfg = _scene()
    n = 60
    blur = 1.5 + 6.5 * np.sin(np.linspace(0, np.pi, n))  # out of focus and back
    frames = [np.array([[250.0 + 3 * k, 300.0 + k]]) for k in range(n)]
    tcfg = detect.TrackerConfig(diameter_px=D, polarity="dark")
    tr = tracker.Tracker(tcfg)
    rng = np.random.default_rng(2)
    est, meas = [], []
    for k in range(n):
        est.append(tr.update(render.render_frame(frames[k], rng, cfg, blur_px=[blur[k]]))[0])
        meas.append(tr.blur_px()[0])
    est, meas = np.array(est), np.array(meas)
    truth = np.array([f[0] for f in frames])
    assert np.isfinite(est).all()
    assert np.median(np.linalg.norm(est - truth, axis=1)) < 0.3
    assert np.corrcoef(meas, blur)[0, 1] > 0.95  # the blur measure follows the defocus
    assert meas[n // 2] > 3 * meas[0]


@pytest.mark.parametrize("lobes", [2, 3, 4])
def test_lobed_bot_rolling_keeps_its_track(lobes):
    cfg = _scene(lobes=lobes, n_particles=4)
    n = 80
    frames = [np.array([[200.0 + 5 * k, 320.0 - 1.5 * k]]) for k in range(n)]
    angles = [np.array([0.5 * k]) for k in range(n)]  # the outline turns as it rolls
    tcfg = detect.TrackerConfig(diameter_px=D, polarity="dark", max_step_diameters=0.2)
    tr = tracker.Tracker(tcfg)
    scope = render.Microscope(cfg, seed=3)
    est = np.array([tr.update(scope.render(frames[k], angles_rad=angles[k]))[0] for k in range(n)])
    truth = np.array([f[0] for f in frames])
    found = np.isfinite(est).all(1)
    assert found.mean() > 0.95
    err = np.linalg.norm(est[found] - truth[found], axis=1)
    assert np.median(err) < 2.0 and err.max() < 0.25 * D
    step = np.linalg.norm(np.diff(est[found], axis=0), axis=1)
    assert step.max() < 0.2 * D + 0.25 * D  # within the physical bound: no jump
