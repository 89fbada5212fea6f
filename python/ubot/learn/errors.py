"""Errors of the learning side; each message names the file (or log) and the problem."""


class TrainingError(ValueError):
    """The data cannot train a model; the message names the log and the problem."""


class ModelFileError(ValueError):
    """A model file that is missing, corrupt or of another schema; the message names it."""


class FitWarning(UserWarning):
    """A fit that ended on a bound (the message says which and what it means)."""
