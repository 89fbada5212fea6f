"""``MismatchGP``: one scikit-learn GP per velocity axis, as a scikit-learn estimator."""
from __future__ import annotations

import warnings

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from .gp import GPR_JITTER, GpAxisParams


def _thin(n: int, k: int) -> np.ndarray:
    """``k`` indices spread evenly over ``range(n)`` (keeps the sweep's coverage of α)."""
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))


class MismatchGP(RegressorMixin, BaseEstimator):
    """One scikit-learn GP per velocity axis for the velocity error ``v_e(α[, f])``.

    ``fit(X, y)``: ``X`` is (N, d) GP features (see ``FeatureMap``), ``y`` (N, 2) velocity
    errors in µm/s.  ``predict(X, return_std=False)`` gives (N, 2) means (and stds).

    Parameters: ``length_scale`` initial RBF length scale (feature units),
    ``n_restarts_optimizer`` and ``random_state`` as in scikit-learn, ``max_points`` the
    most training points kept (evenly thinned in order, for O(N³) fitting), and
    ``hyperparameter_points``: the marginal likelihood is maximised on at most that many
    evenly thinned points, then the posterior is conditioned on all points with those
    hyperparameters (each likelihood step costs O(n³): 600 points make the fit ~25× faster
    than 1800 with nearly the same hyperparameters; ``None`` uses all points).
    """

    def __init__(self, length_scale=0.5, n_restarts_optimizer=0, random_state=0, max_points=2000,
                 hyperparameter_points=600):
        self.length_scale = length_scale
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state
        self.max_points = max_points
        self.hyperparameter_points = hyperparameter_points

    def fit(self, X, y):
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        if X.ndim != 2 or y.shape != (X.shape[0], 2):
            raise ValueError(f"MismatchGP.fit: X must be (N, d) and y (N, 2); got {X.shape} and {y.shape}")
        if X.shape[0] < 3:
            raise ValueError(f"MismatchGP.fit: need at least 3 samples, got {X.shape[0]}")
        if self.max_points and X.shape[0] > self.max_points:
            keep = _thin(X.shape[0], self.max_points)
            X, y = X[keep], y[keep]
        hp = self.hyperparameter_points
        hp_rows = _thin(X.shape[0], hp) if hp and X.shape[0] > hp else slice(None)
        d = X.shape[1]
        self.axes_ = []
        for axis in range(2):
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
                np.full(d, float(self.length_scale)), (1e-2, 1e2)
            ) + WhiteKernel(0.1, (1e-8, 1e1))
            gpr = GaussianProcessRegressor(
                kernel=kernel,
                alpha=GPR_JITTER,
                normalize_y=True,
                n_restarts_optimizer=self.n_restarts_optimizer,
                random_state=self.random_state,
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gpr.fit(X[hp_rows], y[hp_rows, axis])
                if not isinstance(hp_rows, slice):
                    gpr = GaussianProcessRegressor(
                        kernel=gpr.kernel_, alpha=GPR_JITTER, normalize_y=True, optimizer=None
                    ).fit(X, y[:, axis])
            self.axes_.append(GpAxisParams.from_sklearn(gpr))
            if axis == 0:
                self.sklearn_x_ = gpr
            else:
                self.sklearn_y_ = gpr
        self.n_features_in_ = d
        return self

    def predict(self, X, return_std=False, include_noise=True):
        X = np.asarray(X, dtype=float)
        outs = [ax.predict(X, return_std=return_std, include_noise=include_noise) for ax in self.axes_]
        if not return_std:
            return np.column_stack(outs)
        return np.column_stack([o[0] for o in outs]), np.column_stack([o[1] for o in outs])
