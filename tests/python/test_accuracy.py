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
