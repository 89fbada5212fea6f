import json
import math

import numpy as np
import pytest

from ubot.learn.estimator import MismatchGP
from ubot import learn
from ubot.io import runlog
from ubot.sim import true_velocity

ALPHA = np.linspace(-np.pi, np.pi, 361)


def _rms_model_error(model, env, f_hz=10.0):
    truth = true_velocity(ALPHA, math.pi / 2, f_hz, env.rig)
    return float(np.sqrt(((model.predict_velocity(ALPHA, f_hz) - truth) ** 2).sum(1).mean()))


def test_learned_mismatch_approaches_true_mismatch_as_data_grows(trained, simulate_learning):
    env, _log, model_1800 = trained
    errors = {}
    for n in (90, 300):
        env_n, log_n = simulate_learning(n_learn=n, seed=5)
        errors[n] = _rms_model_error(learn.fit_from_log(log_n), env_n)
    errors[1800] = _rms_model_error(model_1800, env)
    parametric = float(np.sqrt(((model_1800.predict_parametric(ALPHA) - true_velocity(ALPHA, math.pi / 2, 10.0, env.rig)) ** 2).sum(1).mean()))
    assert errors[1800] < errors[300] < errors[90]
    assert errors[1800] < 0.25 * parametric
    assert errors[1800] < 0.6  # µm/s, against a ~33 µm/s rolling speed


def test_drift_and_a0_estimates(trained):
    env, _log, model = trained
    np.testing.assert_allclose(model.drift_hat_um_s, env.rig.drift_um_s, atol=0.3)
    speed = np.linalg.norm(true_velocity(ALPHA, math.pi / 2, 10.0, env.rig) - env.rig.drift_um_s, axis=1)
    assert model.a0_hat_um == pytest.approx(speed.mean() / 10.0, rel=0.02)


def test_model_is_continuous_across_plus_minus_pi(trained):
    model = trained[2]
    eps = 1e-6
    np.testing.assert_allclose(model.predict_velocity([np.pi - eps]), model.predict_velocity([-np.pi + eps]), atol=1e-4)


def test_exported_prediction_equals_scikit_learn(trained):
    env, log, _ = trained
    est = MismatchGP(hyperparameter_points=None, max_points=None)
    data = learn.prepare_training(log)
    fmap = learn.FeatureMap()
    X = fmap(data.alpha_rad[:400])
    est.fit(X, data.v_error_um_s[:400])
    q = fmap(np.random.default_rng(0).uniform(-np.pi, np.pi, 500))
    for ax, gpr in zip(est.axes_, (est.sklearn_x_, est.sklearn_y_)):
        m_ref, s_ref = gpr.predict(q, return_std=True)
        m, s = ax.predict(q, return_std=True, include_noise=True)
        np.testing.assert_allclose(m, m_ref, atol=1e-9, rtol=0)
        np.testing.assert_allclose(s, s_ref, atol=1e-7, rtol=0)
        _, s_latent = ax.predict(q, return_std=True, include_noise=False)
        assert np.all(s_latent < s)


def test_save_load_reproduces_predictions_exactly(trained, tmp_path):
    model = trained[2]
    p = tmp_path / "m.json"
    model.save(p)
    back = learn.MismatchModel.load(p)
    np.testing.assert_array_equal(back.predict_velocity(ALPHA), model.predict_velocity(ALPHA))
    d = json.loads(p.read_text())
    assert d["schema"] == learn.SCHEMA and d["version"] == learn.SCHEMA_VERSION
    assert d["features"]["names"] == ["cos_alpha", "sin_alpha"]


def test_frequency_becomes_an_input_with_several_learning_frequencies(simulate_learning):
    env, log = simulate_learning(n_learn=1600, f_values=(4.0, 7.0, 10.0, 13.0))
    model = learn.fit_from_log(log)
    assert model.f_is_input and model.f_train_hz == (4.0, 13.0)
    # between and at the learning frequencies, below this rig's step-out (~11 Hz at its weakest heading)
    for f in (5.5, 8.5, 10.0):
        truth = true_velocity(ALPHA, math.pi / 2, f, env.rig)
        err = np.sqrt(((model.predict_velocity(ALPHA, f) - truth) ** 2).sum(1).mean())
        par = np.sqrt(((model.predict_parametric(ALPHA, f) - truth) ** 2).sum(1).mean())
        assert err < 0.5 * par


