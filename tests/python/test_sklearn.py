"""scikit-learn conventions (issue #15): ``MismatchGP`` passes ``check_estimator``, and
``MismatchModel.to_sklearn`` rebuilds scikit-learn regressors that predict what the model
file does."""
import pickle

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.utils.estimator_checks import check_estimator

from ubot import learn
from ubot.learn.estimator import MismatchGP


@pytest.mark.slow
def test_mismatch_gp_passes_check_estimator():
    results = check_estimator(MismatchGP(), on_fail=None)
    failed = [(r["check_name"], repr(r["exception"])[:200]) for r in results if r["status"] == "failed"]
    assert not failed
    # the one check scikit-learn itself skips here needs SCIPY_ARRAY_API (array-API inputs)
    skipped = {r["check_name"] for r in results if r["status"] == "skipped"}
    assert skipped <= {"check_array_api_input"}
    assert len(results) > 40


def test_mismatch_gp_conventions():
    rng = np.random.default_rng(0)
    a = rng.uniform(-np.pi, np.pi, 60)
    X = np.column_stack([np.cos(a), np.sin(a)])
    with pytest.raises(NotFittedError):
        MismatchGP().predict(X)
    y1 = np.sin(a) + 0.05 * rng.standard_normal(60)
    est = MismatchGP(hyperparameter_points=None)
    assert est.fit(X, y1) is est
    assert est.predict(X).shape == (60,) and est.n_outputs_ == 1
    y2 = np.column_stack([y1, np.cos(2 * a)])
    m, s = MismatchGP().fit(X, y2).predict(X, return_std=True)
    assert m.shape == s.shape == (60, 2)
    with pytest.raises(ValueError, match="features"):
        est.predict(X[:, :1])
    with pytest.raises(ValueError, match="NaN"):
        MismatchGP().fit(np.where(np.arange(60)[:, None] == 3, np.nan, X), y1)


def _model(simulate_learning, name):
    f_values = [6.0, 10.0, 14.0] if name.endswith("-f") else None
    _env, log = simulate_learning(n_learn=600 if f_values else 400, seed=3, f_values=f_values)
    if name.startswith("v1"):
        return learn.fit_from_log(log, learner="paper")
    return learn.fit_from_log(log, lag=0.0, restarts=False, warn=False)


@pytest.mark.parametrize("name", ["v1", "v3", pytest.param("v1-f", marks=pytest.mark.slow),
                                  pytest.param("v3-f", marks=pytest.mark.slow)])
def test_to_sklearn_predicts_what_the_model_file_does(simulate_learning, tmp_path, name):
    rng = np.random.default_rng(1)
    alpha = rng.uniform(-np.pi, np.pi, 300)
    path = tmp_path / f"{name}.json"
    _model(simulate_learning, name).save(path)
    loaded = learn.MismatchModel.load(path)
    assert loaded.version == (1 if name.startswith("v1") else 3)
    assert loaded.f_is_input == name.endswith("-f")
    f = rng.uniform(*loaded.f_train_hz, alpha.size) if loaded.f_is_input else loaded.f_fixed_hz
    X = loaded.features(alpha, f)
    ref_m, ref_s = loaded.predict_error(alpha, f, return_std=True, include_noise=True)
    regs = pickle.loads(pickle.dumps(loaded.to_sklearn()))
    assert len(regs) == 2
    for axis, reg in enumerate(regs):
        m, s = reg.predict(X, return_std=True)
        scale = np.abs(ref_m[:, axis]).max()
        np.testing.assert_allclose(m, ref_m[:, axis], atol=1e-9 * scale, rtol=0)
        np.testing.assert_allclose(s, ref_s[:, axis], rtol=1e-7)
        assert type(reg).__name__ == ("GaussianProcessRegressor" if name.startswith("v1") else "Pipeline")
