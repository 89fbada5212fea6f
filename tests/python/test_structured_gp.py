"""The structured GP against scikit-learn's dense GP (same kernel, noise and data) and
against dense numpy for the correlated noise; its kernel truncation; its noise and lag
estimates on simulated rigs."""
import dataclasses
import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from ubot.learn import learner, spectral, structured
from ubot.learn.noise import TridiagNoise
from ubot.learn.posterior import SpectralAxis
from ubot.sim import RigParams

JITTER = 1e-10  # scikit-learn's alpha


def _data(use_f: bool, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, n)
    f_points = np.array([0.0, 1 / 3, 2 / 3, 1.0]) if use_f else np.zeros(1)
    group = rng.integers(0, f_points.size, n)
    f = f_points[group]
    y = 2 * np.sin(a) + np.cos(2 * a) * (1 + f) + 0.3 * np.sin(5 * a) + rng.normal(0, 0.4, n)
    return a, f, group, f_points, y


def _sklearn(a, f, y, use_f, amp, ell, ellf, white):
    x = np.column_stack([np.cos(a), np.sin(a)] + ([f] if use_f else []))
    kernel = ConstantKernel(amp) * RBF([ell, ell, ellf] if use_f else ell) + WhiteKernel(white)
    return x, GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None).fit(x, y)


def _structured(a, group, f_points, n):
    design = structured.Design(spectral.circle_features(a, spectral.harmonics_needed(spectral.ELL_MIN)), group, f_points)
    noise = TridiagNoise(np.ones(n), np.zeros(n - 1, bool), ("white",), jitter=JITTER)
    return design, noise


CASES = [pytest.param(False, 1.7, 0.6, 0.8, 0.09, id="fixed-f"), pytest.param(True, 1.7, 0.6, 0.8, 0.09, id="f-input")]
CASES += [pytest.param(use_f, *hp, marks=pytest.mark.slow, id=f"{'f-input' if use_f else 'fixed-f'}-{hp}")
          for use_f in (False, True) for hp in ((0.4, 0.2, 0.3, 0.5), (3.0, 2.5, 4.0, 0.02), (5.0, 0.15, 0.1, 1e-3))]


@pytest.mark.parametrize("use_f, amp, ell, ellf, white", CASES)
def test_likelihood_and_gradient_match_scikit_learn(use_f, amp, ell, ellf, white):
    """To 1e-8 relative: the likelihood, and the gradient relative to its norm (a component
    that is a near-cancellation of large terms is only as accurate as scikit-learn's dense
    trace: for the first case Richardson-extrapolated differences agree with ours to 4e-11
    and with scikit-learn's to 6e-8)."""
    n = 1500
    a, f, group, f_points, y = _data(use_f, n)
    _x, gpr = _sklearn(a, f, y, use_f, amp, ell, ellf, white)
    ref, ref_grad = gpr.log_marginal_likelihood(gpr.kernel_.theta, eval_gradient=True)
    design, noise = _structured(a, group, f_points, n)
    theta = [math.log(amp), math.log(ell)] + ([math.log(ellf)] if use_f else [])
    lml, g_noise, g_axes = structured.total_lml(design, noise, y[:, None], [white], [np.array(theta)])
    # scikit-learn's RBF has one length scale per feature: cos and sin share ours
    ref_grad = (np.array([ref_grad[0], ref_grad[1] + ref_grad[2], ref_grad[3], ref_grad[4]]) if use_f else ref_grad)
    assert abs(lml - ref) <= 1e-8 * abs(ref)
    np.testing.assert_allclose(np.concatenate([g_axes[0], g_noise]), ref_grad, rtol=0,
                               atol=1e-8 * np.linalg.norm(ref_grad))


