"""How well a learner recovers a simulated rig: the learned model's rms error against the
simulator's true mean velocity, the learned noise against the simulator's, and whether a
length scale ended on a bound — per rig and seed (``bench/bench_accuracy.py`` prints the
whole grid; a small grid runs in the tests)."""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

from ..learn import PaperOptions, StructuredOptions, fit_with
from ..sim import RigParams, RollingUbotEnv, true_velocity
from .schedules import GAMMA_VERTICAL_RAD, simulate_learning

ALPHA_GRID = np.linspace(-math.pi, math.pi, 361)[:-1]


@dataclass
class SweepResult:
    rig: int
    seed: int
    scale: float
    rms: dict  # learner -> rms |v̂ − v_true| over α, µm/s
    tracking_um: float  # learned σ_p (structured)
    process_um2_s: float  # learned q (structured)
    true_tracking_um: float
    true_process_um2_s: float  # 2 D (Stokes–Einstein)
    on_bound: list  # bound warnings of the structured fit
    lag_frames: float
    true_lag_frames: float


def rms_error(model, rig: RigParams, f_hz: float) -> float:
    """rms over α of |v̂(α, f) − v_true(α, f)| (µm/s)."""
    truth = true_velocity(ALPHA_GRID, GAMMA_VERTICAL_RAD, f_hz, rig)
    return float(np.sqrt(((model.predict_velocity(ALPHA_GRID, f_hz) - truth) ** 2).sum(1).mean()))


def one_sweep(rig: RigParams, seed: int, learners=("structured", "paper"), n_learn: int = 1800, f_hz: float = 10.0,
              lag: str | float = "auto", rig_index: int = 0, scale: float = 1.0) -> SweepResult:
    env = RollingUbotEnv(model_mismatch=True, rig=rig)
    log = simulate_learning(env, 100, n_learn, f_hz, 3, None, seed)
    rms, model_s = {}, None
    for name in learners:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = fit_with(log, StructuredOptions(lag=lag, warn=False) if name == "structured" else PaperOptions())
        rms[name] = rms_error(model, rig, f_hz)
        if name == "structured":
            model_s = model
    noise = model_s.noise if model_s else {}
    bounds = [w for w in (model_s.training.get("warnings", []) if model_s else []) if "length scale" in w]
    return SweepResult(rig_index, seed, scale, rms, noise.get("tracking_um", math.nan), noise.get("process_um2_s", math.nan),
                       rig.tracking_noise_um, 2.0 * rig.diffusion_um2_s if rig.brownian else 0.0, bounds,
                       model_s.lag_frames if model_s else math.nan, rig.command_lag_s / env.dt_s)


def grid(n_rigs: int = 20, seeds=(0, 1, 2), scales=(1.0, 2.0), rig_seed: int = 11, lag_frames: float = 0.0,
         on_result=None, brownian: bool = True, **kw) -> list:
    """``n_rigs`` rigs of ``RigParams.sample`` per scale × ``seeds``; ``on_result`` is
    called with each ``SweepResult`` as it is done."""
    out = []
    for scale in scales:
        rng = np.random.default_rng([rig_seed, int(round(100 * scale))])
        for i in range(n_rigs):
            rig = replace(RigParams.sample(rng, scale), command_lag_s=lag_frames / 30.0, brownian=brownian)
            for seed in seeds:
                r = one_sweep(rig, seed, rig_index=i, scale=scale, **kw)
                out.append(r)
                if on_result:
                    on_result(r)
    return out


def summary(results) -> dict:
    """Ratios and worst cases of a grid: median and worst ratio of the paper's rms to the
    structured one, the noise relative errors, how many fits had a length scale on a bound."""
    ratio = np.array([r.rms["paper"] / r.rms["structured"] for r in results if "paper" in r.rms])
    trk = np.array([r.tracking_um / r.true_tracking_um - 1.0 for r in results])
    prc = np.array([r.process_um2_s / r.true_process_um2_s - 1.0 if r.true_process_um2_s > 0 else math.nan
                    for r in results])
    return {
        "n": len(results),
        "rms_structured_median": float(np.median([r.rms["structured"] for r in results])),
        "rms_paper_median": float(np.median([r.rms["paper"] for r in results])) if ratio.size else math.nan,
        "ratio_median": float(np.median(ratio)) if ratio.size else math.nan,
        "ratio_min": float(ratio.min()) if ratio.size else math.nan,
        "ratio_mean_of_rms": (float(np.mean([r.rms["paper"] for r in results]) / np.mean([r.rms["structured"] for r in results]))
                              if ratio.size else math.nan),
        "tracking_rel_err_max": float(np.abs(trk).max()),
        "process_rel_err_max": float(np.abs(prc).max()),
        "tracking_ratio_mean_sd": (float(np.mean(trk + 1)), float(np.std(trk + 1))),
        "process_ratio_mean_sd": (float(np.mean(prc + 1)), float(np.std(prc + 1))),
        "process_within_20pct": int((np.abs(prc) <= 0.2).sum()),
        "on_bound": sum(bool(r.on_bound) for r in results),
    }
