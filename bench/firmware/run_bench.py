#!/usr/bin/env python3
"""Firmware benchmark, all measured in the simavr emulator (emulated cycles):

  * synthesis ISR cycles (min/median/max) and CPU share at the chosen rate
  * command-to-duty latency: from the receive interrupt of the frame's final
    0x00 to the first synthesis tick whose compare registers or enables changed
  * flash and RAM (avr-size)
  * the same measures for a float sin/cos update like the published lab
    firmware (bench/firmware/float_ref/float_ref.cpp), and the ratios.

Usage: UBOT_FIRMWARE_BUILD=build/firmware .venv/bin/python bench/firmware/run_bench.py [--json]
(or `make -f firmware/firmware.mk firmware-bench`). Prints a table; no assertions.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
from ubot.firmware.emulator import Emulator, find_build_dir
from ubot.firmware.link import Link

F_CPU = 16_000_000
RATE_HZ = 10_000


def avr_size(elf: Path) -> dict:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True).stdout
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    flash = sec.get(".text", 0) + sec.get(".data", 0)
    ram = sec.get(".data", 0) + sec.get(".bss", 0) + sec.get(".noinit", 0)
    return {"flash_bytes": flash, "ram_bytes": ram}


def _wait_cycles(emu: Emulator, cycles: int, timeout_s: float = 120.0) -> dict:
    start = emu.stats()["cycle"]
    t_end = time.monotonic() + timeout_s
    while True:
        s = emu.stats()
        if s["cycle"] - start >= cycles:
            return s
        if time.monotonic() > t_end:
            raise RuntimeError("emulator too slow")
        time.sleep(0.05)


def _latency(emu: Emulator, link: Link, action) -> int:
    emu.command("latency_arm")
    action()
    t_end = time.monotonic() + 30.0
    while time.monotonic() < t_end:
        r = emu.command("latency")
        if r["done"]:
            return int(r["cycles"])
        time.sleep(0.01)
    raise RuntimeError("no coil change after command")


def measure_fixed(build: Path, reps: int = 7) -> dict:
    elf = build / "avr" / "ubot_fw.elf"
    with Emulator.start(elf=elf, emulator=build / "ubot_emu", speed=0) as emu:
        with Link(emu.port, timeout_s=2.0) as link:
            link.set_limits(duty_limit=0.8, watchdog_ms=10000, slew_per_s=5.0, f_max_hz=50.0)
            link.set_field(0.6, 0.3, 5.0, 0.5)
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end:
                st = link.status()
                if st["amplitude_now_q15"] == st["amplitude_target_q15"]:
                    break
            emu.reset_stats()
            s = _wait_cycles(emu, F_CPU // 2)   # 0.5 s of emulated time, field running
            isr = s["isr"]
            # Latency needs outputs that stand still until the command: static
            # fields (f = 0) with the slew finished.
            start, change = [], []
            for i in range(reps):
                link.off()
                start.append(_latency(emu, link, lambda: link.set_field(0.6, 0.3, 0.0, 0.5)))
                t_end = time.monotonic() + 60
                while time.monotonic() < t_end and "SLEWING" in link.status()["flags"]:
                    pass
                change.append(_latency(emu, link, lambda i=i: link.set_field(1.1 + 0.3 * i, 0.3, 0.0, 0.5)))
    return {
        "isr_cycles_min": isr["min"], "isr_cycles_median": isr["median"], "isr_cycles_max": isr["max"],
        "isr_count": isr["count"], "isr_rate_hz": RATE_HZ, "cpu_share": s["isr_cpu"],
        "latency_start_us": [c * 1e6 / F_CPU for c in start],
        "latency_change_us": [c * 1e6 / F_CPU for c in change],
        **avr_size(elf),
    }


def measure_float(build: Path) -> dict:
    elf = build / "avr" / "float_ref.elf"
    with Emulator.start(elf=elf, emulator=build / "ubot_emu", speed=0, probe="B0") as emu:
        _wait_cycles(emu, F_CPU // 10)
        emu.reset_stats()
        s = _wait_cycles(emu, F_CPU // 2)
    p = s["probe"]
    return {"update_cycles_min": p["min"], "update_cycles_median": p["median"], "update_cycles_max": p["max"],
            "update_count": p["count"], "update_rate_hz": F_CPU / max(p["median"], 1), "cpu_share": 1.0,
            **avr_size(elf)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = ap.parse_args(argv)
    build = find_build_dir() or REPO / "build" / "firmware"
    if not (build / "ubot_emu").is_file():
        print("run_bench: error: emulator not built (make -f firmware/firmware.mk firmware-build)", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    fx = measure_fixed(build)
    fl = measure_float(build)
    ratio = fl["update_cycles_median"] / fx["isr_cycles_median"]
    res = {"fixed": fx, "float": fl, "ratio_cycles_per_update": ratio, "wall_s": time.monotonic() - t0}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    med = statistics.median
    rows = [
        ("cycles per field update (min/med/max)",
         "%d / %d / %d" % (fx["isr_cycles_min"], fx["isr_cycles_median"], fx["isr_cycles_max"]),
         "%d / %d / %d" % (fl["update_cycles_min"], fl["update_cycles_median"], fl["update_cycles_max"])),
        ("update rate", "%d Hz (timer)" % fx["isr_rate_hz"], "%.0f Hz (free-running loop)" % fl["update_rate_hz"]),
        ("CPU share", "%.1f %%" % (100 * fx["cpu_share"]), "100 % (busy loop)"),
        ("command-to-duty, from off (med/max)",
         "%.0f / %.0f us" % (med(fx["latency_start_us"]), max(fx["latency_start_us"])), "n/a (no protocol)"),
        ("command-to-duty, running (med/max)",
         "%.0f / %.0f us" % (med(fx["latency_change_us"]), max(fx["latency_change_us"])), "n/a"),
        ("flash", "%d B" % fx["flash_bytes"], "%d B" % fl["flash_bytes"]),
        ("RAM (static)", "%d B" % fx["ram_bytes"], "%d B" % fl["ram_bytes"]),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows + [("", "ubot fixed-point ISR", "")])
    print("%-*s  %-*s  %s" % (w0, "measure (simavr, ATmega2560 16 MHz)", w1, "ubot fixed-point ISR", "float sin/cos update"))
    for r in rows:
        print("%-*s  %-*s  %s" % (w0, r[0], w1, r[1], r[2]))
    print("ratio float/fixed cycles per update: %.1fx" % ratio)
    print("CPU the float update would need at the fixed rate (%d Hz): %.0f %%"
          % (RATE_HZ, 100.0 * fl["update_cycles_median"] * RATE_HZ / F_CPU))
    return 0


if __name__ == "__main__":
    sys.exit(main())
