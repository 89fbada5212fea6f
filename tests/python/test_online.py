"""Online updates of a structured model: the filter is the batch posterior row by row, and
a model that keeps learning follows a drift that changes."""
import dataclasses
import math

import numpy as np
import pytest

from ubot.learn import fit as fitmod
from ubot.learn import lagged, online, structured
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
