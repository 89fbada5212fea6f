"""Fixtures for the firmware tests: the emulator and a link to it.

Emulator tests skip (with a reason) when build/firmware/ubot_emu or the
firmware ELF is missing; `make firmware-build` builds both.
"""
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Test the working tree: the firmware modules (link, protocol, firmware_cli)
# are taken from python/ubot even when an older copy is installed.
# Only when the installed copy is missing or differs (stale `pip install .`).
_SRC = REPO / "python" / "ubot"
_MINE = ("link.py", "protocol.py", "firmware_cli.py")


def _installed_is_current(pkg_dir):
    for name in _MINE:
        a, b = Path(pkg_dir) / name, _SRC / name
        if not a.is_file() or a.read_bytes() != b.read_bytes():
            return False
    return True


try:
    import ubot

    if _SRC.is_dir() and not any(_installed_is_current(d) for d in ubot.__path__):
        ubot.__path__.insert(0, str(_SRC))
except ImportError:  # nothing installed: use the source tree
    sys.path.insert(0, str(REPO / "python"))

from ubot.firmware_cli import Emulator, find_build_dir  # noqa: E402
from ubot.link import Link  # noqa: E402


def _build_dir():
    b = find_build_dir()
    if b is None:
        candidate = REPO / "build" / "firmware"
        return candidate if (candidate / "ubot_emu").is_file() else None
    return b


@pytest.fixture(scope="session")
def fw_build():
    b = _build_dir()
    if b is None:
        pytest.skip("emulator not built (build/firmware/ubot_emu); run `make firmware-build`")
    if not (b / "avr" / "ubot_fw.elf").is_file():
        pytest.skip("firmware ELF not built (build/firmware/avr/ubot_fw.elf); run `make firmware-build`")
    os.environ.setdefault("UBOT_FIRMWARE_BUILD", str(b))
    return b


@pytest.fixture
def emu(fw_build):
    e = Emulator.start(elf=fw_build / "avr" / "ubot_fw.elf", emulator=fw_build / "ubot_emu", speed=1.0)
    yield e
    e.close()


@pytest.fixture
def link(emu):
    with Link(emu.port, timeout_s=1.0, retries=3) as lk:
        yield lk
