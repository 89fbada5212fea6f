"""The structured learner against the paper's on sampled rigs (issue #11's accuracy grid,
small: 2 rigs at scale 1 and 2; ``bench/bench_accuracy.py`` runs the full grid)."""
import numpy as np
import pytest

from ubot.experiment import accuracy


@pytest.mark.slow
def test_structured_learner_beats_the_papers_on_sampled_rigs():
    res = accuracy.grid(n_rigs=2, seeds=(0,), scales=(1.0, 2.0))
    assert len(res) == 4
    for r in res:
        assert r.rms["structured"] < r.rms["paper"], r
        assert r.on_bound == [], r
        assert r.tracking_um == pytest.approx(r.true_tracking_um, rel=0.2)
        # q is seen only below ~0.3 Hz (where it beats the differenced tracking noise):
        # a 63 s sweep holds ~20 such modes, so a single sweep's q has a ~30 % spread
        assert r.process_um2_s == pytest.approx(r.true_process_um2_s, rel=0.7)
        assert abs(r.lag_frames - r.true_lag_frames) <= 0.5
    s = accuracy.summary(res)
    assert s["ratio_mean_of_rms"] > 1.1


def test_free_f_learning_levels_resolve_the_step_out():
    """A free-f sweep at FREE_F_LEARN × 10 Hz on the mismatched rig (step-out between 10 and
    12.5 Hz for some headings): the model's rms error over 5–12.5 Hz against the true mean
    velocity.  The old four levels (0.25·f apart) gave 1.37–1.42 µm/s on 3 seeds, the seven
    0.67–0.69 µm/s (docs/learning.md)."""
    from ubot.experiment.schedules import GAMMA_VERTICAL_RAD, FREE_F_LEARN, simulate_learning
    from ubot.learn import fit_from_log
    from ubot.sim import RollingUbotEnv, make_rig, true_velocity

    rig = make_rig("mismatched")
    levels = 10.0 * np.asarray(FREE_F_LEARN)
    assert levels[0] == 5.0 and levels[-1] == 12.5 and np.max(np.diff(levels)) <= 1.25
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 1800, f_values_hz=levels, seed=0)
    model = fit_from_log(log, warn=False)
    a, f = (g.ravel() for g in np.meshgrid(accuracy.ALPHA_GRID[::2], np.linspace(5.0, 12.5, 31)))
    err = model.predict_velocity(a, f) - true_velocity(a, GAMMA_VERTICAL_RAD, f, rig)
    assert np.sqrt((err ** 2).sum(1).mean()) < 0.9
