"""The grey-box rolling mean of a model with f as an input (``learn.rolling_mean``): on a
scale-2 sampled rig whose weak coil pairs step the bot out between the learned levels, the
model with it is within ~0.15 µm/s of the true velocity at every f of the range, where the
GP alone is off by up to ~2 µm/s between the levels; the C++ core and scikit-learn's
rebuild predict the same; files with a bad one are refused by both readers."""
import json

import numpy as np
import pytest

from ubot import _core as core
from ubot.experiment.schedules import simulate_learning
from ubot.learn import MismatchModel, fit_from_log
from ubot.sim import RigParams, RollingUbotEnv
from ubot.sim.physics import true_velocity

LEVELS_HZ = (5.0, 7.5, 10.0, 12.5)


@pytest.fixture(scope="module")
def learned():
    # the tracking benchmark's scale-2 rig 202: coil gains 1, 0.51, 0.44, the bot out of
    # step in its weak directions from ~6 Hz on
    rig = RigParams.sample(np.random.default_rng(202), 2.0)
    env = RollingUbotEnv(rig=rig, dt_s=1.0 / 30.0)
    log = simulate_learning(env, learn_steps=1800, f_hz=LEVELS_HZ[0], f_values_hz=LEVELS_HZ, seed=202)
    return (rig, fit_from_log(log, warn=False),
            fit_from_log(log, warn=False, stepout_mean=False))


def _rms_by_f(model, rig):
    a = np.linspace(-np.pi, np.pi, 240, endpoint=False)
    out = []
    for f in np.arange(LEVELS_HZ[0], LEVELS_HZ[-1] + 1e-9, 0.25):
        fa = np.full_like(a, f)
        d = model.predict_velocity(a, fa) - true_velocity(a, model.gamma_rad, fa, rig)
        out.append(float(np.sqrt(np.mean(np.sum(d**2, 1)))))
    return np.array(out)


def test_the_rolling_mean_holds_between_the_learned_levels(learned):
    rig, grey, plain = learned
    assert grey.rolling_mean is not None and plain.rolling_mean is None
    assert grey.training["rolling_mean"]["kept"]
    e_grey, e_plain = _rms_by_f(grey, rig), _rms_by_f(plain, rig)
    # measured: 0.08-0.13 um/s with it; 0.37-2.3 without (worst between the levels)
    assert e_grey.max() < 0.25, e_grey
    assert e_plain.max() > 1.0 and np.sqrt(np.mean(e_plain**2)) > 4 * np.sqrt(np.mean(e_grey**2)), (e_plain, e_grey)


def test_core_and_scikit_learn_predict_what_python_does(learned, tmp_path):
    _, grey, _ = learned
    path = tmp_path / "model.json"
    grey.save(path)
    back = MismatchModel.load(path)
    rng = np.random.default_rng(4)
    a, f = rng.uniform(-4, 4, 300), rng.uniform(4.0, 13.0, 300)
    mu, sd = grey.predict_error(a, f, return_std=True)
    np.testing.assert_allclose(back.predict_error(a, f), mu, rtol=0, atol=1e-12)
    c = core.Model.load(str(path))
    np.testing.assert_allclose(c.velocity(a, f), grey.predict_velocity(a, f), rtol=0, atol=1e-10)
    cm, cs = c.predict(a, f, True, False)
    np.testing.assert_allclose(cm, mu, rtol=0, atol=1e-10)
    np.testing.assert_allclose(cs, sd, rtol=0, atol=1e-10)
    h = 1e-5  # the core's derivatives (the physics' by its own central differences)
    for ai, fi in zip(a[:40], f[:40]):
        d = c.velocity_derivs(ai, fi)
        for key, step in (("dv_da", (h, 0.0)), ("dv_df", (0.0, h))):
            num = (grey.predict_velocity(ai + step[0], fi + step[1]) - grey.predict_velocity(ai - step[0], fi - step[1]))[0] / (2 * h)
            np.testing.assert_allclose(d[key], num, rtol=0, atol=2e-3 * (1 + np.abs(num).max()))
    X = grey.features(a, f)
    mu_n, sd_n = grey.predict_error(a, f, return_std=True, include_noise=True)
    for i, reg in enumerate(grey.to_sklearn()):
        p, s = reg.predict(X, return_std=True)
        np.testing.assert_allclose(p, mu_n[:, i], rtol=0, atol=1e-10)
        np.testing.assert_allclose(s, sd_n[:, i], rtol=0, atol=1e-10)


def test_the_free_frequency_solve_reaches_what_the_model_can(learned):
    from ubot.control.headings import FreeFrequencySolver

    _, grey, _ = learned
    solver = FreeFrequencySolver(grey, *grey.f_train_hz)
    rng = np.random.default_rng(5)
    a, f = rng.uniform(-np.pi, np.pi, 40), rng.uniform(*grey.f_train_hz, 40)
    v_des = grey.predict_velocity(a, f)  # reachable by construction
    sa, sf = solver.solve(v_des)
    miss = np.linalg.norm(grey.predict_velocity(sa, sf) - v_des, axis=1)
    assert miss.max() < 0.05, miss


@pytest.mark.parametrize("change, message", [
    (lambda d: d["prior_mean"].update(a_um=-1.0), "prior_mean"),
    (lambda d: d["prior_mean"].update(coil_gain=[1.0, 0.5]), "prior_mean.coil_gain"),
    (lambda d: d["prior_mean"].update(slide_from_coil=[[1.0, 0.0, 0.0]]), "prior_mean.slide_from_coil"),
    (lambda d: d["prior_mean"].pop("f_stepout_hz"), "f_stepout_hz"),
    (lambda d: d["features"].update(names=["cos_alpha", "sin_alpha"]), r"prior_mean|axes"),
])
def test_bad_rolling_means_are_refused_by_both_readers(learned, tmp_path, change, message):
    _, grey, _ = learned
    d = json.loads(json.dumps(grey.to_json()))
    change(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    for read in (MismatchModel.load, lambda q: core.Model.load(str(q))):
        with pytest.raises(ValueError, match=message):
            read(p)