@pytest.mark.parametrize("use_f", [False, True])
def test_posterior_mean_and_std_match_scikit_learn(use_f):
    n = 1200
    amp, ell, ellf, white = 2.2, 0.45, 0.6, 0.16
    a, f, group, f_points, y = _data(use_f, n, seed=3)
    _x, gpr = _sklearn(a, f, y, use_f, amp, ell, ellf, white)
    design, noise = _structured(a, group, f_points, n)
    stats = structured.noise_stats(design, noise, [white], y[:, None])
    theta = np.log([amp, ell] + ([ellf] if use_f else []))
    post = structured.axis_lml(stats, 0, theta, f_points)
    axis = SpectralAxis.from_posterior(post, observation_var=white + JITTER, y_mean=0.0)
    rng = np.random.default_rng(9)
    qa = rng.uniform(-np.pi, np.pi, 400)
    qf = rng.uniform(-0.1, 1.1, 400) if use_f else np.zeros(400)  # between and beyond the training f
    xq = np.column_stack([np.cos(qa), np.sin(qa)] + ([qf] if use_f else []))
    m_ref, s_ref = gpr.predict(xq, return_std=True)
    m, s = axis.predict(xq, return_std=True, include_noise=True)
    np.testing.assert_allclose(m, m_ref, atol=1e-9 * np.abs(m_ref).max(), rtol=0)
    np.testing.assert_allclose(s, s_ref, atol=1e-7 * s_ref.max(), rtol=0)


@pytest.mark.parametrize("ell", [spectral.ELL_MIN, 0.3, 1.0, 5.0, spectral.ELL_MAX])
def test_truncated_bessel_series_is_the_dense_kernel(ell):
    a = np.linspace(-np.pi, np.pi, 181)
    k = spectral.harmonics_needed(ell)
    phi = spectral.circle_features(a, k)
    approx = (phi * spectral.spectral_weights(ell, k)) @ phi.T
    np.testing.assert_allclose(approx, spectral.dense_circle_kernel(a, a, 1.0, ell), atol=1e-10, rtol=0)
    # one harmonic fewer is not enough (K is the smallest that meets the tolerance)
    if k > 0:
        phi = spectral.circle_features(a, k - 1)
        fewer = (phi * spectral.spectral_weights(ell, k - 1)) @ phi.T
        assert np.abs(fewer - spectral.dense_circle_kernel(a, a, 1.0, ell)).max() > spectral.TAIL_TOL / 2


@pytest.mark.parametrize("ell", [spectral.ELL_MIN, 0.3, 1.0, 5.0, spectral.ELL_MAX])
def test_core_fixed_f_axis_is_the_numpy_one(ell):
    """At fixed f the core computes each axis (``_core.circle_axis_lml``): the same
    likelihood, gradient and posterior as the numpy version, amplitudes over 8 decades."""
    n = 900
    a, _f, group, f_points, y = _data(False, n, seed=5)
    design, _ = _structured(a, group, f_points, n)
    rng = np.random.default_rng(1)
    noise = TridiagNoise(np.full(n, 1 / 30), rng.random(n - 1) > 0.05, ("tracking", "process"))
    stats = structured.noise_stats(design, noise, [0.01, 0.05], y[:, None])
    for amp in (1e-4, 1.0, 1e4):
        theta = np.log([amp, ell])
        core = structured.axis_lml(stats, 0, theta, f_points)
        ref = structured.axis_lml_numpy(stats, 0, theta, f_points)
        assert core.n_harmonics == ref.n_harmonics
        assert abs(core.lml - ref.lml) <= 1e-12 * abs(ref.lml)
        np.testing.assert_allclose(core.grad, ref.grad, rtol=0, atol=1e-9 * max(1.0, np.abs(ref.grad).max()))
        for got, want in ((core.mean_u, ref.mean_u), (core.chol, ref.chol), (core.sqrt_lam, ref.sqrt_lam),
                          (core.beta, ref.beta)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())
    with pytest.raises(structured.lapack.NotPositiveDefinite):
        structured.axis_lml(dataclasses.replace(stats, gram=-stats.gram), 0, np.log([1e4, ell]), f_points)


