"""Online updates of a structured model: the filter is the batch posterior row by row, and
a model that keeps learning follows a drift that changes."""
import dataclasses

import numpy as np
import pytest

from ubot.learn import fit as fitmod
from ubot.learn import lagged, online
from ubot.learn.noise import initial_noise


def test_filter_from_the_prior_is_the_batch_posterior(learning_run):
    _env, log = learning_run
    tr = lagged.build(log, 1.4)
    res = fitmod.fit(tr.design, tr.noise, tr.y, initial_noise(tr.y, tr.noise.dt, tr.noise.adjacent), restarts=False)
    sp2, q = res.noise_theta
    for axis, post in enumerate(res.posts):
        feats = post.reduced_features(tr.design.phi, tr.design.group)
        flt = online.AxisFilter(np.zeros(feats.shape[1]), np.eye(feats.shape[1]), sp2, q)
        for i in range(tr.design.n):
            if i and not tr.noise.adjacent[i - 1]:
                flt.restart_chain()
            flt.update(feats[i], tr.y[i, axis], tr.noise.dt[i])
        cov = np.linalg.inv(post.chol @ post.chol.T)
        np.testing.assert_allclose(flt.m, post.mean_u, rtol=0, atol=1e-8 * np.abs(post.mean_u).max())
        np.testing.assert_allclose(flt.p, cov, rtol=0, atol=1e-8)


def test_online_needs_a_structured_model(trained):
    from ubot import learn

    paper = learn.fit_from_log(trained[1], learner="paper", hyperparameter_points=200, max_points=400)
    with pytest.raises(ValueError, match="structured model"):
        online.OnlineMismatch(paper)


def test_forgetting_drift_only_keeps_the_heading_evidence(trained):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, 5))
    cov = x @ x.T / 10 + 0.1 * np.eye(5)
    drift_only = online.AxisFilter(np.zeros(5), cov, 0.01, 0.1)
    every = online.AxisFilter(np.zeros(5), cov, 0.01, 0.1)
    drift_only.forget(0.9, np.arange(1))
    every.forget(0.9)
    # the constant harmonic's variance relaxes toward the prior's (1) in both ...
    want = 0.81 * cov[0, 0] + 0.19
    assert drift_only.p[0, 0] == pytest.approx(want) and every.p[0, 0] == pytest.approx(want)
    # ... the heading-dependent block only when everything forgets
    np.testing.assert_array_equal(drift_only.p[1:, 1:], cov[1:, 1:])
    assert not np.allclose(every.p[1:, 1:], cov[1:, 1:])
    np.testing.assert_allclose(drift_only.p[0, 1:], 0.9 * cov[0, 1:])
    assert np.all(np.linalg.eigvalsh(drift_only.p) > 0)
    with pytest.raises(ValueError, match="forget"):
        online.OnlineMismatch(trained[2], 5.0, forget="some")


def test_online_model_follows_a_drift_that_steps_and_ramps_to_the_ceiling():
    """Drift steps by (2, −1.5) µm/s and ramps after the first trial: the offline model's
    final error grows with it, the online one's stays with the true plant's best command
    (which knows the drift at every moment)."""
    from ubot.experiment import online as online_experiment
    from ubot.experiment.schedules import ExperimentSettings
    from ubot.sim import RigParams

    cfg = ExperimentSettings(seed=0)
    change_at = (cfg.idle_steps + cfg.learn_steps) / 30.0 + 2 * online_experiment.GAP_S + cfg.run_steps / 30.0
    rig = dataclasses.replace(RigParams.mismatched(), drift_change_at_s=change_at, drift_step_um_s=(2.0, -1.5),
                              drift_ramp_um_s2=(0.1, 0.05))
    out = online_experiment.run(rig, cfg, trials=4, tau_s=5.0)
    row = {k: out["tables"][k]["final_position_error_um"] for k in ("offline", "online")}
    final_off, final_on = row["offline"]["corrected"], row["online"]["corrected"]
    ceiling = row["offline"]["oracle"]
    assert final_on < 0.8 * final_off
    assert final_on < 1.15 * ceiling
