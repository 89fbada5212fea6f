"""The true plant's best command (``sim.oracle``): the batch solve and the loop's one-frame form."""
import dataclasses

import numpy as np

from ubot.sim import RigParams, drift_at, true_velocity
from ubot.sim.oracle import BestCommand, best_commands

GAMMA = np.pi / 2


def _changing_rig():
    return dataclasses.replace(RigParams.mismatched(), drift_change_at_s=5.0, drift_step_um_s=(2.0, -1.5),
                               drift_ramp_um_s2=(0.1, 0.05))


def test_best_command_beats_every_heading_of_a_finer_grid():
    rig = RigParams.mismatched()
    v_des = 33.0 * np.column_stack([np.cos(np.linspace(0, 6, 40)), np.sin(np.linspace(0, 6, 40))])
    a, f, miss = best_commands(v_des, rig, GAMMA, 10.0)
    fine = -np.pi + 2 * np.pi * np.arange(8 * 4096) / (8 * 4096)  # holds the 4096 headings
    v = true_velocity(fine, GAMMA, np.full(fine.size, 10.0), rig)
    fine_miss = np.sqrt(((v[None] - v_des[:, None]) ** 2).sum(-1)).min(1)
    assert np.all(f == 10.0)
    # the 4096-heading grid is within its documented 0.03 um/s of the finer one
    assert np.all(miss >= fine_miss - 1e-9) and np.all(miss - fine_miss < 0.03)
    np.testing.assert_allclose(np.hypot(*(true_velocity(a, GAMMA, f, rig) - v_des).T), miss, atol=1e-9)


def test_one_frame_form_adds_the_drift_at_its_time():
    rig = _changing_rig()
    best = BestCommand(rig, GAMMA, 10.0)
    rng = np.random.default_rng(3)
    for t in (0.0, 4.9, 5.0, 12.5):
        for v in rng.normal(0.0, 8.0, (5, 2)):
            aim = v - (drift_at(rig, t) - drift_at(rig, 0.0))  # the batch form knows the rig at time 0
            a_batch, _, _ = best_commands(aim, rig, GAMMA, 10.0)
            assert best(t, v) == (float(a_batch[0]), 10.0)
    # after the step the same wish needs another heading
    v = np.array([8.0, 0.0])
    assert best(4.0, v)[0] != best(6.0, v)[0]