def test_correlated_noise_likelihood_and_gradient_match_dense_numpy():
    rng = np.random.default_rng(3)
    n = 300
    a = np.cumsum(rng.normal(0, 0.05, n))
    f_points = np.array([0.0, 0.5, 1.0])
    group = np.repeat([0, 1, 2, -1], [100, 90, 60, 50])
    dt = np.full(n, 1 / 30) * (1 + 0.05 * rng.random(n))
    adjacent = np.ones(n - 1, bool)
    adjacent[[99, 189, 249]] = False
    y = np.column_stack([np.sin(a), np.cos(2 * a)]) + rng.normal(0, 3, (n, 2))
    phi = spectral.circle_features(a, spectral.harmonics_needed(spectral.ELL_MIN))
    phi[group < 0] = 0
    design = structured.Design(phi, group, f_points, structured.chain_groups(group, adjacent))
    noise = TridiagNoise(dt, adjacent, ("tracking", "process"))
    th_noise = np.log([0.01, 0.04])
    th_axes = [np.log([2.0, 0.7, 0.5]), np.log([1.0, 1.3, 2.0])]

    def dense(thn, tha):
        d, o = noise.bands(np.exp(thn))
        r = np.diag(d) + np.diag(o, 1) + np.diag(o, -1)
        g = np.where(group < 0, 0, group)
        total = 0.0
        for axis in range(2):
            amp, ell, ellf = np.exp(tha[axis])
            kf = spectral.f_gram(f_points, f_points, ellf)[g][:, g]
            k = spectral.dense_circle_kernel(a, a, amp, ell) * kf * np.outer(group >= 0, group >= 0)
            c = k + r
            total += -0.5 * y[:, axis] @ np.linalg.solve(c, y[:, axis]) - 0.5 * np.linalg.slogdet(c)[1]
        return total - n * math.log(2 * math.pi)

    lml, g_noise, g_axes = structured.total_lml(design, noise, y, np.exp(th_noise), th_axes)
    assert lml == pytest.approx(dense(th_noise, th_axes), rel=1e-12)
    h = 1e-5
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (dense(th_noise + e, th_axes) - dense(th_noise - e, th_axes)) / (2 * h)
        assert g_noise[j] == pytest.approx(fd, rel=1e-6)
    for axis in range(2):
        for j in range(3):
            up = [t.copy() for t in th_axes]
            dn = [t.copy() for t in th_axes]
            up[axis][j] += h
            dn[axis][j] -= h
            fd = (dense(th_noise, up) - dense(th_noise, dn)) / (2 * h)
            assert g_axes[axis][j] == pytest.approx(fd, rel=1e-6, abs=1e-7)


def _learning_log(simulate_learning, lag_frames=0.0, seed=1):
    rig = dataclasses.replace(RigParams.mismatched(), command_lag_s=lag_frames / 30.0)
    return simulate_learning(rig=rig, seed=seed)


def test_learned_noise_is_the_simulators(trained):
    env, _log, model = trained
    assert model.noise["tracking_um"] == pytest.approx(env.rig.tracking_noise_um, rel=0.2)
    assert model.noise["process_um2_s"] == pytest.approx(2 * env.rig.diffusion_um2_s, rel=0.2)
    assert model.training["warnings"] == []


@pytest.mark.parametrize("lag_frames", [2.6])
def test_lag_is_recovered(simulate_learning, lag_frames):
    env, log = _learning_log(simulate_learning, lag_frames)
    est = learner.estimate_lag(log)
    assert est["lag_frames"] == pytest.approx(lag_frames, abs=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("lag_frames", [0.0, 1.0, 1.5, 3.3, 4.0])
def test_lag_is_recovered_over_the_range(simulate_learning, lag_frames):
    env, log = _learning_log(simulate_learning, lag_frames, seed=2)
    assert learner.estimate_lag(log)["lag_frames"] == pytest.approx(lag_frames, abs=0.5)
