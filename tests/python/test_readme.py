"""Every command and flag the README's command-line block shows exists (issue #10)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


def _command_lines():
    text = README.read_text()
    block = text.split("## Command line", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    lines, current = [], None
    for raw in block.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if line.startswith(("ubot ", "ubot-controller")):
            current = [line]
            lines.append(current)
        elif current is not None:  # a continuation line
            current.append(line)
    return [" ".join(parts) for parts in lines]


def _sub_and_flags(line):
    words = line.split()
    prog = words[0]
    subs = []
    for w in words[1:]:
        if re.fullmatch(r"[a-z][a-z-]*", w) and not subs[1:] and (not subs or subs[0] in ("firmware", "bench")):
            subs.append(w)
        else:
            break
    if prog == "ubot" and words[1].split("|")[0] == "run":
        subs = ["run", words[2].split("|")[0]] if len(words) > 2 else ["run"]
    flags = sorted(set(re.findall(r"(--[a-z][a-z0-9-]*)", line)))
    return prog, subs, flags


@pytest.mark.parametrize("line", _command_lines())
def test_readme_command_and_flags_exist(line):
    prog, subs, flags = _sub_and_flags(line)
    if prog == "ubot-controller":
        exe = Path(sys.executable).with_name("ubot-controller")
        if not exe.exists():
            pytest.skip("ubot-controller not installed beside this interpreter")
        cmd = [str(exe), "--help"]
    else:
        cmd = [sys.executable, "-m", "ubot.cli", *(s for s in subs if s not in ("experiment", "follow")), "--help"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"{line!r}: {' '.join(cmd[2:])} --help failed: {r.stderr[-300:]}"
    helptext = r.stdout + r.stderr
    missing = [f for f in flags if f not in helptext]
    assert not missing, f"README line {line!r}: flags not in `{' '.join(subs)} --help`: {missing}"
