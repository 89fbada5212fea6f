"""The learned model of one rig and bot, and its versioned JSON file (docs/model_format.md).

``MismatchModel.save``/``load`` write and read all that the C++ core needs to reproduce
the predictions exactly.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..io.files import atomic_write_text, strip_bom
from .errors import ModelFileError
from .features import FeatureMap
from .gp import GpAxisParams
from .jsonfields import array, number, required
from . import prior_mean as prior_means
from .posterior import SpectralAxis, v2_series_prior
from .rolling_mean import RollingMean

SCHEMA = "ubot.mismatch-model"
SCHEMA_VERSION = 3  # what the structured learner writes; the paper's learner writes version 1
SUPPORTED_VERSIONS = (1, 2, 3)


@dataclass
class MismatchModel:
    """Learned model of one rig and bot: ``v(α, f) = â0·f·[cos α, sin α] + D̂ + μ(α, f)``.

    ``a0_hat_um`` µm per turn, ``drift_hat_um_s`` µm/s, ``gamma_rad`` the attitude the
    learning ran at, ``f_train_hz`` (min, max) of the learn rows' f (equal when fixed).
    ``axes`` are ``GpAxisParams`` (file version 1, the paper's learner) or ``SpectralAxis``
    (versions 2 and 3, the structured learner); ``lag_s`` is the command-to-motion delay (s) the
    controllers compensate, ``dt_s`` the log's frame interval, ``noise`` the learned noise
    (``tracking_um`` σ_p, ``process_um2_s`` q = 2D, ``white_um2_s2``; structured only).
    ``prior_mean`` (a ``prior_mean.PriorMean``, or None): the grey-box physics whose share
    of μ the GP's axes are learned around (``prior_error``); a fixed-f model evaluates it
    at its learned f.
    """

    a0_hat_um: float
    drift_hat_um_s: np.ndarray
    gamma_rad: float
    f_train_hz: tuple
    features: FeatureMap
    axes: list  # [GpAxisParams x, GpAxisParams y]
    training: dict = field(default_factory=dict)
    lag_s: float = 0.0
    dt_s: float = 0.0
    noise: dict = field(default_factory=dict)
    prior_mean: object = None  # prior_mean.PriorMean | None
    _core_model: object = field(default=None, repr=False, compare=False)

    @property
    def f_is_input(self) -> bool:
        return self.features.use_f

    @property
    def version(self) -> int:
        """The file version this model is written as: 1 (the paper's learner) or 3."""
        return SCHEMA_VERSION if self.axes and isinstance(self.axes[0], SpectralAxis) else 1

    @property
    def rolling_mean(self) -> RollingMean | None:
        """The prior mean if it is a ``rolling`` one (f as an input), else None."""
        return self.prior_mean if isinstance(self.prior_mean, RollingMean) else None

    def prior_error(self, alpha_rad, f_hz) -> np.ndarray:
        """The prior mean's share of μ (N, 2) µm/s at commands (α, f): at the learned f on a
        fixed-f model (its μ does not vary with f), 0 where f = 0 or without one."""
        a = np.atleast_1d(np.asarray(alpha_rad, float))
        f = self._f(a, f_hz)
        if self.prior_mean is None:
            return np.zeros((a.size, 2))
        return self.prior_mean.error(a, self._prior_f(f), self.a0_hat_um)

    def _prior_f(self, f):
        return f if self.f_is_input else np.where(f > 0, self.f_fixed_hz, 0.0)

    @property
    def lag_frames(self) -> float:
        return self.lag_s / self.dt_s if self.dt_s > 0 else 0.0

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
        fixed = self.prior_error(alpha_rad, f)
        if not return_std:
            return np.where(on, np.column_stack(outs) + fixed, 0.0)
        mean = np.where(on, np.column_stack([o[0] for o in outs]) + fixed, 0.0)
        sd = np.column_stack([o[1] for o in outs])
        if self.prior_mean is not None:
            sd = np.sqrt(sd**2 + prior_means.variance(self.prior_mean, alpha_rad, self._prior_f(f)))
        if include_noise:
            noise = np.array([ax.noise_std() for ax in self.axes])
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

    def copy(self) -> "MismatchModel":
        """A deep copy that shares nothing with this one, its C++ core copy included (the
        copy builds its own on first use)."""
        import copy
        import dataclasses

        return copy.deepcopy(dataclasses.replace(self, _core_model=None))

    def push_to_core(self, core_model) -> None:
        """Copy what online learning changes (each axis' mean weights, the drift) into the C++
        core's copy of this model (``ubot._core.Model``), O(M); solvers built before keep
        their tables."""
        for i, ax in enumerate(self.axes):
            core_model.set_mean_weights(i, ax.mean_weights)
        core_model.set_drift(np.asarray(self.drift_hat_um_s, float))

    def to_sklearn(self) -> list:
        """[x, y] fitted scikit-learn regressors on ``self.features(α, f)`` rows that predict
        the velocity error (µm/s) and, with ``return_std=True``, a measured error's std:
        version 1 a ``GaussianProcessRegressor``, a structured one a ``Pipeline`` ending in a
        ``BayesianRidge`` (``to_sklearn`` module; imports scikit-learn)."""
        from .to_sklearn import rebuild

        return rebuild(self)

    # ---------------------------------------------------------------- file format
    def to_json(self) -> dict:
        d = {
            "schema": SCHEMA,
            "version": self.version,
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
        if self.version != 1:
            d["lag_s"] = self.lag_s
            d["dt_s"] = self.dt_s
            d["noise"] = self.noise
            d["prior_mean"] = None if self.prior_mean is None else self.prior_mean.to_json()
        return d

    def save(self, path, overwrite: bool = True) -> None:
        """Write the model file atomically (never half-written); ``overwrite=False`` refuses
        an existing file."""
        atomic_write_text(path, json.dumps(self.to_json(), separators=(",", ":")) + "\n", overwrite)

    @classmethod
    def from_json(cls, d, where: str) -> "MismatchModel":
        if not isinstance(d, dict):
            raise ModelFileError(f"{where}: not a ubot model file (top level is not an object)")
        if d.get("schema") != SCHEMA:
            raise ModelFileError(f"{where}: not a ubot model file (schema {d.get('schema')!r}, expected {SCHEMA!r})")
        ver = d.get("version")
        if isinstance(ver, bool) or ver not in SUPPORTED_VERSIONS:
            raise ModelFileError(f"{where}: model schema version {ver!r} is not supported "
                                 f"(this ubot reads {', '.join(map(str, SUPPORTED_VERSIONS))})")
        a0 = number(d, "a0_hat_um", where)
        if a0 <= 0:
            raise ModelFileError(f"{where}.a0_hat_um: must be positive, got {a0}")
        drift = array(d, "drift_hat_um_s", where, ndim=1)
        if drift.shape != (2,):
            raise ModelFileError(f"{where}.drift_hat_um_s: expected 2 numbers")
        ftr = array(d, "f_train_hz", where, ndim=1)
        if ftr.shape != (2,) or ftr[0] < 0 or ftr[1] < ftr[0]:
            raise ModelFileError(f"{where}.f_train_hz: expected [min, max] with 0 <= min <= max")
        feats = required(d, "features", dict, where)
        names = feats.get("names")
        if names not in (["cos_alpha", "sin_alpha"], ["cos_alpha", "sin_alpha", "f_scaled"]):
            raise ModelFileError(f"{where}.features.names: unsupported {names!r}")
        fmap = FeatureMap(
            use_f=len(names) == 3,
            f_offset_hz=number(feats, "f_offset_hz", where + ".features"),
            f_scale_hz=number(feats, "f_scale_hz", where + ".features"),
        )
        if fmap.f_scale_hz <= 0:
            raise ModelFileError(f"{where}.features.f_scale_hz: must be positive")
        axes = d.get("axes")
        if not isinstance(axes, list) or len(axes) != 2:
            raise ModelFileError(f"{where}.axes: expected a list of 2 GP axes")
        if ver == 1:
            gps = [GpAxisParams.from_json(a, f"{where}.axes[{i}]", len(names)) for i, a in enumerate(axes)]
            extra = {}
        else:
            gps = [SpectralAxis.from_json(a, f"{where}.axes[{i}]", fmap.use_f) for i, a in enumerate(axes)]
            lag, dt = number(d, "lag_s", where), number(d, "dt_s", where)
            if lag < 0 or dt <= 0:
                raise ModelFileError(f"{where}: lag_s must be >= 0 and dt_s > 0")
            noise = d.get("noise", {})
            extra = {"lag_s": lag, "dt_s": dt, "noise": noise if isinstance(noise, dict) else {},
                     "prior_mean": _read_prior_mean(d, ver, axes, where, fmap.use_f)}
        return cls(
            a0_hat_um=a0,
            drift_hat_um_s=drift,
            gamma_rad=number(d, "gamma_rad", where),
            f_train_hz=(float(ftr[0]), float(ftr[1])),
            features=fmap,
            axes=gps,
            training=d.get("training", {}) if isinstance(d.get("training", {}), dict) else {},
            **extra,
        )

    @classmethod
    def load(cls, path) -> "MismatchModel":
        """A model file of any supported version; a version 2 file loads into the same
        predictions it gave, and saves as version 3."""
        path = Path(path)
        try:
            text = strip_bom(path.read_text(encoding="utf-8"))
        except OSError as e:
            raise ModelFileError(f"{path}: cannot read model file ({e.strerror})") from None
        except UnicodeDecodeError:
            raise ModelFileError(f"{path}: not a ubot model file (not UTF-8 text)") from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ModelFileError(f"{path}: corrupt model file (JSON error at line {e.lineno} column {e.colno}: {e.msg})") from None
        return cls.from_json(d, str(path))


def _read_prior_mean(d: dict, version: int, axes: list, where: str, use_f: bool):
    """The grey-box prior mean of a version 2 file (an axis' series, or ``rolling_mean``) or
    of a version 3 file (``prior_mean``: docs/model_format.md); None without one."""
    if version == 2:
        series = v2_series_prior(axes, where, use_f)
        if d.get("rolling_mean") is None:
            return series
        if not use_f:
            raise ModelFileError(f"{where}.rolling_mean: only a model with f as an input has one")
        return RollingMean.from_json(d["rolling_mean"], f"{where}.rolling_mean")
    for i, a in enumerate(axes):
        if isinstance(a, dict) and a.get("prior_mean") is not None:
            raise ModelFileError(f"{where}.axes[{i}].prior_mean: a version 3 file keeps its prior mean in 'prior_mean'")
    if d.get("prior_mean") is None:
        return None
    mean = prior_means.from_json(d["prior_mean"], f"{where}.prior_mean")
    if (mean.kind == "rolling") != use_f:
        raise ModelFileError(f"{where}.prior_mean: a {mean.kind!r} mean is for a model "
                             f"{'with' if mean.kind == 'rolling' else 'without'} f as an input")
    return mean
