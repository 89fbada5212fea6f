"""The grey-box step-out prior mean (``learn.stepout``): on a rig whose weak x pair makes
the bot step out over two bands of heading at 10 Hz, the mean follows the dips that a
stationary kernel smooths away; the C++ core, scikit-learn's rebuild and a saved file all
give the same predictions; files with a bad prior mean are refused by both readers."""
import copy
import json
import math

import numpy as np
import pytest

from ubot import _core as core
from ubot.experiment import accuracy
from ubot.experiment.schedules import simulate_learning
from ubot.learn import MismatchModel, fit_from_log, spectral
from ubot.sim import RigParams, RollingUbotEnv


def test_series_value_is_the_feature_product():
    rng = np.random.default_rng(0)
    c = rng.normal(size=2 * 40 + 1)
    a = rng.uniform(-4, 4, 500)
    np.testing.assert_allclose(spectral.series_value(c, a), spectral.circle_features(a, 40) @ c, rtol=0, atol=1e-11)
    assert np.allclose(spectral.series_value(c[:1], a), c[0])


def test_batched_velocities_and_jacobian_match_one_point_at_a_time():
    from scipy.optimize._numdiff import approx_derivative

    from ubot.learn import stepout

    rng = np.random.default_rng(3)
    a = rng.uniform(-4, 4, 90)
    params = rng.normal(size=(6, 7)) * [0.3, 0.5, 0.3, 0.3, 0.3, 0.3, 1.0] + [1.0, 2.3, 0, 0, 0, 0, 0]
    params[0, 4:6] = 0.0  # no tilt: the axis is undefined there
    batch = stepout._velocities(params, a, 0.4, 12.0)
    for p, v in zip(params, batch):
        np.testing.assert_allclose(v, stepout.velocity(p, a, 0.4, 12.0), rtol=0, atol=1e-12)
    lo, hi = stepout.bounds(12.0, 2.0, 0.0)
    x = np.clip(params[1], lo, hi)
    x[3] = hi[3]  # at a bound: the step turns inward

    def resid(q):
        return stepout._velocities(q, a, 0.4, 12.0).reshape(len(q), -1)

    jac = stepout._forward_jacobian(resid, lo, hi)(x)
    ref = approx_derivative(lambda q: resid(q[None])[0], x, method="2-point", bounds=(lo, hi))
    np.testing.assert_allclose(jac, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_the_grey_box_at_a_rigs_own_numbers_is_the_simulators_velocity():
    from ubot.learn import stepout
    from ubot.sim.physics import rolling_velocity

    rng = np.random.default_rng(5)
    a = np.linspace(-3.0, 3.0, 50)
    for _ in range(5):  # the fourth steps out at 11 Hz over part of the circle
        rig = RigParams.sample(rng, 2.0)
        g = rig.coil_gain
        tilt = rig.coil_tilt_rad * np.asarray(rig.coil_tilt_axis[:2])
        # the grey box's x gain is 1: the field, and with it the step-out, scale by g_x
        p = [math.log(2 * math.pi * rig.radius_um * rig.slip), math.log(rig.f_stepout_hz * g[0]),
             math.log(g[1] / g[0]), math.log(g[2] / g[0]), tilt[0], tilt[1], rig.camera_rotation_rad]
        np.testing.assert_allclose(stepout.velocity(p, a, 1.2, 11.0), rolling_velocity(a, 1.2, 11.0, rig),
                                   rtol=0, atol=1e-10)


@pytest.fixture(scope="module")
def dip_rig_models():
    rig = RigParams.sample(np.random.default_rng([11, 100]), 1.0)  # x gain 0.55: dips near ±90°
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 1800, 10.0, 3, None, 0)
    return rig, fit_from_log(log, warn=False, stepout_mean=False), fit_from_log(log, warn=False), log


def test_stepout_mean_follows_the_dips(dip_rig_models):
    rig, plain, grey, _ = dip_rig_models
    info = grey.training["stepout_mean"]
    assert info["kept"] and info["log_likelihood_gain"] > info["penalty"]
    assert grey.prior_mean is not None and grey.prior_mean.kind == "stepout" and grey.prior_mean.f_hz == 10.0
    rms_plain, rms_grey = accuracy.rms_error(plain, rig, 10.0), accuracy.rms_error(grey, rig, 10.0)
    assert rms_grey < 0.4 * rms_plain, (rms_grey, rms_plain)
    assert "stepout_mean" not in plain.training and plain.prior_mean is None


