"""Build targets for users: the Arduino sketch (built the way the IDE builds it, then run in
the emulator) and `make flash` (avrdude's command, printed; run only when avrdude exists)."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ubot.firmware import protocol as P
from ubot.firmware.emulator import Emulator
from ubot.firmware.link import Link

REPO = Path(__file__).resolve().parents[2]
ARDUINO_BUILD = REPO / "firmware" / "tools" / "arduino_build.py"


def make(*args, env=None):
    return subprocess.run(["make", "-s", "-C", str(REPO), "-f", "firmware/firmware.mk", *args], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, **(env or {})))


def test_flash_dry_run_prints_the_avrdude_command(fw_build):
    r = make("flash", "PORT=/dev/ttyACM0", "DRY_RUN=1")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ("avrdude -p atmega2560 -c wiring -P /dev/ttyACM0 -b 115200 -D "
                                "-U flash:w:build/firmware/avr/ubot_fw.hex:i")
    r = make("flash", "PORT=/dev/ttyUSB1", "DRY_RUN=1", "FLASH_HEX=build/firmware/sketch/ubot_fw.ino.hex")
    assert r.stdout.strip().endswith("-P /dev/ttyUSB1 -b 115200 -D -U flash:w:build/firmware/sketch/ubot_fw.ino.hex:i")


def test_flash_without_a_port_or_without_avrdude_is_a_one_line_error(fw_build):
    r = make("flash")
    assert r.returncode != 0 and "make flash: error: give the serial port" in r.stderr
    r = make("flash", "PORT=/dev/ttyACM0", "AVRDUDE=/nonexistent/avrdude")
    assert r.returncode != 0
    assert "/nonexistent/avrdude not found" in r.stderr
    assert r.stdout.strip().startswith("/nonexistent/avrdude -p atmega2560")   # the command to run by hand


@pytest.fixture(scope="module")
def sketch_elf(fw_build):
    elf = fw_build / "sketch" / "ubot_fw.ino.elf"
    if not elf.is_file():
        pytest.skip("sketch not built (needs arduino-core-avr; make firmware-build)")
    return elf


def test_the_arduino_sketch_build_runs_the_firmware(sketch_elf, fw_build):
    """The .ino build (Arduino core, its main(), -std=gnu++11 -flto) is the same firmware:
    it answers, drives eq. 1, and its synthesis interrupt costs the same cycles."""
    with Emulator.start(elf=sketch_elf, emulator=fw_build / "ubot_emu", speed=0) as emu:
        with Link(emu.port, timeout_s=2.0) as lk:
            v = lk.ping()
            assert v["state"] == "OFF" and v["baud"] == P.BAUD
            lk.set_limits(duty_limit=0.8, watchdog_ms=5000, slew_per_s=1000.0)
            lk.set_field(0.6, 0.3, 5.0, 0.5)
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and "SLEWING" in lk.status()["flags"]:
                pass
            emu.reset_stats()
            c0 = emu.cycle()
            while emu.cycle() - c0 < emu.freq_hz // 5:
                time.sleep(0.02)
            s = emu.stats()
            assert s["isr"]["median"] <= 300 and s["isr"]["count"] > 1000
            assert 0.3 < s["max_abs_drive"] <= 0.8
            assert lk.status()["state"] == "RUNNING"
        assert not any(k["en_r"] for k in emu.coils()["coils"])   # OFF on close


def test_a_sketch_that_reaches_outside_its_folder_fails_as_in_the_ide(tmp_path):
    """The builder copies the sketch folder, as the IDE does: only what is inside builds."""
    (tmp_path / "outside.h").write_text("#define OUTSIDE 1\n")
    sk = tmp_path / "probe"
    sk.mkdir()
    (sk / "probe.ino").write_text('#include "../outside.h"\nvoid setup() {}\nvoid loop() {}\n')
    r = subprocess.run([sys.executable, str(ARDUINO_BUILD), str(sk), str(tmp_path / "build")], capture_output=True,
                       text=True, timeout=300)
    if "no Arduino AVR core" in r.stderr:
        pytest.skip("arduino-core-avr not installed")
    assert r.returncode == 2 and "outside.h" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("arduino_build: error:")


def test_arduino_build_dry_run_follows_the_cores_recipes(tmp_path):
    r = subprocess.run([sys.executable, str(ARDUINO_BUILD), str(REPO / "firmware" / "ubot_fw"), str(tmp_path),
                        "--dry-run"], capture_output=True, text=True, timeout=60)
    if "no Arduino AVR core" in r.stderr:
        pytest.skip("arduino-core-avr not installed")
    assert r.returncode == 0, r.stderr
    cmds = r.stdout.splitlines()
    ino = [c for c in cmds if "ubot_fw.ino.cpp" in c and " -c " in c]
    assert ino and "-std=gnu++11" in ino[0] and "-flto" in ino[0] and "-mmcu=atmega2560" in ino[0]
    assert "-DARDUINO_AVR_MEGA2560" in ino[0]
    assert any("synth_isr.S" in c and "assembler-with-cpp" in c for c in cmds)
    assert any("src/wire/frame.cpp" in c for c in cmds)
    assert any(c.startswith("/usr/bin/avr-gcc-ar") or "avr-gcc-ar" in c for c in cmds)
    assert any("-o" in c and "ubot_fw.ino.elf" in c for c in cmds)


def test_platformio_ini_is_in_step_with_the_cmake_build():
    """PlatformIO cannot fetch its platform here, so platformio.ini is checked against the
    CMake build instead: the same sources, clock, C++ flags, and avrdude's upload speed."""
    import configparser
    import re

    ini = configparser.ConfigParser()
    ini.read(REPO / "firmware" / "platformio.ini")
    env = ini["env:" + ini["platformio"]["default_envs"]]
    assert (REPO / "firmware" / ini["platformio"]["src_dir"] / "main.cpp").is_file()
    assert env["board"] == "megaatmega2560"
    toolchain = (REPO / "firmware" / "cmake" / "avr-gcc.cmake").read_text()
    f_cpu = re.search(r"set\(UBOT_F_CPU (\d+)UL", toolchain).group(1)
    assert env["board_build.f_cpu"] == f_cpu + "L"
    cmake = (REPO / "firmware" / "CMakeLists.txt").read_text()
    flags = set()
    for name in ("COMMON_FLAGS", "CXX_ONLY_FLAGS"):
        flags |= set(re.search(r"set\(%s ([^)]*)\)" % name, cmake).group(1).split())
    # PlatformIO adds -mmcu, F_CPU and the section flags itself; -g only sizes the .elf
    assert set(env["build_flags"].split()) == flags - {"-mmcu=${UBOT_MCU}", "-DF_CPU=${UBOT_F_CPU}", "-g",
                                                      "-ffunction-sections", "-fdata-sections"}
    mk = (REPO / "firmware" / "firmware.mk").read_text()
    assert env["upload_speed"] == re.search(r"^FLASH_CMD = .* -b (\d+) ", mk, re.M).group(1)
