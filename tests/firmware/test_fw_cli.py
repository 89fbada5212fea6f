"""`ubot firmware ...`: argparse wiring and the commands, through the installed ``ubot``."""
import json
import subprocess
import sys

from ubot.cli import firmware as firmware_cli
from ubot.cli.common import OneLineParser


def cli(*args):
    return [sys.executable, "-m", "ubot.cli", *args]


def run(*args, timeout=30):
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout)


def test_help_on_each_level():
    for args in (["--help"], ["firmware", "--help"], ["firmware", "emulate", "--help"], ["firmware", "ping", "--help"]):
        r = run(*args)
        assert r.returncode == 0, (args, r.stderr)
        assert "usage" in r.stdout


def test_bad_input_is_one_line_error():
    r = run("firmware", "emulate", "--elf", "/nonexistent/fw.elf")
    assert r.returncode != 0
    assert len(r.stderr.strip().splitlines()) == 1 and "error" in r.stderr
    r = run("firmware", "ping", "/dev/does-not-exist", "--timeout-s", "0.1")
    assert r.returncode != 0
    assert len(r.stderr.strip().splitlines()) == 1 and "error" in r.stderr
    for bad in (["firmware", "emulate", "--speed", "-1"], ["firmware", "emulate", "--speed", "fast"],
                ["firmware", "emulate", "--bogus"], ["firmware", "ping"], ["firmware", "frobnicate"]):
        r = run(*bad)
        assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, (bad, r.stderr)


def test_add_commands_registers_firmware():
    p = OneLineParser(prog="ubot")
    sub = p.add_subparsers(dest="command")
    firmware_cli.add_commands(sub)
    args = p.parse_args(["firmware", "emulate", "--speed", "0.5"])
    assert callable(args.func) and args.speed == 0.5


def test_emulate_prints_port_and_ping_works(fw_build):
    proc = subprocess.Popen(cli("firmware", "emulate", "--json", "--seconds", "20"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        info = json.loads(proc.stdout.readline())
        r = run("firmware", "ping", info["port"], "--timeout-s", "2")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["protocol_version"] == 1
    finally:
        proc.terminate()
        proc.wait(timeout=10)
