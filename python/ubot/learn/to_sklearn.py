"""scikit-learn objects rebuilt from a model file (``MismatchModel.to_sklearn``).

One fitted regressor per velocity axis (x, y), on the model's GP feature rows
``model.features(α, f)`` (cos α, sin α[, f scaled]), predicting the velocity error μ in
µm/s; ``predict(X, return_std=True)`` gives the std of a *measured* error (latent plus
observation noise), as scikit-learn's GP does.  The predictions equal the model's
(``predict_error(..., include_noise=True)``) to round-off.

* **Version 1** (the paper's learner) is scikit-learn's own GP: a
  ``GaussianProcessRegressor`` with the file's kernel (``C·RBF + White``, fixed:
  ``optimizer=None``), conditioned on the file's inputs and on the targets the dual weights
  encode (``y = ȳ + s·(K + σ_n² I) α``).
* **Version 2** (the structured learner) is a Bayesian linear model in the exported feature
  space (``posterior.SpectralAxis``): a ``Pipeline`` of a ``FunctionTransformer`` (the
  query features ``t(α, f)`` plus one column ``e = √(σ² − tᵀt)``, the part of the prior
  variance outside the features) and a ``BayesianRidge`` whose coefficients are the
  posterior mean ``[m, 0]``, ``sigma_ = diag(P, 1)`` and ``alpha_`` the observation
  precision; a model with a grey-box prior mean (``prior_mean``) has more columns: the
  mean's share of the axis' error (coefficient 1, no variance) and its uncertainty's
  columns (coefficient 0, variance 1).  The file keeps no training rows, and its
  correlated (tracking + process) noise is no ``GaussianProcessRegressor``'s, so a GP
  object cannot be rebuilt from it.
"""
from __future__ import annotations

import math

import numpy as np


class PriorColumns:
    """A model's prior mean at GP feature rows, for one axis: its share of the error and
    its uncertainty's columns (the f column scaled back to Hz)."""

    def __init__(self, model, axis_index: int):
        self.model, self.i = model, axis_index
        self.n_uncertainty = int(model.prior_mean.uncertainty(np.zeros(1), np.ones(1) * model.f_fixed_hz).shape[-1])

    def __call__(self, X) -> np.ndarray:
        m = self.model
        alpha = np.arctan2(X[:, 1], X[:, 0])
        f_hz = (X[:, 2] * m.features.f_scale_hz + m.features.f_offset_hz) if m.f_is_input else np.full(len(X), m.f_fixed_hz)
        err = m.prior_error(alpha, f_hz)[:, self.i]
        unc = m.prior_mean.uncertainty(alpha, m._prior_f(f_hz))[:, self.i, :]
        return np.column_stack([err, unc])


def spectral_design(X, axis, prior=None):
    """(N, M + 1) rows ``[t(α, f), √(σ² − tᵀt)]`` of a ``SpectralAxis`` at GP feature rows
    (and a ``PriorColumns``' if the model has a prior mean)."""
    X = np.asarray(X, dtype=float)
    alpha = np.arctan2(X[:, 1], X[:, 0])
    t = axis.query_features(alpha, X[:, 2] if axis.length_scale_f is not None else None)
    rest = np.sqrt(np.maximum(axis.amplitude - np.einsum("ij,ij->i", t, t), 0.0))
    return np.column_stack([t, rest] + ([prior(X)] if prior is not None else []))


def _gpr_v1(ax):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = ConstantKernel(ax.constant, "fixed") * RBF(ax.length_scale, "fixed") + WhiteKernel(ax.noise_level, "fixed")
    kxx = ax._k(ax.inputs, ax.inputs)
    kxx[np.diag_indices_from(kxx)] += ax.noise_level + ax.jitter
    y = ax.y_mean + ax.y_std * (kxx @ ax.dual_weights)
    return GaussianProcessRegressor(kernel, alpha=ax.jitter, normalize_y=True, optimizer=None).fit(ax.inputs, y)


def _ridge_v2(ax, n_inputs: int, prior=None):
    from sklearn.linear_model import BayesianRidge
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer

    m = ax.n_terms
    n_unc = 0 if prior is None else prior.n_uncertainty
    extra = (1 if prior is None else 2) + n_unc
    design = FunctionTransformer(spectral_design, kw_args={"axis": ax, "prior": prior}, validate=False)
    x0 = np.zeros((1, n_inputs))
    x0[0, 0] = 1.0  # α = 0
    design.fit(x0)
    ridge = BayesianRidge()
    ridge.coef_ = np.concatenate([ax.mean_weights, [0.0, 1.0][:extra - n_unc], np.zeros(n_unc)])
    ridge.intercept_ = float(ax.y_mean)
    sigma = np.zeros((m + extra, m + extra))
    sigma[:m, :m] = ax.posterior_cov
    sigma[m, m] = 1.0
    for j in range(n_unc):
        sigma[m + extra - n_unc + j, m + extra - n_unc + j] = 1.0
    ridge.sigma_ = sigma
    ridge.alpha_ = 1.0 / ax.observation_var if ax.observation_var > 0 else math.inf
    ridge.lambda_ = 1.0  # the whitened weights' prior precision
    ridge.X_offset_ = np.zeros(m + extra)
    ridge.X_scale_ = np.ones(m + extra)
    ridge.n_features_in_ = m + extra
    ridge.n_iter_ = 0
    return Pipeline([("features", design), ("posterior", ridge)])


def rebuild(model) -> list:
    """[x, y] fitted scikit-learn regressors of ``model`` (see the module docstring)."""
    if model.version == 1:
        return [_gpr_v1(ax) for ax in model.axes]
    return [_ridge_v2(ax, len(model.features.names), None if model.prior_mean is None else PriorColumns(model, i))
            for i, ax in enumerate(model.axes)]
