"""A wheel built with `pip wheel .` runs on any x86-64 CPU: its compiled code uses no AVX,
AVX2, FMA or AVX-512 instruction (none of ubot's code dispatches on the CPU at run time, so
none may appear at all), and it carries the type information (``py.typed``, ``_core.pyi``).

How: build the wheel as a user would (default options), disassemble every shared object
and executable in it with objdump, and look for VEX/EVEX-encoded instructions (all AVX
forms), ymm/zmm registers and FMA mnemonics.
"""
import platform
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# AVX and later are VEX/EVEX encoded: their mnemonics start with "v" (vmovapd, vfmadd231pd,
# vpbroadcastd, ...), which no SSE2-baseline instruction does; plus the wide registers.
_WIDE = re.compile(r"%[yz]mm\d+")
_VEX = re.compile(r"^\s*[0-9a-f]+:\s+(v[a-z0-9]+)\b")


def isa_violations(path: Path, limit: int = 5) -> list:
    """Up to ``limit`` disassembly lines of ``path`` that need more than the x86-64 baseline."""
    dis = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(path)], capture_output=True, text=True,
                         check=True).stdout
    bad = []
    for line in dis.splitlines():
        m = _VEX.match(line)
        if m and m.group(1) not in ("verr", "verw") or _WIDE.search(line):
            bad.append(line.strip())
            if len(bad) >= limit:
                break
    return bad


@pytest.mark.slow
@pytest.mark.skipif(platform.machine() != "x86_64" or not shutil.which("objdump"), reason="x86-64 with objdump only")
def test_a_default_wheel_is_portable_and_typed(tmp_path):
    # its own build folder: what a fresh clone builds, whatever `make setup` left in build/
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-C", f"build-dir={tmp_path / 'build'}", "-w", str(tmp_path), str(REPO)],
                       capture_output=True, text=True, timeout=1500)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = tmp_path.glob("ubot-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        assert "ubot/py.typed" in names and "ubot/_core.pyi" in names
        binaries = [n for n in names if n.endswith(".so") or "/scripts/" in n or n.endswith("ubot-controller")]
        assert any(n.endswith(".so") for n in binaries), names
        z.extractall(tmp_path / "x", members=binaries)
    for n in binaries:
        assert isa_violations(tmp_path / "x" / n) == [], n


def test_the_checker_sees_avx(tmp_path):
    """The check can fail: a function compiled for AVX2 is caught."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if not cc or platform.machine() != "x86_64" or not shutil.which("objdump"):
        pytest.skip("needs gcc and objdump on x86-64")
    src = tmp_path / "f.c"
    src.write_text("void f(double *a, int n) { for (int i = 0; i < n; i++) a[i] = a[i] * 2.0 + 1.0; }\n")
    for flags, expect in ((["-O3"], False), (["-O3", "-mavx2", "-mfma"], True)):
        obj = tmp_path / "f.o"
        subprocess.run([cc, *flags, "-c", str(src), "-o", str(obj)], check=True)
        assert bool(isa_violations(obj)) is expect, flags
