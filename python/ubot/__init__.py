"""ubot: learned tracking control for magnetic rolling microrobots.

Units everywhere: µm, s, Hz, rad; right-handed frame, y up.  The layers, each importing
only from those above it in this list (docs/architecture.md):

* ``io`` (run logs, CSV tables, atomic files) and ``firmware`` (protocol, link, emulator);
* ``vision`` (tracker, frames, renderer, lab files);
* ``sim`` (rig physics, Gymnasium env) and ``learn`` (the mismatch model);
* ``control`` (controllers, references);
* ``policies`` (the controllers as objects: ``from_model``, ``reset``, ``act``);
* ``experiment`` (schedules, Table-I metrics, report), ``twin`` (coil plant, lockstep world);
* ``loop`` (``ubot run``), then ``demo``, then ``cli``.
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("ubot")
except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"

ENV_ID = "ubot/RollingUbot-v0"  # the simulator, registered with Gymnasium on `import ubot`


def _register_env() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="ubot.sim.env:RollingUbotEnv")  # the module loads on gymnasium.make


_register_env()

try:  # the compiled core is optional at import time; the pure-Python paths are the reference
    from . import _core  # noqa: F401
    HAVE_CORE = True
except ImportError:  # pragma: no cover - only without a built extension
    _core = None
    HAVE_CORE = False
