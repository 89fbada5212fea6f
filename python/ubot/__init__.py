"""ubot: learned tracking control for magnetic rolling microrobots.

Units everywhere: µm, s, Hz, rad; right-handed frame, y up.
"""
__version__ = "0.1.0"

try:  # the compiled core is optional at import time; the pure-Python paths are the reference
    from . import _core  # noqa: F401
    HAVE_CORE = True
except ImportError:  # pragma: no cover - only without a built extension
    _core = None
    HAVE_CORE = False
