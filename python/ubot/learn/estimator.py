"""``MismatchGP``: one scikit-learn GP per output column, as a scikit-learn estimator.

It follows scikit-learn's conventions (``check_estimator`` passes, see
``tests/python/test_sklearn.py``): ``fit(X, y)`` takes ``y`` of shape (N,) or (N, k) and
``predict`` returns the same shape; inputs are validated by ``validate_data``;
``predict`` before ``fit`` raises ``NotFittedError``.  For the mismatch, ``X`` are the GP
features (``FeatureMap``: cos α, sin α[, f scaled]) and ``y`` the (N, 2) velocity errors
(µm/s).
"""
from __future__ import annotations

import warnings

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.utils.validation import check_is_fitted, validate_data

from .gp import GPR_JITTER, GpAxisParams


def _thin(n: int, k: int) -> np.ndarray:
    """``k`` indices spread evenly over ``range(n)`` (keeps the sweep's coverage of α)."""
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))


def _kernel(d: int, length_scale: float):
    return ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.full(d, float(length_scale)), (1e-2, 1e2)) + WhiteKernel(
        0.1, (1e-8, 1e1))


class MismatchGP(RegressorMixin, BaseEstimator):
    """One scikit-learn GP per output column for the velocity error ``v_e(α[, f])``.

    ``fit(X, y)``: ``X`` (N, d) GP features (see ``FeatureMap``), ``y`` (N,) or (N, k)
    targets (the mismatch: (N, 2) velocity errors in µm/s).  ``predict(X, return_std=False)``
    gives means (and stds) of ``y``'s shape.

    Parameters: ``length_scale`` initial RBF length scale (feature units),
    ``n_restarts_optimizer`` and ``random_state`` as in scikit-learn, ``max_points`` the
    most training points kept (evenly thinned in order, for O(N³) fitting), and
    ``hyperparameter_points``: the marginal likelihood is maximised on at most that many
    evenly thinned points, then the posterior is conditioned on all points with those
    hyperparameters (each likelihood step costs O(n³): 600 points make the fit ~25× faster
    than 1800 with nearly the same hyperparameters; ``None`` uses all points).

    Learned attributes: ``estimators_`` (one fitted ``GaussianProcessRegressor`` per output
    column), ``axes_`` (the same in exported form, ``GpAxisParams``), ``n_features_in_``,
    ``n_outputs_``; ``sklearn_x_``/``sklearn_y_`` name the first two estimators.
    """

    def __init__(self, length_scale=0.5, n_restarts_optimizer=0, random_state=0, max_points=2000,
                 hyperparameter_points=600):
        self.length_scale = length_scale
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state
        self.max_points = max_points
        self.hyperparameter_points = hyperparameter_points

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True  # (N, k) targets: one GP per column
        return tags

    def fit(self, X, y):
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        self._y_1d = y.ndim == 1
        y2 = y[:, None] if y.ndim == 1 else y
        if self.max_points and X.shape[0] > self.max_points:
            keep = _thin(X.shape[0], self.max_points)
            X, y2 = X[keep], y2[keep]
        hp = self.hyperparameter_points
        hp_rows = _thin(X.shape[0], hp) if hp and X.shape[0] > hp else slice(None)
        self.estimators_, self.axes_ = [], []
        for axis in range(y2.shape[1]):
            gpr = GaussianProcessRegressor(kernel=_kernel(X.shape[1], self.length_scale), alpha=GPR_JITTER,
                                           normalize_y=True, n_restarts_optimizer=self.n_restarts_optimizer,
                                           random_state=self.random_state)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gpr.fit(X[hp_rows], y2[hp_rows, axis])
                if not isinstance(hp_rows, slice):
                    gpr = GaussianProcessRegressor(kernel=gpr.kernel_, alpha=GPR_JITTER, normalize_y=True,
                                                   optimizer=None).fit(X, y2[:, axis])
            self.estimators_.append(gpr)
            self.axes_.append(GpAxisParams.from_sklearn(gpr))
        self.n_outputs_ = y2.shape[1]
        return self

    @property
    def sklearn_x_(self):
        return self.estimators_[0]

    @property
    def sklearn_y_(self):
        return self.estimators_[1]

    def predict(self, X, return_std=False, include_noise=True):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        outs = [ax.predict(X, return_std=return_std, include_noise=include_noise) for ax in self.axes_]
        shape = (lambda cols: cols[0]) if self._y_1d else np.column_stack
        if not return_std:
            return shape(outs)
        return shape([o[0] for o in outs]), shape([o[1] for o in outs])
