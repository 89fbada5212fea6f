"""Controllers: a desired velocity → a field command.

* ``headings``: eq. 7 (baseline) and the global minimum of eq. 14 (corrected), fixed f or
  (α, f) jointly, by the C++ core or the pure-Python reference.
* ``steering``: the per-frame ``Steering`` that the loop and the demos call.
* ``references``: built-in references by name (one list of names), paths from CSV.
"""
from .headings import (FreeFrequencySolver, HeadingSolver, baseline_frequency, baseline_heading, core_model, cost,
                       corrected_heading, solve, wrap_angle)
from .references import HEADING_REFERENCES, PATH_SHAPES, Reference, ReferenceInputError, reference_headings
from .steering import Steering, nominal_model

__all__ = ["HEADING_REFERENCES", "PATH_SHAPES", "FreeFrequencySolver", "HeadingSolver", "Reference",
           "ReferenceInputError", "Steering", "baseline_frequency", "baseline_heading", "core_model",
           "corrected_heading", "cost", "nominal_model", "reference_headings", "solve", "wrap_angle"]
