#!/usr/bin/env python3
"""Build an Arduino sketch folder the way the Arduino IDE 2 (arduino-cli) does, from the
recipes of an installed Arduino AVR core (Debian's arduino-core-avr by default).

    python3 firmware/tools/arduino_build.py SKETCH_DIR BUILD_DIR [--board mega] [--cpu atmega2560]
                                            [--hardware DIR] [--build-property KEY=VALUE ...] [--dry-run]

The IDE is not needed and arduino-cli is not used. What the IDE does, this does:
  1. copies the sketch folder to BUILD_DIR/sketch (so a sketch that reaches outside its
     folder fails here as it would in the IDE);
  2. turns SKETCH.ino into SKETCH.ino.cpp: `#include <Arduino.h>`, a #line directive, the
     .ino text (prototype generation is not emulated: the .ino may define only setup()
     and loop(), which Arduino.h declares; anything else is refused);
  3. compiles the .ino.cpp, the .c/.cpp/.S files of the sketch root and of src/ (recursively)
     with recipe.{c,cpp,S}.o.pattern, the board's build properties and the core and variant
     include paths;
  4. compiles the core (cores/<build.core>) into core.a with recipe.ar.pattern;
  5. links with recipe.c.combine.pattern, writes .eep and .hex with recipe.objcopy.*, and
     checks recipe.size.pattern's numbers against upload.maximum_size and
     upload.maximum_data_size, as the IDE's "Sketch uses N bytes" step does.
--build-property sets a platform property as arduino-cli's option of that name does (Debian's
gcc-avr 5.4 needs compiler.cpp.extra_flags=-DDECIMAL_DIG=__DECIMAL_DIG__ for the core's
WString.cpp; the IDE's own avr-gcc 7.3 does not). --dry-run prints the commands instead
of running them. Errors: one line, exit status 2
(a compiler's own messages come first).
"""
from __future__ import annotations

import argparse
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

DEFAULT_HARDWARE = Path("/usr/share/arduino/hardware/arduino/avr")
IDE_VERSION = "10819"  # what {runtime.ide.version} (the ARDUINO macro) is set to


class BuildError(Exception):
    pass


def read_properties(path: Path) -> dict:
    props = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#") or "=" not in line:
            continue
        key, value = line.split("=", 1)
        props[key.strip()] = value.strip()
    return props


def board_properties(hardware: Path, board: str, cpu: str) -> dict:
    boards = read_properties(hardware / "boards.txt")
    props = {}
    prefix = board + "."
    menu = "%smenu.cpu.%s." % (prefix, cpu)
    if not any(k.startswith(prefix) for k in boards):
        raise BuildError("%s: no board '%s'" % (hardware / "boards.txt", board))
    for k, v in boards.items():
        if k.startswith(prefix) and not k.startswith(prefix + "menu."):
            props[k[len(prefix):]] = v
    for k, v in boards.items():
        if k.startswith(menu):
            props[k[len(menu):]] = v
    if cpu and not any(k.startswith(menu) for k in boards):
        raise BuildError("%s: board '%s' has no cpu '%s'" % (hardware / "boards.txt", board, cpu))
    return props


def expand(text: str, props: dict, depth: int = 0) -> str:
    if depth > 20:
        raise BuildError("property loop in %r" % text)
    out = re.sub(r"\{([^{}]+)\}", lambda m: props.get(m.group(1), ""), text)
    return out if out == text else expand(out, props, depth + 1)


def sketch_sources(sketch: Path):
    """Root .c/.cpp/.S files and everything under src/, as the IDE compiles them."""
    exts = {".c", ".cpp", ".S"}
    files = [p for p in sorted(sketch.iterdir()) if p.is_file() and p.suffix in exts]
    src = sketch / "src"
    if src.is_dir():
        files += [p for p in sorted(src.rglob("*")) if p.is_file() and p.suffix in exts]
    return files


_FUNC = re.compile(r"^[A-Za-z_][\w\s\*&:<>]*?\b([A-Za-z_]\w*)\s*\([^;{)]*\)\s*\{", re.M)


def ino_to_cpp(ino: Path) -> str:
    text = ino.read_text()
    names = set(_FUNC.findall(re.sub(r"//.*|/\*.*?\*/", "", text, flags=re.S)))
    extra = names - {"setup", "loop"}
    if extra:
        raise BuildError("%s: defines %s: prototype generation is not emulated (move them to src/)"
                         % (ino, ", ".join(sorted(extra))))
    return '#include <Arduino.h>\n#line 1 "%s"\n%s' % (ino.as_posix(), text)