def test_core_sklearn_and_file_agree_with_the_prior_mean(dip_rig_models, tmp_path):
    _, _, grey, _ = dip_rig_models
    p = tmp_path / "m.json"
    grey.save(p)
    again = MismatchModel.load(p)
    cm = core.Model.load(str(p))
    a = np.random.default_rng(1).uniform(-math.pi, math.pi, 2000)
    f = np.full(a.size, 10.0)
    want, want_sd = grey.predict_error(a, f, return_std=True, include_noise=True)
    np.testing.assert_array_equal(again.predict_error(a, f), grey.predict_error(a, f))
    got, got_sd = cm.predict(a, f, True, True)
    assert np.abs(got - want).max() <= 1e-9 and np.abs(got_sd - want_sd).max() <= 1e-7
    for k, reg in enumerate(grey.to_sklearn()):
        m, s = reg.predict(grey.features(a, f), return_std=True)
        assert np.abs(m - want[:, k]).max() <= 1e-9 and np.abs(s - want_sd[:, k]).max() <= 1e-7
    # the heading solver's Fourier series carries the prior mean: its predicted velocity is the model's
    sol = core.HeadingSolver(cm, 10.0).solve(np.array([[30.0, 5.0], [-10.0, 40.0], [0.0, -35.0]]))
    np.testing.assert_allclose(sol[3], grey.predict_velocity(sol[0], 10.0), rtol=0, atol=1e-8)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["axes"][1].__setitem__("prior_mean", [1.0, 2.0, 3.0]), r"axes\[1\]\.prior_mean"),
    (lambda d: d["prior_mean"]["params"].pop("tilt_x_rad"), r"prior_mean\.params.*tilt_x_rad"),
    (lambda d: d["prior_mean"]["params"].update(log_gain_y="x"), r"prior_mean\.params\.log_gain_y"),
    (lambda d: d["prior_mean"].update(f_hz=0.0), r"prior_mean\.f_hz"),
    (lambda d: d["prior_mean"].update(params_cov_factor=[[1.0]] * 3), r"prior_mean\.params_cov_factor"),
    (lambda d: d["prior_mean"].update(kind="cubic"), r"prior_mean\.kind"),
    (lambda d: d["prior_mean"].update(kind="rolling"), r"prior_mean"),
])
def test_bad_prior_means_are_refused(dip_rig_models, tmp_path, change, message):
    _, _, grey, _ = dip_rig_models
    d = json.loads(json.dumps(grey.to_json()))
    change(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message):
        MismatchModel.load(p)
    with pytest.raises(ValueError, match=message.split("\\.")[0].split(".*")[0]):
        core.Model.load(str(p))


def test_online_updates_learn_around_the_prior_mean(dip_rig_models):
    """Fed a second sweep of the same rig, the online model stays as close to the truth as
    the batch fit: the fixed prior mean is taken out of every row's target (were it not,
    the weights would learn the dips a second time)."""
    import copy

    from ubot.learn.online import OnlineMismatch

    rig, _, grey, _ = dip_rig_models
    model = copy.deepcopy(grey)
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 1800, 10.0, 3, None, 1)
    om = OnlineMismatch(model)
    for i in range(len(log)):
        om.observe(log.t[i], (log.x[i], log.y[i]), log.alpha[i], log.f[i])
    assert om.changed > 1000
    assert accuracy.rms_error(model, rig, 10.0) <= 1.5 * accuracy.rms_error(grey, rig, 10.0) + 0.02


def test_the_mean_carries_its_parameters_uncertainty(dip_rig_models):
    """The GP left after the mean may have almost no amplitude: the mean's own parameter
    uncertainty (Laplace) keeps the model's std at the size of its real error, neither
    ~0 (a controller's κ·σ² would see certainty) nor far above it."""
    from ubot.experiment.schedules import GAMMA_VERTICAL_RAD
    from ubot.sim import true_velocity

    rig, _, grey, _ = dip_rig_models
    a = accuracy.ALPHA_GRID
    mean, sd = grey.predict_velocity(a, 10.0, return_std=True)
    err = np.sqrt(((mean - true_velocity(a, GAMMA_VERTICAL_RAD, 10.0, rig)) ** 2).mean(0))
    ratio = np.sqrt((sd ** 2).mean(0)) / err
    assert np.all((ratio > 0.7) & (ratio < 6.0)), (ratio, err)
    from ubot.learn import prior_mean

    assert np.all(prior_mean.variance(grey.prior_mean, a, np.full(a.size, 10.0)) > 0)


