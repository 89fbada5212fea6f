"""Learning the model mismatch (paper Sec. IV-B): D̂, â0 and one GP per velocity axis.

Each module is named, with what it holds, in docs/architecture.md ("The learning room").
What other rooms use:

* ``train``: ``fit_from_log`` (either learner by name), ``fit_with`` (by options object),
  ``prepare_training``; ``options``: ``StructuredOptions``, ``PaperOptions``.
* ``model``: ``MismatchModel`` and its versioned JSON file (what the C++ core reads).
* ``errors``: ``TrainingError``, ``ModelFileError``, ``FitWarning``.
* ``prior_mean``: the grey-box prior means (step-out, rolling) as one interface.
* ``estimator``: ``MismatchGP``, the scikit-learn estimator (imported on its own: it
  pulls in scikit-learn, which loading a model does not need).
* ``heldout``: held-out error against the paper's parametric model (``ubot report-fit``).
* ``online``: online updates of a structured model.
"""
from .errors import ModelFileError, TrainingError
from .features import FeatureMap
from .gp import GpAxisParams
from .model import SCHEMA, SCHEMA_VERSION, MismatchModel
from .options import PaperOptions, StructuredOptions
from .train import TrainingData, estimate_velocity, fit_from_log, fit_with, prepare_training

__all__ = ["SCHEMA", "SCHEMA_VERSION", "FeatureMap", "GpAxisParams", "MismatchModel", "ModelFileError",
           "PaperOptions", "StructuredOptions", "TrainingData", "TrainingError", "estimate_velocity", "fit_from_log",
           "fit_with", "prepare_training"]