class Builder:
    def __init__(self, sketch: Path, build: Path, hardware: Path, board: str, cpu: str, dry_run: bool,
                 overrides: dict):
        self.sketch, self.build, self.dry_run = sketch, build, dry_run
        self.name = sketch.name
        ino = sketch / (self.name + ".ino")
        if not ino.is_file():
            raise BuildError("%s: a sketch folder holds <folder name>.ino (no %s)" % (sketch, ino.name))
        platform = hardware / "platform.txt"
        if not platform.is_file():
            raise BuildError("%s: no Arduino AVR core here (Debian: apt-get install arduino-core-avr)" % platform)
        self.props = read_properties(platform)
        self.props.update(board_properties(hardware, board, cpu))
        self.props.update({
            "runtime.ide.version": IDE_VERSION,
            "runtime.platform.path": str(hardware),
            "runtime.hardware.path": str(hardware.parent),
            "build.arch": "AVR",
            "build.path": str(build),
            "build.project_name": self.name + ".ino",
            "build.core.path": str(hardware / "cores" / self.props["build.core"]),
            "build.variant.path": str(hardware / "variants" / self.props["build.variant"]),
            "archive_file": "core.a",
            "archive_file_path": str(build / "core.a"),
        })
        self.props["includes"] = '"-I{build.core.path}" "-I{build.variant.path}"'
        self.props.update(overrides)
        self.ino = ino

    def run(self, recipe: str, **extra) -> str:
        props = dict(self.props, **extra)
        if recipe not in props:
            raise BuildError("platform.txt has no %s" % recipe)
        cmd = shlex.split(expand(props[recipe], props))
        if self.dry_run:
            print(shlex.join(cmd))
            return ""
        r = subprocess.run(cmd, capture_output=True, text=True)
        sys.stderr.write(r.stderr)  # warnings too, as the IDE shows them
        if r.returncode:
            sys.stderr.write(r.stdout)
            raise BuildError("%s failed for %s" % (recipe, extra.get("source_file", self.name)))
        return r.stdout

    def compile(self, src: Path, obj: Path) -> Path:
        obj.parent.mkdir(parents=True, exist_ok=True)
        recipe = {".c": "recipe.c.o.pattern", ".cpp": "recipe.cpp.o.pattern", ".S": "recipe.S.o.pattern"}[src.suffix]
        self.run(recipe, source_file=str(src), object_file=str(obj))
        return obj

    def build_all(self) -> Path:
        sk = self.build / "sketch"
        if sk.exists():
            shutil.rmtree(sk)
        shutil.copytree(self.sketch, sk, ignore=shutil.ignore_patterns("*.txt", "*.cmake", "*.md"))
        (sk / (self.name + ".ino.cpp")).write_text(ino_to_cpp(self.ino))
        objects = [self.compile(p, p.with_name(p.name + ".o")) for p in sketch_sources(sk)]
        core = Path(self.props["build.core.path"])
        core_obj = self.build / "core"
        archive = Path(self.props["archive_file_path"])
        if archive.exists() and not self.dry_run:
            archive.unlink()
        for p in sorted(core.iterdir()):
            if p.suffix in (".c", ".cpp", ".S"):
                o = self.compile(p, core_obj / (p.name + ".o"))
                self.run("recipe.ar.pattern", object_file=str(o))
        self.run("recipe.c.combine.pattern", object_files=" ".join('"%s"' % o for o in objects))
        self.run("recipe.objcopy.eep.pattern")
        self.run("recipe.objcopy.hex.pattern")
        hexfile = self.build / (self.name + ".ino.hex")
        if not self.dry_run:
            self.check_size()
        return hexfile

    def check_size(self) -> None:
        out = self.run("recipe.size.pattern")

        def total(regex):
            return sum(int(m) for m in re.findall(regex, out, re.M))

        flash, data = total(self.props["recipe.size.regex"]), total(self.props["recipe.size.regex.data"])
        max_flash = int(self.props.get("upload.maximum_size", "0"))
        max_data = int(self.props.get("upload.maximum_data_size", "0"))
        print("Sketch uses %d bytes (%d%%) of program storage space. Maximum is %d bytes." % (
            flash, 100 * flash // max_flash if max_flash else 0, max_flash))
        print("Global variables use %d bytes of dynamic memory. Maximum is %d bytes." % (data, max_data))
        if max_flash and flash > max_flash:
            raise BuildError("sketch too big: %d > %d bytes of flash" % (flash, max_flash))
        if max_data and data > max_data:
            raise BuildError("too much RAM: %d > %d bytes" % (data, max_data))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sketch", type=Path)
    ap.add_argument("build", type=Path)
    ap.add_argument("--hardware", type=Path, default=DEFAULT_HARDWARE, help="Arduino AVR core (platform.txt)")
    ap.add_argument("--board", default="mega")
    ap.add_argument("--cpu", default="atmega2560")
    ap.add_argument("--build-property", action="append", default=[], metavar="KEY=VALUE",
                    help="set a platform property (as arduino-cli --build-property)")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    args = ap.parse_args(argv)
    overrides = {}
    for kv in args.build_property:
        if "=" not in kv:
            print("arduino_build: error: --build-property %r: want KEY=VALUE" % kv, file=sys.stderr)
            return 2
        k, v = kv.split("=", 1)
        overrides[k] = v
    try:
        args.build = args.build.resolve()
        args.build.mkdir(parents=True, exist_ok=True)
        hexfile = Builder(args.sketch.resolve(), args.build, args.hardware, args.board, args.cpu, args.dry_run,
                          overrides).build_all()
    except (BuildError, OSError, KeyError) as exc:
        print("arduino_build: error: %s" % exc, file=sys.stderr)
        return 2
    if not args.dry_run:
        print(hexfile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
