"""Fixtures for the firmware tests: the emulator and a link to it.

Emulator tests skip (with a reason) when build/firmware/ubot_emu or the
firmware ELF is missing; `make firmware-build` builds both.
"""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

from ubot.firmware.emulator import Emulator, find_build_dir  # noqa: E402
from ubot.firmware.link import Link  # noqa: E402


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
