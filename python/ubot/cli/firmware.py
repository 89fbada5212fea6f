"""``ubot firmware emulate|ping``: the firmware in simavr, and a ping over any port."""
from __future__ import annotations

import json
import signal
import time

from ..firmware.protocol_defs import BAUD
from .common import CommandFailed, OneLineParser, UsageError, say


def cmd_emulate(args) -> int:
    from ..firmware.emulator import Emulator, EmulatorError

    if args.speed < 0:
        raise UsageError("--speed must be >= 0")
    try:
        emu = Emulator.start(elf=args.elf, emulator=args.emulator, speed=args.speed)
    except EmulatorError as exc:
        raise UsageError(str(exc)) from None
    say(json.dumps({"port": emu.port, "freq_hz": emu.freq_hz, "pid": emu.proc.pid}) if args.json else emu.port)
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


def cmd_ping(args) -> int:
    from ..firmware.link import Link, LinkError, LinkTimeout

    try:
        with Link(args.port, baud=args.baud, timeout_s=args.timeout_s, off_on_close=False) as link:
            link.wait_ready(args.ready_s)
            say(json.dumps(link.status() if args.status else link.ping()))
    except LinkTimeout as exc:
        raise CommandFailed(str(exc)) from None
    except LinkError as exc:
        raise UsageError(str(exc)) from None
    return 0


def add_commands(subparsers) -> None:
    """Register ``firmware`` with sub-commands ``emulate`` and ``ping``."""
    fw = subparsers.add_parser("firmware", help="coil-driver firmware tools (emulator, link)",
                               description="Tools for the Arduino Mega coil-driver firmware.")
    sub = fw.add_subparsers(dest="firmware_command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True

    em = sub.add_parser("emulate", help="run the firmware in simavr and print its serial port",
                        description="Run build/firmware/avr/ubot_fw.elf on the simavr-based emulator, print the pty "
                                    "to open (first line), keep running until Ctrl-C or SIGTERM.")
    em.add_argument("--elf", help="firmware ELF (default: build/firmware/avr/ubot_fw.elf)")
    em.add_argument("--emulator", help="emulator binary (default: build/firmware/ubot_emu)")
    em.add_argument("--speed", type=float, default=1.0, help="emulated/real time ratio limit, 0 = unthrottled")
    em.add_argument("--seconds", type=float, default=0.0, help="stop after this many seconds (0 = run until stopped)")
    em.add_argument("--json", action="store_true", help="print a JSON line instead of the bare port")
    em.set_defaults(func=cmd_emulate)

    pg = sub.add_parser("ping", help="ping the firmware on a port and print version or status",
                        description="Send PING (or STATUS) over a serial port, pty or pyserial URL.")
    pg.add_argument("port", help="serial port, pty path or pyserial URL")
    pg.add_argument("--baud", type=int, default=BAUD, help="line rate (default: the firmware's, %(default)s)")
    pg.add_argument("--timeout-s", dest="timeout_s", type=float, default=0.5)
    pg.add_argument("--status", action="store_true", help="print telemetry instead of the version")
    pg.add_argument("--ready-s", dest="ready_s", type=float, default=3.0,
                    help="keep pinging this long while the board boots (opening the port resets a Mega)")
    pg.set_defaults(func=cmd_ping)
