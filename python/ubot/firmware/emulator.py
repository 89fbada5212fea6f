"""The firmware emulator: the real ``ubot_fw.elf`` on simavr, its UART0 bridged to a pty.

The emulator (``build/firmware/ubot_emu``, built by ``make firmware-build``) has a side
channel on its stdin/stdout, one JSON object per line (docs/firmware.md)::

    from ubot.firmware.emulator import Emulator
    with Emulator.start() as emu:
        print(emu.port)            # open with ubot.firmware.link.Link(emu.port)
        print(emu.coils())         # coil outputs decoded from the registers
"""
from __future__ import annotations

import json
import os
import select
import subprocess
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

__all__ = ["Emulator", "EmulatorError", "find_build_dir"]

EMU_NAME = "ubot_emu"
ELF_RELPATH = Path("avr") / "ubot_fw.elf"


class EmulatorError(RuntimeError):
    """The emulator is missing, failed to start or stopped answering."""


def find_build_dir() -> Optional[Path]:
    """build/firmware holding ubot_emu: $UBOT_FIRMWARE_BUILD, then the current
    directory and its parents, then the source checkout this file lives in."""
    env = os.environ.get("UBOT_FIRMWARE_BUILD")
    candidates: List[Path] = []
    if env:
        candidates.append(Path(env))
    cwd = Path.cwd().resolve()
    for d in [cwd] + list(cwd.parents):
        candidates.append(d / "build" / "firmware")
    here = Path(__file__).resolve()
    for d in here.parents:
        candidates.append(d / "build" / "firmware")
    for c in candidates:
        if (c / EMU_NAME).is_file():
            return c
    return None


class Emulator:
    """A running ubot_emu process: ``port`` (pty path) and the side channel."""

    def __init__(self, proc: subprocess.Popen, info: Dict[str, Any]) -> None:
        self.proc = proc
        self.info = info
        self.port: str = info["pty"]
        self.freq_hz: int = int(info.get("freq_hz", 16000000))
        self.broken: Optional[str] = None  # after a timed-out command, replies can no longer be matched

    @classmethod
    def start(cls, elf: Optional[os.PathLike] = None, emulator: Optional[os.PathLike] = None,
              speed: float = 1.0, probe: Optional[str] = None, isr_vector: int = 13,
              startup_timeout_s: float = 10.0) -> "Emulator":
        build = find_build_dir()
        emu = Path(emulator) if emulator else (build / EMU_NAME if build else None)
        if emu is None or not emu.is_file():
            raise EmulatorError("emulator binary not found (run `make firmware-build` or set UBOT_FIRMWARE_BUILD)")
        fw = Path(elf) if elf else (build / ELF_RELPATH if build else None)
        if fw is None or not fw.is_file():
            raise EmulatorError("firmware ELF not found: %s" % (fw if fw else "build/firmware/" + str(ELF_RELPATH)))
        cmd = [str(emu), "--elf", str(fw), "--speed", repr(float(speed)), "--isr-vector", str(int(isr_vector))]
        if probe:
            cmd += ["--probe", probe]
        # Own session: a Ctrl-C at the terminal is for the host, which then still needs the
        # emulated firmware to turn the coils off (the emulator dies with its parent anyway).
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                start_new_session=True,
                                text=True, bufsize=1)
        try:
            line = cls._readline(proc, startup_timeout_s)
            info = json.loads(line)
            if "pty" not in info:
                raise EmulatorError("emulator did not report a pty: %r" % line)
        except Exception:
            proc.kill()
            proc.wait()
            raise
        return cls(proc, info)

    @staticmethod
    def _readline(proc: subprocess.Popen, timeout_s: float) -> str:
        assert proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise EmulatorError("emulator side channel timed out")
            r, _, _ = select.select([proc.stdout], [], [], left)
            if r:
                line = proc.stdout.readline()
                if not line:
                    raise EmulatorError("emulator exited (code %s)" % proc.poll())
                return line

    def command(self, text: str, timeout_s: float = 10.0) -> Dict[str, Any]:
        """Send one side-channel command, return its JSON reply."""
        if self.proc.poll() is not None:
            raise EmulatorError("emulator is not running (code %s)" % self.proc.returncode)
        if self.broken:
            raise EmulatorError("emulator side channel out of step since: %s" % self.broken)
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(text + "\n")
            self.proc.stdin.flush()
        except BrokenPipeError as exc:
            raise EmulatorError("emulator side channel closed") from exc
        try:
            return json.loads(self._readline(self.proc, timeout_s))
        except EmulatorError as exc:
            self.broken = "%s (%s)" % (text, exc)
            raise

    def coils(self) -> Dict[str, Any]:
        return self.command("coils")

    def stats(self) -> Dict[str, Any]:
        return self.command("stats")

    def reset_stats(self) -> None:
        self.command("reset_stats")

    def trace(self, samples: int, every: int = 1, timeout_s: float = 120.0) -> List[List[float]]:
        """Coil drives at `samples` consecutive (every-th) ISR exits: [cycle, d0..d5]."""
        return self.trace_full(samples, every, timeout_s=timeout_s)["samples"]

    def trace_full(self, samples: int, every: int = 1, addr: int = 0, length: int = 0,
                   timeout_s: float = 120.0) -> Dict[str, Any]:
        """Like trace(), plus the 12 raw compare registers ("ocr") and `length` bytes
        of data space from `addr` ("mem") at each sampled ISR exit."""
        r = self.command("trace %d %d %d %d" % (samples, every, addr, length))
        if not r.get("ok"):
            raise EmulatorError("trace rejected: %r" % r)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            r = self.command("trace_get")
            if r["done"]:
                return r
            time.sleep(0.02)
        raise EmulatorError("trace did not complete")

    def cycle(self) -> int:
        return int(self.coils()["cycle"])

    # -- digital twin: continuous drive stream, lockstep clock, cut line
    def stream(self, every_isr: int) -> None:
        """Keep the coil drives at every ``every_isr``-th synthesis ISR exit (0 = stop);
        ``drain``/``run_until`` return and clear them."""
        r = self.command("stream %d" % int(every_isr))
        if not r.get("ok"):
            raise EmulatorError("stream rejected: %r" % r)

    def drain(self) -> Dict[str, Any]:
        """Streamed samples since the last drain: ``samples`` = [[cycle, d0..d5], ...],
        plus ``cycle`` (now), ``last_rx_cycle`` (last byte into UART0), ``resets``, ``dropped``."""
        return self.command("drain")

    def lockstep(self, on: bool) -> int:
        """On: the chip stops now and runs only in ``run_until``; off: it runs freely. Returns the cycle."""
        r = self.command("lockstep %d" % (1 if on else 0))
        if not r.get("ok"):
            raise EmulatorError("lockstep rejected: %r" % r)
        return int(r["cycle"])

    def run_until(self, cycle: int, timeout_s: float = 120.0) -> Dict[str, Any]:
        """(Lockstep) execute up to ``cycle``; returns what ``drain`` returns."""
        r = self.command("run_until %d" % int(cycle), timeout_s=timeout_s)
        if "samples" not in r:
            raise EmulatorError("run_until rejected: %r" % r)
        return r

    def unplug(self) -> None:
        """Cut the serial line (bytes written by the host are lost, nothing reaches it)."""
        self.command("unplug")

    def plug(self) -> None:
        self.command("plug")

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.command("quit", timeout_s=2.0)
            except (EmulatorError, ValueError, OSError):
                pass
            try:
                self.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                if f:
                    f.close()
            except OSError:
                pass

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
