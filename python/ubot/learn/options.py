"""The learners' settings: one typed dataclass per learner (``fit_from_log``).

An option one learner does not have is an error naming it, never accepted and ignored.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

LEARNERS = ("structured", "paper")
LAG_MAX_FRAMES = 8.0  # the structured learner's lag search: [0, this] frames


@dataclass(frozen=True)
class StructuredOptions:
    """The structured learner (``learner.fit_structured``, file version 3): every row,
    tracking and process noise, the lag, restarts (docs/learning.md)."""

    lag: str | float = "auto"  # "auto": by marginal likelihood over [0, max_lag_frames]; else frames
    noise_terms: tuple = ("tracking", "process")  # or ("white",)
    restarts: bool = True  # the kernel fit's restarts (data-driven amplitudes × length scales)
    max_lag_frames: float = LAG_MAX_FRAMES
    stepout_mean: bool = True  # try the grey-box mean (step-out at fixed f, rolling with f as input)
    warn: bool = True  # a fit on a bound warns (``errors.FitWarning``)
    threads: int | None = None  # BLAS threads (None: 1, fastest for these matrix sizes)


@dataclass(frozen=True)
class PaperOptions:
    """The paper's learner as published (``train.fit_paper``, file version 1): one
    scikit-learn GP per axis, ``C·RBF + White``, on thinned points."""

    span: int = 1  # velocity estimator's span (rows)
    length_scale: float = 0.5  # the RBF's starting length scale
    n_restarts_optimizer: int = 0
    random_state: int = 0  # the optimiser's restarts and the thinning
    max_points: int = 2000  # GP points kept (thinned)
    hyperparameter_points: int = 600  # points the hyperparameters are fitted on


OPTIONS = {"structured": StructuredOptions, "paper": PaperOptions}


def options_for(learner: str, **options) -> StructuredOptions | PaperOptions:
    """The named learner's options from keywords; a keyword it does not have is a ValueError."""
    if learner not in OPTIONS:
        raise ValueError(f"unknown learner {learner!r}: choose one of {', '.join(LEARNERS)}")
    cls = OPTIONS[learner]
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(f"the {learner} learner has no option {unknown[0]!r} (its options: {', '.join(sorted(known))})")
    return cls(**options)
