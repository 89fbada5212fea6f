"""Parity of the C++ core with scikit-learn and with brute force (run from ctest too).

Models of N = 100 and 1800 support points (the size of the paper's sweep), fixed-f and free-f, are fitted by scikit-learn's
GaussianProcessRegressor with fixed hyperparameters (the O(N³) optimiser would dominate
the run; parity is about the posterior, not the fit), exported, and read by the core.
"""
import json

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from ubot import control, learn

core = pytest.importorskip("ubot._core")


def _fitted_model(n, use_f, seed=0):
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(-np.pi, np.pi, n)
    f = rng.uniform(4.0, 14.0, n) if use_f else np.full(n, 10.0)
    fmap = learn.FeatureMap(use_f=use_f, f_offset_hz=4.0 if use_f else 0.0, f_scale_hz=10.0 if use_f else 1.0)
    X = fmap(alpha, f)
    y = np.column_stack([2.0 * np.sin(alpha + 0.3) + 0.1 * f, 1.5 * np.cos(2 * alpha) - 0.05 * f]) + rng.normal(0, 1.0, (n, 2))
    axes = []
    gprs = []
    for k in range(2):
        ls = [0.7, 0.6, 0.5][: X.shape[1]]
        kernel = ConstantKernel(1.2) * RBF(ls) + WhiteKernel(0.3)
        gpr = GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=None).fit(X, y[:, k])
        axes.append(learn.GpAxisParams.from_sklearn(gpr))
        gprs.append(gpr)
    model = learn.MismatchModel(a0_hat_um=3.2, drift_hat_um_s=np.array([1.0, -0.5]), gamma_rad=np.pi / 2,
                                f_train_hz=(4.0, 14.0) if use_f else (10.0, 10.0), features=fmap, axes=axes)
    return model, gprs, fmap


@pytest.mark.parametrize("use_f", [False, True], ids=["fixed-f", "free-f"])
@pytest.mark.parametrize("n", [100, pytest.param(1800, marks=pytest.mark.slow)])
def test_mean_and_std_match_scikit_learn(n, use_f, tmp_path):
    model, gprs, fmap = _fitted_model(n, use_f)
    path = tmp_path / "m.json"
    model.save(path)
    cm = core.Model.load(str(path))
    cm.prepare_std()
    rng = np.random.default_rng(1)
    alpha = rng.uniform(-np.pi, np.pi, 10_000)
    f = rng.uniform(4.0, 14.0, 10_000) if use_f else np.full(10_000, 10.0)
    mean, sd = cm.predict(alpha, f, True, True)
    X = fmap(alpha, f)
    for k, gpr in enumerate(gprs):
        m_ref, s_ref = gpr.predict(X, return_std=True)
        assert np.abs(mean[:, k] - m_ref).max() <= 1e-9
        assert np.abs(sd[:, k] - s_ref).max() <= 1e-7
    _, sd_latent = cm.predict(alpha, f, True, False)
    assert np.all(sd_latent < sd)


def test_core_reads_what_python_writes_and_refuses_garbage(tmp_path):
    model, _, _ = _fitted_model(50, False)
    p = tmp_path / "m.json"
    model.save(p)
    d = json.loads(p.read_text())
    d["axes"][0]["kernel"]["noise_level"] = -1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"bad.json.axes\[0\]: hyperparameters must be positive"):
        core.Model.load(str(bad))
    with pytest.raises(ValueError, match="cannot read model file"):
        core.Model.load(str(tmp_path / "none.json"))


@pytest.mark.parametrize("path", ["exact", "fast"])
def test_solve_never_above_a_dense_grid(trained, path):
    """Random desired velocities with |v_d| up to 1.5·â0·f against a 100 000-point grid."""
    model = trained[2]
    solver = control.HeadingSolver(model, 10.0, backend="core", path=path)
    cm = control.core_model(model)
    rng = np.random.default_rng(7)
    n = 3000
    r = 1.5 * model.a0_hat_um * 10.0 * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(-np.pi, np.pi, n)
    vd = np.column_stack([r * np.cos(th), r * np.sin(th)])
    alpha = solver.solve(vd)
    grid = np.linspace(-np.pi, np.pi, 100_000, endpoint=False)
    vg = cm.velocity(grid, np.full(grid.size, 10.0))
    j_solve = ((cm.velocity(alpha, np.full(n, 10.0)) - vd) ** 2).sum(1)
    for lo in range(0, n, 100):
        chunk = vd[lo:lo + 100]
        j_grid = ((vg[None, :, :] - chunk[:, None, :]) ** 2).sum(2).min(1)
        assert np.all(j_solve[lo:lo + 100] <= j_grid * (1 + 1e-9) + 1e-12)


