"""The compiled core ``ubot._core`` is built, imported and agrees with the Python reference."""
import numpy as np
import pytest

import ubot


def test_core_is_built_and_imported():
    assert ubot.HAVE_CORE, "ubot._core was not built: pip install . must compile cpp_core"


def test_core_gp_mean_equals_python_reference(trained):
    core = pytest.importorskip("ubot._core")
    model = trained[2]
    feats = model.features(np.random.default_rng(0).uniform(-np.pi, np.pi, 1000))
    for ax in model.axes:
        m_cpp = core.gp_mean(ax.inputs, ax.dual_weights, ax.length_scale, ax.constant, ax.y_mean, ax.y_std, feats)
        np.testing.assert_allclose(m_cpp, ax.predict(feats), atol=1e-9, rtol=0)
