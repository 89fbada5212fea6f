"""Learning the model mismatch (paper Sec. IV-B): D̂, â0 and one GP per velocity axis.

Pipeline (``fit_from_log``):

1. **Velocity** of each row by ``estimate_velocity``: the difference of positions across
   the interval in which that row's command is in force, ``(p[k+1] - p[k]) / (t[k+1] -
   t[k])``, optionally widened symmetrically (``span``) around that interval.  It has no
   lag, so ``alpha[k]`` and ``v[k]`` stay aligned; its noise is white but for a negative
   lag-1 correlation, which the WhiteKernel absorbs.  A low-pass filter (the paper's
   choice) would correlate the noise across rows and pull the fitted length scale down,
   and a causal one would lag the command.
2. **D̂** = mean velocity *vector* of the ``idle`` rows (eq. 16 writes a norm; a typo).
3. **â0** = mean of ``|v - D̂| / f`` over the ``learn`` rows with f > 0 (eq. 18).
4. **Training set** (eq. 19): ``v_e = v - (â0·f·[cos α, sin α] + D̂)``.
5. **GPs**: one per axis, scikit-learn, kernel ``C·RBF + White`` with fitted
   hyperparameters, on the features ``[cos α, sin α]`` — continuous across ±π, unlike an
   RBF on raw α — and ``f`` (scaled) as a further feature when the learn rows hold more
   than one frequency.

``MismatchModel.save``/``load`` write and read the versioned JSON model file that holds
all that the C++ core needs to reproduce the predictions exactly (docs/model_format.md).
"""
from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from . import __version__, runlog

SCHEMA = "ubot.mismatch-model"
SCHEMA_VERSION = 1
GPR_JITTER = 1e-10  # scikit-learn's GaussianProcessRegressor(alpha=...) default
F_DISTINCT_TOL_HZ = 1e-6


class TrainingError(ValueError):
    """The data cannot train a model; the message names the log and the problem."""


class ModelFileError(ValueError):
    """A model file that is missing, corrupt or of another schema; the message names it."""


# --------------------------------------------------------------------------- velocity

def estimate_velocity(log: runlog.RunLog, span: int = 1) -> np.ndarray:
    """(N, 2) velocity in µm/s of each row's command interval; NaN where undefined.

    ``span`` = 1 uses rows k and k+1; an odd ``span`` = 2h+1 uses rows k−h and k+1+h, a
    window centred on the same interval (less noise, no lag, correlated neighbours).
    """
    if span < 1 or span % 2 == 0:
        raise ValueError(f"estimate_velocity: span must be a positive odd number, got {span}")
    h = (span - 1) // 2
    p = log.positions_um
    t = log.t
    n = len(t)
    v = np.full((n, 2), np.nan)
    lo = np.arange(n) - h
    hi = np.arange(n) + 1 + h
    ok = (lo >= 0) & (hi < n)
    v[ok] = (p[hi[ok]] - p[lo[ok]]) / (t[hi[ok]] - t[lo[ok]])[:, None]
    return v


# --------------------------------------------------------------------------- features

@dataclass(frozen=True)
class FeatureMap:
    """Command → GP features: ``[cos α, sin α]`` and, if ``use_f``, ``(f - f_offset) / f_scale``."""

    use_f: bool = False
    f_offset_hz: float = 0.0
    f_scale_hz: float = 1.0

    @property
    def names(self) -> list:
        return ["cos_alpha", "sin_alpha"] + (["f_scaled"] if self.use_f else [])

    def __call__(self, alpha_rad, f_hz=None) -> np.ndarray:
        alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
        cols = [np.cos(alpha), np.sin(alpha)]
        if self.use_f:
            if f_hz is None:
                raise ValueError("this model has f as an input: give f (Hz)")
            f = np.broadcast_to(np.asarray(f_hz, dtype=float), alpha.shape)
            cols.append((f - self.f_offset_hz) / self.f_scale_hz)
        return np.column_stack(cols)


