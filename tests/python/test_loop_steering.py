"""The loop's steering: eq. 7 / eq. 14 headings, and f as a speed input in closed loop."""
import numpy as np
import pytest

from ubot import control
from ubot.control.steering import Steering, nominal_model


@pytest.fixture(scope="module")
def model(trained):
    return trained[2]


def test_fixed_f_steering_is_the_solvers(model):
    v = np.array([20.0, -25.0])
    a, f = Steering(model, model.f_fixed_hz, "corrected")(v)
    assert f == model.f_fixed_hz
    assert a == pytest.approx(control.HeadingSolver(model, model.f_fixed_hz).solve(v[None])[0], abs=1e-9)
    a, f = Steering(model, model.f_fixed_hz, "baseline")(v)
    assert a == pytest.approx(control.baseline_heading(model, v[None])[0])


@pytest.mark.parametrize("scale", [0.5, 1.0, 1.3])
def test_vary_f_reaches_slower_and_faster_velocities(model, scale):
    f0 = model.f_fixed_hz
    steer = Steering(model, f0, "corrected", vary_f=True)
    for heading in np.linspace(-np.pi, np.pi, 9)[:-1]:
        v_des = scale * model.a0_hat_um * f0 * np.array([np.cos(heading), np.sin(heading)]) + model.drift_hat_um_s
        a, f = steer(v_des)
        # the model, scaled by eq. 2, predicts v_des back
        v0 = model.predict_velocity(np.array([a]), f0)[0] - model.drift_hat_um_s
        v_pred = (f / f0) * v0 + model.drift_hat_um_s
        assert np.linalg.norm(v_pred - v_des) < 0.02 * model.a0_hat_um * f0
        assert f == pytest.approx(scale * f0, rel=0.1)


def test_vary_f_keeps_f_in_range(model):
    f0 = model.f_fixed_hz
    steer = Steering(model, f0, "corrected", vary_f=True)
    _a, f = steer(np.array([500.0, 0.0]))
    assert f == pytest.approx(1.5 * f0)
    _a, f = steer(model.drift_hat_um_s)  # stand still: as slow as allowed
    assert f == pytest.approx(0.25 * f0)


def test_nominal_model_steers_by_eq2():
    m = nominal_model(10.0)
    a, f = Steering(m, 10.0, "baseline", vary_f=True)(np.array([0.0, 18.85]))
    assert a == pytest.approx(np.pi / 2) and f == pytest.approx(18.85 / m.a0_hat_um)
