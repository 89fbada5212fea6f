"""Learning the model mismatch (paper Sec. IV-B): D̂, â0 and one GP per velocity axis.

* ``train``: velocities from a run log, D̂, â0, the error set, ``fit_from_log``.
* ``model``: ``MismatchModel`` and its versioned JSON file (what the C++ core reads).
* ``gp``: one exported GP axis; ``features``: command → GP features.
* ``estimator``: ``MismatchGP``, the scikit-learn estimator (imported on its own: it
  pulls in scikit-learn, which loading a model does not need).
* ``heldout``: held-out error against the paper's parametric model (``ubot report-fit``).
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