# --------------------------------------------------------------------------- one GP axis

@dataclass
class GpAxisParams:
    """One fitted GP axis in exported form; predictions are exact to scikit-learn's."""

    inputs: np.ndarray  # (N, d) features
    dual_weights: np.ndarray  # (N,) alpha_ of sklearn, normalised target units
    length_scale: np.ndarray  # (d,)
    constant: float
    noise_level: float
    y_mean: float
    y_std: float
    jitter: float = GPR_JITTER
    _chol: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_sklearn(cls, gpr: GaussianProcessRegressor) -> "GpAxisParams":
        k = gpr.kernel_
        prod, white = k.k1, k.k2
        const, rbf = prod.k1, prod.k2
        d = gpr.X_train_.shape[1]
        ls = np.broadcast_to(np.asarray(rbf.length_scale, dtype=float), (d,)).copy()
        return cls(
            inputs=np.array(gpr.X_train_, dtype=float),
            dual_weights=np.array(gpr.alpha_, dtype=float).ravel(),
            length_scale=ls,
            constant=float(const.constant_value),
            noise_level=float(white.noise_level),
            y_mean=float(np.ravel(gpr._y_train_mean)[0]),
            y_std=float(np.ravel(gpr._y_train_std)[0]),
            jitter=float(gpr.alpha),
        )

    def _k(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = a / self.length_scale
        b = b / self.length_scale
        sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
        return self.constant * np.exp(-0.5 * np.maximum(sq, 0.0))

    def _cholesky(self) -> np.ndarray:
        if self._chol is None:
            kxx = self._k(self.inputs, self.inputs)
            kxx[np.diag_indices_from(kxx)] += self.noise_level + self.jitter
            self._chol = cholesky(kxx, lower=True, check_finite=False)
        return self._chol

    def predict(self, feats: np.ndarray, return_std: bool = False, include_noise: bool = True):
        """Posterior mean (µm/s) and, if asked, std (µm/s).

        ``include_noise=True`` gives scikit-learn's std (it includes the WhiteKernel noise:
        the spread of a *measured* velocity error); ``False`` the latent function's std.
        """
        ks = self._k(feats, self.inputs)
        mean = self.y_mean + self.y_std * (ks @ self.dual_weights)
        if not return_std:
            return mean
        v = solve_triangular(self._cholesky(), ks.T, lower=True, check_finite=False)
        var = self.constant + (self.noise_level if include_noise else 0.0) - (v * v).sum(0)
        return mean, self.y_std * np.sqrt(np.maximum(var, 0.0))

    def to_json(self, name: str) -> dict:
        return {
            "name": name,
            "kernel": {
                "type": "constant*rbf+white",
                "constant": self.constant,
                "length_scale": self.length_scale.tolist(),
                "noise_level": self.noise_level,
            },
            "jitter": self.jitter,
            "y_mean": self.y_mean,
            "y_std": self.y_std,
            "inputs": self.inputs.tolist(),
            "dual_weights": self.dual_weights.tolist(),
        }

    @classmethod
    def from_json(cls, d: dict, where: str, n_features: int) -> "GpAxisParams":
        k = _get(d, "kernel", dict, where)
        if k.get("type") != "constant*rbf+white":
            raise ModelFileError(f"{where}.kernel.type: unsupported kernel {k.get('type')!r}")
        inputs = _array(d, "inputs", where, ndim=2)
        dual = _array(d, "dual_weights", where, ndim=1)
        ls = _array(k, "length_scale", where + ".kernel", ndim=1)
        if inputs.shape[1] != n_features or ls.shape[0] != n_features:
            raise ModelFileError(f"{where}: inputs/length_scale have {inputs.shape[1]}/{ls.shape[0]} features, expected {n_features}")
        if inputs.shape[0] != dual.shape[0] or inputs.shape[0] == 0:
            raise ModelFileError(f"{where}: {inputs.shape[0]} inputs but {dual.shape[0]} dual weights")
        params = {}
        for key, src in (("constant", k), ("noise_level", k), ("y_mean", d), ("y_std", d), ("jitter", d)):
            params[key] = _number(src, key, where)
        for key in ("constant", "y_std"):
            if params[key] <= 0:
                raise ModelFileError(f"{where}: {key} must be positive, got {params[key]}")
        if params["noise_level"] < 0 or params["jitter"] < 0 or np.any(ls <= 0):
            raise ModelFileError(f"{where}: hyperparameters must be positive")
        return cls(inputs=inputs, dual_weights=dual, length_scale=ls, **params)


def _get(d, key, typ, where):
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    v = d[key]
    if not isinstance(v, typ):
        raise ModelFileError(f"{where}.{key}: expected {typ.__name__}")
    return v


def _number(d, key, where) -> float:
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ModelFileError(f"{where}.{key}: not a finite number ({v!r})")
    return float(v)


def _array(d, key, where, ndim) -> np.ndarray:
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}.{key}: not an array of numbers") from None
    if a.ndim != ndim or not np.all(np.isfinite(a)):
        raise ModelFileError(f"{where}.{key}: expected a {ndim}-D array of finite numbers")
    return a


