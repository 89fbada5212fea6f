import numpy as np
import pytest

from ubot import control


@pytest.mark.parametrize("backend, path", [("python", "exact"), ("core", "exact"), ("core", "fast")])
def test_corrected_solve_equals_dense_grid(trained, backend, path):
    model = trained[2]
    rng = np.random.default_rng(1)
    speed = model.a0_hat_um * 10.0
    r = rng.uniform(0, 1.5 * speed, 150)
    th = rng.uniform(-np.pi, np.pi, 150)
    vd = np.column_stack([r * np.cos(th), r * np.sin(th)])
    solver = control.HeadingSolver(model, 10.0, backend=backend, path=path)
    assert solver.backend == backend
    alpha = solver.solve(vd)
    grid = np.linspace(-np.pi, np.pi, 20001)
    v_grid = model.predict_velocity(grid, 10.0)
    for a, v in zip(alpha, vd):
        j_star = control.cost(model, a, v, 10.0)[0]
        j_grid = ((v_grid - v) ** 2).sum(1).min()
        assert j_star <= j_grid * (1 + 1e-9) + 1e-12


def test_solve_across_the_wrap_at_plus_minus_pi(trained):
    model = trained[2]
    speed = model.a0_hat_um * 10.0
    v_grid = model.predict_velocity(np.linspace(-np.pi, np.pi, 100001), 10.0)
    for th in (np.pi - 1e-3, -np.pi + 1e-3, np.pi):
        v = speed * np.array([np.cos(th), np.sin(th)])
        a = control.HeadingSolver(model, 10.0).solve(v)[0]
        j_grid = ((v_grid - v) ** 2).sum(1).min()
        assert control.cost(model, a, v, 10.0)[0] <= j_grid * (1 + 1e-9) + 1e-12
        assert -np.pi <= a < np.pi


def test_baseline_inverts_the_model(trained):
    model = trained[2]
    alpha = np.linspace(-3, 3, 13)
    vd = model.predict_parametric(alpha, 10.0)
    np.testing.assert_allclose(control.baseline_heading(model, vd), alpha, atol=1e-12)
    np.testing.assert_allclose(control.baseline_frequency(model, vd), 10.0, rtol=1e-12)


def test_corrected_beats_baseline_on_the_true_rig(trained):
    env, _, model = trained
    from ubot.sim import nominal_velocity, true_velocity

    alpha_ref = np.linspace(-np.pi, np.pi, 60, endpoint=False)
    vd = nominal_velocity(alpha_ref, 10.0, env.a0_nominal_um)
    err = {}
    for m in ("baseline", "corrected"):
        a = control.solve(model, vd, method=m, f_hz=10.0)
        err[m] = np.linalg.norm(true_velocity(a, np.pi / 2, 10.0, env.rig) - vd, axis=1).mean()
    assert err["corrected"] < 0.8 * err["baseline"]


def test_solver_rejects_non_finite_input(trained):
    with pytest.raises(ValueError, match="not finite"):
        control.HeadingSolver(trained[2]).solve([[np.nan, 1.0]])


def test_uncertainty_penalty_changes_the_cost(trained):
    model = trained[2]
    v = np.array([30.0, 0.0])
    a = np.array([0.1])
    assert control.cost(model, a, v, 10.0, kappa=5.0)[0] > control.cost(model, a, v, 10.0)[0]
