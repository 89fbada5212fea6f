"""Model file version 3: one ``prior_mean`` block (``learn.prior_mean``).

Version 2 files written by the code before it load to the predictions that code made, in
Python and in the C++ core, and re-saved as version 3 they predict the same; a version 3
step-out mean is the physics itself, evaluated alike by Python, the core and scikit-learn's
rebuild; every kind round-trips through its block."""
import json
from pathlib import Path

import numpy as np
import pytest

from ubot import HAVE_CORE
from ubot.learn import MismatchModel, prior_mean

DATA = Path(__file__).parent / "data" / "model_v2"
EXPECTED = json.loads((DATA / "predictions_by_the_v2_code.json").read_text())
TOL = 1e-9  # µm/s


def _check(model, name, core=None):
    exp = EXPECTED[name]
    a = np.array(exp["alpha_rad"])
    for row in exp["rows"]:
        f = np.full(a.size, row["f_hz"])
        v, sd = model.predict_velocity(a, f, return_std=True)
        assert np.abs(v - row["velocity_um_s"]).max() <= TOL, (name, row["f_hz"])
        assert np.abs(sd - row["std_um_s"]).max() <= TOL, (name, row["f_hz"])
        if core is not None:
            assert np.abs(core.velocity(a, f) - row["velocity_um_s"]).max() <= TOL
            mu, sd_core = core.predict(a, f, True, False)
            assert np.abs(sd_core - row["std_um_s"]).max() <= TOL


@pytest.mark.parametrize("name, kind", [("v2_stepout", "fourier_series"), ("v2_rolling", "rolling")])
def test_a_v2_file_predicts_as_before_and_the_same_as_v3(name, kind, tmp_path):
    v2 = MismatchModel.load(DATA / f"{name}.json")
    assert json.loads((DATA / f"{name}.json").read_text())["version"] == 2
    _check(v2, name)
    out = tmp_path / f"{name}_v3.json"
    v2.save(out)
    d = json.loads(out.read_text())
    assert d["version"] == 3 and d["prior_mean"]["kind"] == kind
    assert all("prior_mean" not in ax for ax in d["axes"]) and "rolling_mean" not in d
    v3 = MismatchModel.load(out)
    core = None
    if HAVE_CORE:
        from ubot import _core

        core = _core.Model.load(str(out))
        core.prepare_std()
        core2 = _core.Model.load(str(DATA / f"{name}.json"))
        core2.prepare_std()
        _check(v2, name, core2)
    _check(v3, name, core)


def test_a_trained_stepout_mean_is_the_physics_in_python_the_core_and_sklearn(tmp_path):
    from ubot.experiment.schedules import simulate_learning
    from ubot.learn import fit_from_log
    from ubot.sim import RigParams, RollingUbotEnv

    rig = RigParams.sample(np.random.default_rng([11, 100]), 1.0)  # dips near ±90° at 10 Hz
    log = simulate_learning(RollingUbotEnv(model_mismatch=True, rig=rig), 100, 600, 10.0, 3, None, 0)
    model = fit_from_log(log, warn=False)
    pm = model.prior_mean
    assert pm is not None and pm.kind == "stepout" and pm.f_hz == 10.0 and pm.cov_factor.shape[0] == 7
    a = np.linspace(-np.pi, np.pi, 721)
    f = np.full(a.size, 10.0)
    # the share of mu is the rolling velocity at the fitted parameters, exactly
    from ubot.learn import stepout

    want = stepout.velocity(pm.params, a, pm.gamma_rad, 10.0) - model.a0_hat_um * 10.0 * np.column_stack(
        [np.cos(a), np.sin(a)])
    np.testing.assert_allclose(model.prior_error(a, f), want, rtol=0, atol=1e-12)
    # a fixed-f model's mean holds at its learned f, whatever f it is asked at (but 0)
    np.testing.assert_array_equal(model.prior_error(a, np.full(a.size, 4.0)), model.prior_error(a, f))
    assert not model.prior_error(a, np.zeros(a.size)).any()
    path = tmp_path / "m.json"
    model.save(path)
    again = MismatchModel.load(path)
    mu, sd = model.predict_error(a, f, return_std=True, include_noise=True)
    mu2, sd2 = again.predict_error(a, f, return_std=True, include_noise=True)
    np.testing.assert_array_equal(mu, mu2)
    np.testing.assert_array_equal(sd, sd2)
    for k, reg in enumerate(model.to_sklearn()):
        m, s = reg.predict(model.features(a, f), return_std=True)
        assert np.abs(m - mu[:, k]).max() <= TOL and np.abs(s - sd[:, k]).max() <= 1e-7
    if HAVE_CORE:
        from ubot import _core

        core = _core.Model.load(str(path))
        got, got_sd = core.predict(a, f, True, True)
        assert np.abs(got - mu).max() <= TOL and np.abs(got_sd - sd).max() <= 1e-7
        # the heading solver's exact path takes the physics; its fast path a sampled series
        # whose error it reports
        sol = _core.HeadingSolver(core, 10.0).solve(np.array([[30.0, 5.0], [-10.0, 40.0], [0.0, -35.0]]))
        np.testing.assert_allclose(sol[3], model.predict_velocity(sol[0], 10.0), rtol=0, atol=1e-8)
        fast = _core.HeadingSolver(core, 10.0, 0.0, _core.HeadingSolver.Path.fast)
        assert 0 < fast.fast_mean_error < 1.0


@pytest.mark.parametrize("kind", sorted(prior_mean.KINDS))
def test_every_kind_round_trips_through_its_block(kind):
    v2 = MismatchModel.load(DATA / "v2_stepout.json")
    rng = np.random.default_rng(3)
    if kind == "stepout":
        from ubot.learn.stepout import StepoutMean

        mean = StepoutMean(np.array([np.log(3.4), np.log(12.0), -0.3, 0.2, 0.1, -0.05, 0.02]), 1.5, 0.1,
                           rng.normal(size=(7, 3)) * 1e-2, 10.0)
    elif kind == "rolling":
        mean = MismatchModel.load(DATA / "v2_rolling.json").prior_mean
    else:
        mean = v2.prior_mean
    assert mean.kind == kind
    again = prior_mean.from_json(json.loads(json.dumps(mean.to_json())), "m.prior_mean")
    a, f = rng.uniform(-np.pi, np.pi, 50), np.full(50, 10.0)
    np.testing.assert_array_equal(again.error(a, f, 3.4), mean.error(a, f, 3.4))
    np.testing.assert_array_equal(again.uncertainty(a, f), mean.uncertainty(a, f))
    with pytest.raises(ValueError, match=r"m\.prior_mean\.kind"):
        prior_mean.from_json({**mean.to_json(), "kind": "spline"}, "m.prior_mean")
