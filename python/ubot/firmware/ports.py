"""What may be opened as the firmware's serial port: a device, a pty, or a pyserial URL.

A regular file (or a folder) is refused before anything is opened or written: a link
would otherwise write frames over it (``--port run_log.csv``).
"""
from __future__ import annotations

import os
import stat


class PortError(ValueError):
    """A port name that is not a serial device, pty or URL; the message names it."""


def check_port(name: str) -> None:
    """Raise ``PortError`` unless ``name`` is a character device (a serial port or a
    pty) or a pyserial URL (``socket://``, ``rfc2217://``, ``loop://``, …)."""
    if "://" in name:
        return
    try:
        mode = os.stat(name).st_mode
    except FileNotFoundError:
        raise PortError(f"{name}: no such serial port") from None
    except OSError as e:
        raise PortError(f"{name}: cannot use as a serial port ({e.strerror})") from None
    if not stat.S_ISCHR(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a regular file" if stat.S_ISREG(mode) else "not a device"
        raise PortError(f"{name}: is {kind}, not a serial port or pty (nothing was written to it)")
