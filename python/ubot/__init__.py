"""ubot: learned tracking control for magnetic rolling microrobots.

Units everywhere: µm, s, Hz, rad; right-handed frame, y up.  The layers, each importing
only from those above it in this list (docs/architecture.md):

* ``io`` (run logs, CSV tables, atomic files) and ``firmware`` (protocol, link, emulator);
* ``sim`` (rig physics, Gymnasium env), ``vision`` (tracker, frames, renderer, lab files);
* ``learn`` (the mismatch model), then ``control`` (controllers, references);
* ``experiment`` (schedules, Table-I metrics, report), ``twin`` (coil plant, lockstep world);
* ``loop`` (``ubot run``), then ``demo``, then ``cli``.
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("ubot")
except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"

try:  # the compiled core is optional at import time; the pure-Python paths are the reference
    from . import _core  # noqa: F401
    HAVE_CORE = True
except ImportError:  # pragma: no cover - only without a built extension
    _core = None
    HAVE_CORE = False
