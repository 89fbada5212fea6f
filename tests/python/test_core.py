"""The compiled core ``ubot._core`` is built, imported and agrees with the Python reference."""
import numpy as np
import pytest

import ubot


def test_core_is_built_and_imported():
    assert ubot.HAVE_CORE, "ubot._core was not built: pip install . must compile cpp_core"


def test_core_gp_mean_equals_python_reference(trained):
    from ubot.control.headings import core_model

    model = trained[2]
    alpha = np.random.default_rng(0).uniform(-np.pi, np.pi, 1000)
    f = np.full_like(alpha, model.f_fixed_hz)
    m_cpp, _ = core_model(model).predict(alpha, f)
    np.testing.assert_allclose(m_cpp, model.predict_error(alpha, f), atol=1e-9, rtol=0)


def test_core_takes_a_new_drift_for_every_heading_and_refuses_a_bad_one(trained):
    import json

    from ubot import _core
    from ubot.control.steering import Steering
    from ubot.learn.model import MismatchModel

    model = MismatchModel.from_json(json.loads(json.dumps(trained[2].to_json())), "<model>")  # a copy of its own
    core = _core.Model.parse(json.dumps(model.to_json()))
    alpha = np.linspace(-np.pi, np.pi, 7)
    f = np.full_like(alpha, model.f_fixed_hz)
    before = core.velocity(alpha, f)
    core.set_drift(np.asarray(model.drift_hat_um_s) + [2.0, -1.5])
    np.testing.assert_allclose(core.velocity(alpha, f) - before, np.tile([2.0, -1.5], (7, 1)), atol=1e-12)
    np.testing.assert_allclose(core.velocity(np.zeros(1), np.zeros(1))[0], np.asarray(model.drift_hat_um_s) + [2.0, -1.5])
    with pytest.raises(ValueError, match="set_drift: drift_um_s must be finite"):
        core.set_drift(np.array([np.nan, 0.0]))
    # the steering's solver follows the model's drift when refreshed (online learning)
    steer = Steering(model, model.f_fixed_hz, "corrected")
    v = np.array([20.0, 5.0])
    a0, _ = steer(v)
    model.drift_hat_um_s = np.asarray(model.drift_hat_um_s) + [4.0, 0.0]
    steer.refresh()
    a1, _ = steer(v + [4.0, 0.0])  # the same heading, now that the drift adds 4 um/s in x
    assert a1 == pytest.approx(a0, abs=2e-3)


def test_core_version_is_the_package_version():
    import tomllib
    from pathlib import Path

    core = pytest.importorskip("ubot._core")
    pyproject = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert ubot.__version__ == core.__version__ == pyproject["project"]["version"]


def test_csv_rows_are_exact_and_match_repr():
    core = pytest.importorskip("ubot._core")
    rng = np.random.default_rng(3)
    m = np.concatenate([rng.normal(0, 30, (500, 3)), [[0.0, -2.0, 1e-300], [1e300, 0.1, 5e-324]]])
    text = core.format_csv_rows(m)
    back = np.array([[float(c) for c in line.split(",")] for line in text.splitlines()])
    assert np.array_equal(back, m)  # every value round-trips exactly
    assert text.splitlines()[-2] == "0.0,-2.0,1e-300"