# --------------------------------------------------------------------------- estimator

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


# --------------------------------------------------------------------------- model

@dataclass
class MismatchModel:
    """Learned model of one rig and bot: ``v(α, f) = â0·f·[cos α, sin α] + D̂ + μ(α, f)``.

    ``a0_hat_um`` µm per turn, ``drift_hat_um_s`` µm/s, ``gamma_rad`` the attitude the
    learning ran at, ``f_train_hz`` (min, max) of the learn rows' f (equal when fixed).
    """

    a0_hat_um: float
    drift_hat_um_s: np.ndarray
    gamma_rad: float
    f_train_hz: tuple
    features: FeatureMap
    axes: list  # [GpAxisParams x, GpAxisParams y]
    training: dict = field(default_factory=dict)
    _core_model: object = field(default=None, repr=False, compare=False)

    @property
    def f_is_input(self) -> bool:
        return self.features.use_f

    @property
    def f_fixed_hz(self) -> float:
        """The frequency to use when the model does not take f (the learn rows' f)."""
        return float(self.f_train_hz[0]) if not self.f_is_input else float(np.mean(self.f_train_hz))

    def _f(self, alpha, f_hz):
        if f_hz is None:
            f_hz = self.f_fixed_hz
        return np.broadcast_to(np.asarray(f_hz, dtype=float), np.shape(np.atleast_1d(alpha)))

    def predict_error(self, alpha_rad, f_hz=None, return_std=False, include_noise=False):
        """GP velocity error μ (N, 2) µm/s at the commands (and its std if asked).

        Where f = 0 the field is off and the bot only drifts: μ = 0 there (the GP was
        learned from f > 0 rows only), with zero latent std.
        """
        f = self._f(alpha_rad, f_hz)
        feats = self.features(alpha_rad, f)
        on = (f > 0)[:, None]
        outs = [ax.predict(feats, return_std=return_std, include_noise=include_noise) for ax in self.axes]
        if not return_std:
            return np.where(on, np.column_stack(outs), 0.0)
        mean = np.where(on, np.column_stack([o[0] for o in outs]), 0.0)
        sd = np.column_stack([o[1] for o in outs])
        if include_noise:
            noise = np.array([ax.y_std * np.sqrt(ax.noise_level) for ax in self.axes])
            sd = np.where(on, sd, noise)
        else:
            sd = np.where(on, sd, 0.0)
        return mean, sd

    def predict_parametric(self, alpha_rad, f_hz=None) -> np.ndarray:
        """The paper's parametric model only: ``â0·f·[cos α, sin α] + D̂`` (N, 2) µm/s."""
        alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
        f = self._f(alpha, f_hz)
        return self.a0_hat_um * f[:, None] * np.column_stack([np.cos(alpha), np.sin(alpha)]) + self.drift_hat_um_s

    def predict_velocity(self, alpha_rad, f_hz=None, return_std=False):
        """The full learned model (N, 2) µm/s (eq. 13), with the latent std if asked."""
        par = self.predict_parametric(alpha_rad, f_hz)
        if return_std:
            mu, sd = self.predict_error(alpha_rad, f_hz, return_std=True)
            return par + mu, sd
        return par + self.predict_error(alpha_rad, f_hz)

    # ---------------------------------------------------------------- file format
    def to_json(self) -> dict:
        return {
            "schema": SCHEMA,
            "version": SCHEMA_VERSION,
            "created_by": f"ubot {__version__}",
            "a0_hat_um": self.a0_hat_um,
            "drift_hat_um_s": [float(v) for v in self.drift_hat_um_s],
            "gamma_rad": self.gamma_rad,
            "f_train_hz": [float(v) for v in self.f_train_hz],
            "features": {
                "names": self.features.names,
                "f_offset_hz": self.features.f_offset_hz,
                "f_scale_hz": self.features.f_scale_hz,
            },
            "axes": [self.axes[0].to_json("x"), self.axes[1].to_json("y")],
            "training": self.training,
        }

    def save(self, path) -> None:
        """Write the model file atomically (never half-written)."""
        runlog.atomic_write_text(path, json.dumps(self.to_json(), separators=(",", ":")) + "\n")

    @classmethod
    def from_json(cls, d, where: str) -> "MismatchModel":
        if not isinstance(d, dict):
            raise ModelFileError(f"{where}: not a ubot model file (top level is not an object)")
        if d.get("schema") != SCHEMA:
            raise ModelFileError(f"{where}: not a ubot model file (schema {d.get('schema')!r}, expected {SCHEMA!r})")
        ver = d.get("version")
        if ver != SCHEMA_VERSION:
            raise ModelFileError(f"{where}: model schema version {ver!r} is not supported (this ubot reads {SCHEMA_VERSION})")
        a0 = _number(d, "a0_hat_um", where)
        if a0 <= 0:
            raise ModelFileError(f"{where}.a0_hat_um: must be positive, got {a0}")
        drift = _array(d, "drift_hat_um_s", where, ndim=1)
        if drift.shape != (2,):
            raise ModelFileError(f"{where}.drift_hat_um_s: expected 2 numbers")
        ftr = _array(d, "f_train_hz", where, ndim=1)
        if ftr.shape != (2,) or ftr[0] < 0 or ftr[1] < ftr[0]:
            raise ModelFileError(f"{where}.f_train_hz: expected [min, max] with 0 <= min <= max")
        feats = _get(d, "features", dict, where)
        names = feats.get("names")
        if names not in (["cos_alpha", "sin_alpha"], ["cos_alpha", "sin_alpha", "f_scaled"]):
            raise ModelFileError(f"{where}.features.names: unsupported {names!r}")
        fmap = FeatureMap(
            use_f=len(names) == 3,
            f_offset_hz=_number(feats, "f_offset_hz", where + ".features"),
            f_scale_hz=_number(feats, "f_scale_hz", where + ".features"),
        )
        if fmap.f_scale_hz <= 0:
            raise ModelFileError(f"{where}.features.f_scale_hz: must be positive")
        axes = d.get("axes")
        if not isinstance(axes, list) or len(axes) != 2:
            raise ModelFileError(f"{where}.axes: expected a list of 2 GP axes")
        gps = [GpAxisParams.from_json(a, f"{where}.axes[{i}]", len(names)) for i, a in enumerate(axes)]
        return cls(
            a0_hat_um=a0,
            drift_hat_um_s=drift,
            gamma_rad=_number(d, "gamma_rad", where),
            f_train_hz=(float(ftr[0]), float(ftr[1])),
            features=fmap,
            axes=gps,
            training=d.get("training", {}) if isinstance(d.get("training", {}), dict) else {},
        )

    @classmethod
    def load(cls, path) -> "MismatchModel":
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise ModelFileError(f"{path}: cannot read model file ({e.strerror})") from None
        except UnicodeDecodeError:
            raise ModelFileError(f"{path}: not a ubot model file (not UTF-8 text)") from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ModelFileError(f"{path}: corrupt model file (JSON error at line {e.lineno} column {e.colno}: {e.msg})") from None
        return cls.from_json(d, str(path))