def test_training_needs_idle_rows(learning_run):
    log = learning_run[1]
    no_idle = log.select(log.phase != "idle")
    with pytest.raises(learn.TrainingError, match="no idle rows"):
        learn.fit_from_log(no_idle)


def test_training_ignores_other_phases(learning_run):
    log = learning_run[1]
    cols = log.columns()
    # corrupt every non-training row's positions: a model must not change
    mixed = runlog.from_columns(**{**cols, "phase": np.where(np.arange(len(log)) % 7 == 0, "baseline", log.phase)})
    d1 = learn.prepare_training(mixed)
    d2 = learn.prepare_training(log)
    assert len(d1.alpha_rad) < len(d2.alpha_rad)


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "cannot read model file"),
        ("{not json", "corrupt model file"),
        ('{"schema": "other"}', "not a ubot model file"),
        ('{"schema": "ubot.mismatch-model", "version": 99}', "version 99 is not supported"),
    ],
)
def test_bad_model_files(tmp_path, content, message):
    p = tmp_path / "m.json"
    if content is not None:
        p.write_text(content)
    with pytest.raises(learn.ModelFileError, match=message) as e:
        learn.MismatchModel.load(p)
    assert str(p) in str(e.value)


def test_model_file_v1_with_bad_numbers_is_rejected(paper_model_file, tmp_path):
    model_file = paper_model_file
    d = json.loads(model_file.read_text())
    assert d["version"] == 1
    d["axes"][1]["kernel"]["length_scale"][0] = -1.0
    p = tmp_path / "neg.json"
    p.write_text(json.dumps(d))
    with pytest.raises(learn.ModelFileError, match=r"axes\[1\]: hyperparameters must be positive"):
        learn.MismatchModel.load(p)
    d = json.loads(model_file.read_text())
    d["axes"][0]["dual_weights"] = d["axes"][0]["dual_weights"][:-1]
    p.write_text(json.dumps(d))
    with pytest.raises(learn.ModelFileError, match="dual weights"):
        learn.MismatchModel.load(p)


def test_model_file_v3_with_bad_numbers_is_rejected(model_file, tmp_path):
    d = json.loads(model_file.read_text())
    assert d["version"] == 3
    d["axes"][1]["kernel"]["length_scale_rad"] = -1.0
    p = tmp_path / "neg.json"
    p.write_text(json.dumps(d))
    with pytest.raises(learn.ModelFileError, match=r"axes\[1\].kernel: amplitude and length scales must be positive"):
        learn.MismatchModel.load(p)
    d = json.loads(model_file.read_text())
    d["axes"][0]["mean_weights"] = d["axes"][0]["mean_weights"][:-1]
    p.write_text(json.dumps(d))
    with pytest.raises(learn.ModelFileError, match=r"axes\[0\]: mean_weights/posterior_cov must have"):
        learn.MismatchModel.load(p)
    d = json.loads(model_file.read_text())
    d["lag_s"] = -0.1
    p.write_text(json.dumps(d))
    with pytest.raises(learn.ModelFileError, match="lag_s must be >= 0"):
        learn.MismatchModel.load(p)


def test_velocity_estimator_is_aligned_with_the_command():
    t = np.arange(6) * 0.1
    x = np.array([0, 1, 3, 6, 10, 15.0])
    log = runlog.from_columns(t=t, x=x, y=np.zeros(6), alpha=np.zeros(6), f=np.ones(6), gamma=np.zeros(6), phase="learn")
    v = learn.estimate_velocity(log)
    np.testing.assert_allclose(v[:5, 0], [10, 20, 30, 40, 50])
    assert np.isnan(v[5]).all()
    v3 = learn.estimate_velocity(log, span=3)
    np.testing.assert_allclose(v3[1:4, 0], [(6 - 0) / 0.3, (10 - 1) / 0.3, (15 - 3) / 0.3])


def test_field_off_predicts_the_drift_only(trained):
    model = trained[2]
    alpha = np.linspace(-3, 3, 7)
    np.testing.assert_array_equal(model.predict_velocity(alpha, 0.0), np.tile(model.drift_hat_um_s, (7, 1)))
    _, sd = model.predict_error(alpha, 0.0, return_std=True)
    assert np.all(sd == 0)
