"""The twin's coil plant against the simulator's mean-velocity physics."""
import math

import numpy as np
import pytest

from ubot.sim.physics import RigParams, field_eq1, rolling_velocity
from ubot.twin.plant import CoilPlant

RATE_HZ = 2500.0  # the twin's drive stream: every 4th tick of the 10 kHz synthesis


def _quiet(rig: RigParams) -> RigParams:
    return RigParams(**{**rig.__dict__, "brownian": False, "drift_um_s": (0.0, 0.0)})


def _mean_velocity(plant, alpha, f, amplitude, settle_s=0.5, span_s=2.0):
    t = np.arange(0.0, settle_s + span_s, 1.0 / RATE_HZ)
    drives = np.repeat(amplitude * field_eq1(alpha, math.pi / 2, f, t), 2, axis=1)  # both coils of a pair
    k = int(settle_s * RATE_HZ)
    plant.advance(t[:k], drives[:k])
    p0 = np.array(plant.position_um)
    plant.advance(t[k:], drives[k:])
    return (np.array(plant.position_um) - p0) / (t[-1] - t[k - 1])


@pytest.mark.parametrize("f_hz", [5.0, 10.0])
@pytest.mark.parametrize("alpha", np.linspace(-math.pi, math.pi, 7)[:-1])
def test_synchronous_rolling_matches_the_mean_model(alpha, f_hz):
    rig = _quiet(RigParams.mismatched())
    v = _mean_velocity(CoilPlant(rig, unit_drive=0.8, seed=1), alpha, f_hz, 0.8)
    np.testing.assert_allclose(v, rolling_velocity(alpha, math.pi / 2, f_hz, rig), atol=1e-6)


def test_above_step_out_the_dipole_slips_and_the_bot_slows():
    # Above step-out the free 3-D dipole leaves the field's plane, so it keeps more of its
    # speed than the planar Adler formula of the mean model says; both slip, though.
    rig = _quiet(RigParams.nominal())
    share = []
    for fac in (0.9, 1.2, 1.6, 2.0):
        f = fac * rig.f_stepout_hz
        v = _mean_velocity(CoilPlant(rig, unit_drive=0.8, seed=2), 0.3, f, 0.8, span_s=3.0)
        share.append(np.linalg.norm(v) / (rig.a0_um * f))
        assert np.linalg.norm(v) >= 0.99 * np.linalg.norm(rolling_velocity(0.3, math.pi / 2, f, rig))
    assert share[0] == pytest.approx(1.0, abs=0.01)  # synchronous below step-out
    assert share[1] < 0.9 and all(a > b for a, b in zip(share[1:], share[2:]))


def test_weaker_field_lowers_the_step_out():
    rig = _quiet(RigParams.nominal())
    f = 0.8 * rig.f_stepout_hz
    full = np.linalg.norm(_mean_velocity(CoilPlant(rig, unit_drive=0.8, seed=3), 0.0, f, 0.8))
    half = np.linalg.norm(_mean_velocity(CoilPlant(rig, unit_drive=0.8, seed=3), 0.0, f, 0.4))
    assert full == pytest.approx(rig.a0_um * f, rel=0.01)
    assert half < 0.6 * full  # at half amplitude the step-out is 0.5 f_so < f


def test_no_field_no_rolling_but_drift_and_diffusion():
    rig = RigParams.mismatched()
    p = CoilPlant(rig, seed=4)
    t = np.arange(0, 1.0, 1 / RATE_HZ)
    p.advance(t, np.zeros((len(t), 6)))
    assert p.position_um == [0.0, 0.0]
    steps = []
    for _ in range(2000):
        before = np.array(p.position_um)
        p.drift_and_diffuse(0.1)
        steps.append(np.array(p.position_um) - before)
    steps = np.array(steps)
    np.testing.assert_allclose(steps.mean(0) / 0.1, rig.drift_um_s, atol=0.05)
    np.testing.assert_allclose(steps.var(0) / (2 * 0.1), rig.diffusion_um2_s, rtol=0.1)


def test_coil_current_lags_its_drive_by_tau():
    p = CoilPlant(RigParams.nominal(), coil_tau_s=1e-3, seed=5)
    t = np.arange(0, 0.01, 1e-4)
    p.advance(t, np.tile([1.0, 1.0, 0, 0, 0, 0], (len(t), 1)))
    # a step held for ~9.9 ms: 1 - exp(-9.9) of the way
    assert p.current[0] == pytest.approx(1 - math.exp(-(t[-1] - t[0]) / 1e-3), rel=1e-9)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="unit_drive"):
        CoilPlant(RigParams.nominal(), unit_drive=0)
    with pytest.raises(ValueError, match="coil_tau_s"):
        CoilPlant(RigParams.nominal(), coil_tau_s=-1)