# --------------------------------------------------------------------------- training

@dataclass
class TrainingData:
    """What ``prepare_training`` extracts from a log (all in µm/s, rad, Hz)."""

    drift_hat_um_s: np.ndarray
    a0_hat_um: float
    alpha_rad: np.ndarray
    f_hz: np.ndarray
    gamma_rad: np.ndarray
    v_um_s: np.ndarray
    v_error_um_s: np.ndarray
    n_idle: int


def prepare_training(log: runlog.RunLog, span: int = 1) -> TrainingData:
    """D̂ (eq. 16, as a vector), â0 (eq. 18) and the error set (eq. 19) from a log."""
    v = estimate_velocity(log, span=span)
    finite = np.isfinite(v).all(1)
    idle = log.phase_mask("idle") & finite
    if not idle.any():
        raise TrainingError(f"{log.source}: no idle rows (phase 'idle') with a velocity: cannot estimate the drift D̂")
    learn = log.phase_mask("learn") & finite & (log.f > 0)
    if learn.sum() < 10:
        raise TrainingError(f"{log.source}: {int(learn.sum())} learn rows (phase 'learn', f > 0): need at least 10")
    drift = v[idle].mean(0)
    a0 = float(np.mean(np.linalg.norm(v[learn] - drift, axis=1) / log.f[learn]))
    if not (a0 > 0 and math.isfinite(a0)):
        raise TrainingError(f"{log.source}: estimated a0 is {a0}: the bot did not move in the learn rows")
    alpha, f = log.alpha[learn], log.f[learn]
    v_model = a0 * f[:, None] * np.column_stack([np.cos(alpha), np.sin(alpha)]) + drift
    return TrainingData(drift, a0, alpha, f, log.gamma[learn], v[learn], v[learn] - v_model, int(idle.sum()))