def test_nan_input_gives_error_status_not_nan_heading(trained):
    cm = control.core_model(trained[2])
    s = core.HeadingSolver(cm, 10.0)
    alpha, f, cost, v, status = s.solve(np.array([[np.nan, 1.0], [1.0, 2.0]]))
    assert status[0] != 0 and status[1] == 0
    assert np.isfinite(alpha[1])
    with pytest.raises(ValueError, match="not finite"):
        control.HeadingSolver(trained[2], 10.0, backend="core").solve([[np.inf, 0.0]])


@pytest.mark.slow
def test_free_frequency_solve_reaches_speeds_fixed_f_cannot(simulate_learning):
    from ubot.sim import nominal_velocity, true_velocity

    env, log = simulate_learning(n_learn=1600, f_values=(4.0, 7.0, 10.0, 13.0))
    model = learn.fit_from_log(log)
    solver = control.FreeFrequencySolver(model, 4.0, 11.0)
    alpha_ref = np.linspace(-np.pi, np.pi, 48, endpoint=False)
    vd = nominal_velocity(alpha_ref, 8.0, env.a0_nominal_um)
    a_free, f_free = solver.solve(vd)
    assert np.all((f_free >= 4.0) & (f_free <= 11.0))
    a_fixed = control.HeadingSolver(model, 8.0).solve(vd)
    err_free = np.linalg.norm(true_velocity(a_free, np.pi / 2, f_free, env.rig) - vd, axis=1).mean()
    err_fixed = np.linalg.norm(true_velocity(a_fixed, np.pi / 2, 8.0, env.rig) - vd, axis=1).mean()
    assert err_free < 0.5 * err_fixed
    with pytest.raises(ValueError, match="more than one frequency"):
        env2, log2 = simulate_learning(n_learn=300)
        control.FreeFrequencySolver(learn.fit_from_log(log2), 4.0, 11.0)

    # κ: the minimum of |v − v_d|² + κ·(σx² + σy²) over (α, f), the same cost the Python model gives
    kappa = 50.0
    cautious = control.FreeFrequencySolver(model, 4.0, 11.0, kappa=kappa)
    a_k, f_k = cautious.solve(vd)
    assert np.all((f_k >= 4.0) & (f_k <= 11.0))
    core = cautious._core
    for a, f, v in zip(a_k[:6], f_k[:6], vd[:6]):
        assert core.cost(a, f, *v) == pytest.approx(control.cost(model, a, v, f, kappa=kappa)[0], rel=1e-8)
    ga, gf = np.meshgrid(np.linspace(-np.pi, np.pi, 721), np.linspace(4.0, 11.0, 29))
    mean, sd = model.predict_velocity(ga.ravel(), gf.ravel(), return_std=True)
    var = (sd ** 2).sum(1)
    _m0, sd0 = model.predict_velocity(a_free, f_free, return_std=True)
    _mk, sdk = model.predict_velocity(a_k, f_k, return_std=True)
    for i, v in enumerate(vd):
        j_grid = (((mean - v) ** 2).sum(1) + kappa * var).min()
        assert core.cost(a_k[i], f_k[i], *v) <= j_grid * (1 + 1e-9) + 1e-9
    # the penalised optimum never has more variance than the plain one, and here has less
    assert np.all((sdk ** 2).sum(1) <= (sd0 ** 2).sum(1) * (1 + 1e-6) + 1e-12)
    assert np.mean((sdk ** 2).sum(1)) < np.mean((sd0 ** 2).sum(1))
