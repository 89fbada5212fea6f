"""``ubot firmware ...`` commands and a helper to run the firmware emulator.

The emulator (``build/firmware/ubot_emu``, built by ``make firmware-build``)
runs the real ``ubot_fw.elf`` on simavr and bridges UART0 to a pty. Its side
channel is its stdin/stdout, one JSON object per line (docs/firmware.md).

Use from Python::

    from ubot.firmware_cli import Emulator
    with Emulator.start() as emu:
        print(emu.port)            # open with ubot.link.Link(emu.port)
        print(emu.coils())         # coil outputs decoded from the registers

The main CLI registers the commands with ``firmware_cli.add_commands(subparsers)``;
each sub-command stores its handler as ``func`` (returns an exit code).
"""
from __future__ import annotations

import argparse
import json
import os
import select
import signal
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any, Dict, List, Optional

__all__ = ["Emulator", "EmulatorError", "find_build_dir", "add_commands", "main"]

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


# ------------------------------------------------------------------ CLI

def _cmd_emulate(args: argparse.Namespace) -> int:
    if args.speed < 0:
        print("ubot firmware emulate: error: --speed must be >= 0", file=sys.stderr)
        return 2
    try:
        emu = Emulator.start(elf=args.elf, emulator=args.emulator, speed=args.speed)
    except (EmulatorError, ValueError, OSError) as exc:
        print("ubot firmware emulate: error: %s" % exc, file=sys.stderr)
        return 1
    out = {"port": emu.port, "freq_hz": emu.freq_hz, "pid": emu.proc.pid}
    print(json.dumps(out) if args.json else emu.port, flush=True)
    stop = {"flag": False}

    def _stop(*_a):
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    try:
        t_end = time.monotonic() + args.seconds if args.seconds > 0 else None
        while not stop["flag"] and emu.proc.poll() is None:
            if t_end is not None and time.monotonic() >= t_end:
                break
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        emu.close()
    return 0


def _cmd_ping(args: argparse.Namespace) -> int:
    from .link import Link, LinkError

    try:
        with Link(args.port, baud=args.baud, timeout_s=args.timeout_s, off_on_close=False) as link:
            link.wait_ready(args.ready_s)
            print(json.dumps(link.status() if args.status else link.ping()))
    except (LinkError, ValueError) as exc:
        print("ubot firmware ping: error: %s" % exc, file=sys.stderr)
        return 1
    return 0


class _OneLineErrorParser(argparse.ArgumentParser):
    """Bad arguments: one line on stderr, exit status 2 (no usage dump)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, "%s: error: %s\n" % (self.prog, message))


def _one_line_error(parser: argparse.ArgumentParser) -> None:
    parser.error = types.MethodType(_OneLineErrorParser.error, parser)  # type: ignore[method-assign]


def add_commands(subparsers) -> None:
    """Register ``firmware`` with sub-commands ``emulate`` and ``ping``."""
    fw = subparsers.add_parser("firmware", help="coil-driver firmware tools (emulator, link)",
                               description="Tools for the Arduino Mega coil-driver firmware.")
    _one_line_error(fw)
    sub = fw.add_subparsers(dest="firmware_command", metavar="COMMAND", parser_class=_OneLineErrorParser)
    sub.required = True

    em = sub.add_parser("emulate", help="run the firmware in simavr and print its serial port",
                        description="Run build/firmware/avr/ubot_fw.elf on the simavr-based emulator, print the pty "
                                    "to open (first line), keep running until Ctrl-C or SIGTERM.")
    em.add_argument("--elf", help="firmware ELF (default: build/firmware/avr/ubot_fw.elf)")
    em.add_argument("--emulator", help="emulator binary (default: build/firmware/ubot_emu)")
    em.add_argument("--speed", type=float, default=1.0, help="emulated/real time ratio limit, 0 = unthrottled")
    em.add_argument("--seconds", type=float, default=0.0, help="stop after this many seconds (0 = run until stopped)")
    em.add_argument("--json", action="store_true", help="print a JSON line instead of the bare port")
    em.set_defaults(func=_cmd_emulate)

    pg = sub.add_parser("ping", help="ping the firmware on a port and print version or status",
                        description="Send PING (or STATUS) over a serial port, pty or pyserial URL.")
    pg.add_argument("port", help="serial port, pty path or pyserial URL")
    pg.add_argument("--baud", type=int, default=115200)
    pg.add_argument("--timeout-s", dest="timeout_s", type=float, default=0.5)
    pg.add_argument("--status", action="store_true", help="print telemetry instead of the version")
    pg.add_argument("--ready-s", dest="ready_s", type=float, default=3.0,
                    help="keep pinging this long while the board boots (opening the port resets a Mega)")
    pg.set_defaults(func=_cmd_ping)


def main(argv: Optional[List[str]] = None) -> int:
    parser = _OneLineErrorParser(prog="ubot")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    add_commands(subparsers)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