def test_held_out_conditioning_fits_the_mean_on_the_training_blocks_only(dip_rig_models):
    """``ubot train``'s held-out score (``learner.condition``): the mean is fitted again on
    the kept rows (not the model's, fitted on all), and moving the held-out blocks'
    positions changes nothing the conditioned model says."""
    from ubot.learn.heldout import heldout_split
    from ubot.learn.learner import condition

    rig, _, grey, log = dip_rig_models
    held = heldout_split(log.t, 2)
    m1 = condition(log, grey, ~held)
    assert m1.prior_mean is not None and accuracy.rms_error(m1, rig, 10.0) < 0.2
    assert not np.array_equal(m1.prior_mean.params, grey.prior_mean.params)  # fitted again, on fewer rows
    shifted = copy.deepcopy(log)
    shifted.x[held] += 5.0 * (log.t[held] - log.t[held].min())  # a made-up flow in the held-out blocks only
    m2 = condition(shifted, grey, ~held)
    a = accuracy.ALPHA_GRID
    np.testing.assert_allclose(m2.predict_velocity(a, 10.0), m1.predict_velocity(a, 10.0), rtol=0, atol=1e-9)


@pytest.mark.parametrize("stepped", [True, False])
def test_online_drift_state_follows_a_step_and_holds_still_without_one(dip_rig_models, stepped):
    """The filter's own drift state (``drift_sd_um_s``) carries a drift that changes, into
    D̂: the GP's constant harmonic has the GP's amplitude as its prior sd, which after a
    step-out mean is often ~0 (the twin's fits: 1e-4 µm/s), so it could not.  On a second
    sweep of the same rig the model's velocity in every heading follows the drift, and
    without a change it stays where it was (what τ = 5 s of noisy frames allows)."""
    import dataclasses

    from ubot.learn.online import OnlineMismatch
    from ubot.sim import drift_at

    rig, _, grey, _ = dip_rig_models
    if stepped:
        rig = dataclasses.replace(rig, drift_change_at_s=20.0, drift_step_um_s=(2.0, -1.5), drift_ramp_um_s2=(0.0, 0.0))
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 1800, 10.0, 3, None, 2)
    model = copy.deepcopy(grey)
    om = OnlineMismatch(model, 5.0)
    a = accuracy.ALPHA_GRID[::16]
    v0 = grey.predict_velocity(a, 10.0)
    miss = []
    for i in range(len(log)):
        om.observe(log.t[i], (log.x[i], log.y[i]), log.alpha[i], log.f[i])
        if log.t[i] > 30.0:  # 10 s after the step: the velocity's change in every heading, against the drift's
            change = drift_at(rig, log.t[i]) - drift_at(rig, 0.0)
            miss.append(np.mean(model.predict_velocity(a, 10.0) - v0, 0) - change)
    assert np.sqrt(np.mean(np.sum(np.square(miss), 1))) < 0.5
    np.testing.assert_allclose(model.drift_hat_um_s - grey.drift_hat_um_s, drift_at(rig, log.t[-1]) - drift_at(rig, 0.0),
                               atol=0.6)
    frozen = copy.deepcopy(grey)
    OnlineMismatch(frozen, 5.0, drift_sd_um_s=0.0).observe(log.t[0], (log.x[0], log.y[0]), log.alpha[0], log.f[0])
    assert np.array_equal(frozen.drift_hat_um_s, grey.drift_hat_um_s)  # 0: no drift state, D̂ as trained


def test_the_fit_in_the_learner_finds_the_global_basin_on_a_diagonal_tilt():
    """Scale 2, rig 16, seed 0 of the accuracy grid: a coil frame tilted 0.48 rad on a
    diagonal.  Its grid has four basins of near-equal cost; their order changes only once
    all seven parameters move, so each is fitted briefly before the best go on (the two
    best by the grid's cost alone end 0.22 µm/s from the truth)."""
    rng = np.random.default_rng([11, 200])
    for _ in range(17):
        rig = RigParams.sample(rng, 2.0)
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 1800, 10.0, 3, None, 0)
    model = fit_from_log(log, warn=False)
    assert model.training["stepout_mean"]["kept"]
    assert accuracy.rms_error(model, rig, 10.0) < 0.1