def fit_from_log(log: runlog.RunLog, span: int = 1, length_scale=0.5, n_restarts_optimizer=0,
                 random_state=0, max_points=2000, hyperparameter_points=600) -> MismatchModel:
    """Train a ``MismatchModel`` on the ``idle`` and ``learn`` rows of a run log."""
    data = prepare_training(log, span=span)
    f_lo, f_hi = float(data.f_hz.min()), float(data.f_hz.max())
    use_f = (f_hi - f_lo) > F_DISTINCT_TOL_HZ
    fmap = FeatureMap(use_f=use_f, f_offset_hz=f_lo if use_f else 0.0, f_scale_hz=(f_hi - f_lo) if use_f else 1.0)
    est = MismatchGP(length_scale=length_scale, n_restarts_optimizer=n_restarts_optimizer,
                     random_state=random_state, max_points=max_points,
                     hyperparameter_points=hyperparameter_points)
    est.fit(fmap(data.alpha_rad, data.f_hz), data.v_error_um_s)
    return MismatchModel(
        a0_hat_um=data.a0_hat_um,
        drift_hat_um_s=data.drift_hat_um_s,
        gamma_rad=float(np.median(data.gamma_rad)),
        f_train_hz=(f_lo, f_hi),
        features=fmap,
        axes=est.axes_,
        training={
            "log": os.path.basename(log.source),
            "n_idle": data.n_idle,
            "n_learn": int(len(data.alpha_rad)),
            "n_gp_points": int(est.axes_[0].inputs.shape[0]),
            "velocity_estimator": "interval difference",
            "span": span,
        },
    )
