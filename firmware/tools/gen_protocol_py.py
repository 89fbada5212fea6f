#!/usr/bin/env python3
"""Generate python/ubot/firmware/protocol_defs.py from firmware/ubot_fw/src/wire/protocol_defs.h.

    python3 firmware/tools/gen_protocol_py.py [--check] [HEADER [OUT]]

The output is a plain data module: every X-macro table of the header (requests with
their ACK body and payload fields, replies, bodies, errors with their transport flag,
states, flags, reset causes) and every numeric ``#define UBOT_*`` of its data part
(line rate, framing, unit scalings, duty ceiling, limits), in the header's order, with
the header's own comments. The same header always gives the same bytes. The generator
checks what it writes: each layout's struct size equals its byte count and names one
field per value, and each ACK body exists. ``--check`` compares instead of writing and
exits 1 if the file differs (tests/firmware/test_fw_protocol_defs.py does the same).
Errors: one line naming the header line, exit status 2.
"""
from __future__ import annotations

import argparse
import ast
import difflib
import operator
import re
import struct
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
HEADER = REPO / "firmware" / "ubot_fw" / "src" / "wire" / "protocol_defs.h"
OUT = REPO / "python" / "ubot" / "firmware" / "protocol_defs.py"

# table macro -> (Python name, column names); the first column is the entry's name.
TABLES = {
    "UBOT_REQUEST_TABLE": ("REQUESTS", ("code", "layout", "bytes", "ack_body", "fields")),
    "UBOT_REPLY_TABLE": ("REPLIES", ("code", "layout", "bytes", "fields")),
    "UBOT_BODY_TABLE": ("BODIES", ("layout", "bytes", "fields")),
    "UBOT_ERROR_TABLE": ("ERRORS", ("code", "transport")),
    "UBOT_STATE_TABLE": ("STATES", ("code",)),
    "UBOT_FLAG_TABLE": ("FLAGS", ("bit",)),
    "UBOT_RESET_TABLE": ("RESET_CAUSES", ("code",)),
}


class HeaderError(Exception):
    pass


def _int_literal(text: str):
    m = re.fullmatch(r"(0[xX][0-9A-Fa-f]+|\d+)[uUlL]*", text)
    return int(m.group(1), 0) if m else None


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.FloorDiv: operator.floordiv,
        ast.LShift: operator.lshift, ast.RShift: operator.rshift, ast.BitOr: operator.or_}


def _evaluate(expr: str, known: dict, where: str) -> int:
    """Integer value of a C constant expression of literals and earlier UBOT_ names."""
    py = re.sub(r"\b(0[xX][0-9A-Fa-f]+|\d+)[uUlL]+\b", r"\1", expr).replace("/", "//")

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            return node.value
        if isinstance(node, ast.Name) and node.id in known:
            return known[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        raise HeaderError("%s: cannot evaluate %r" % (where, expr))

    try:
        return ev(ast.parse(py, mode="eval"))
    except SyntaxError:
        raise HeaderError("%s: cannot evaluate %r" % (where, expr)) from None


def _cell(text: str, where: str):
    text = text.strip()
    if text.startswith('"'):
        if not (len(text) >= 2 and text.endswith('"')):
            raise HeaderError("%s: unterminated string %s" % (where, text))
        return text[1:-1]
    v = _int_literal(text)
    if v is not None:
        return v
    if re.fullmatch(r"[A-Z_][A-Z0-9_]*", text):
        return text
    raise HeaderError("%s: unexpected value %r" % (where, text))


def parse(header: Path):
    """(constants, tables): constants = [(name, value, source text, comment)], tables = {macro: [(name, cells)]}."""
    lines = header.read_text().splitlines()
    constants, tables = [], {}
    known = {}
    table = None
    in_c = False  # inside the C-only part (enums, functions): no more data
    for no, raw in enumerate(lines, 1):
        where = "%s:%d" % (header, no)
        line = raw.strip()
        if line.startswith("#ifndef __ASSEMBLER__"):
            in_c = True
        if table is not None:
            m = re.fullmatch(r"X\((.*)\)\s*\\?", line)
            if not m:
                raise HeaderError("%s: expected X(...) in %s" % (where, table))
            cells = [c for c in re.findall(r'"[^"]*"|[^,]+', m.group(1))]
            name = cells[0].strip()
            tables[table].append((name, [_cell(c, where) for c in cells[1:]], where))
            if not line.endswith("\\"):
                table = None
            continue
        if in_c:
            continue
        m = re.match(r"#define\s+(UBOT_[A-Z0-9_]+_TABLE)\(X\)\s*\\$", line)
        if m:
            table = m.group(1)
            if table not in TABLES:
                raise HeaderError("%s: unknown table %s (add it to the generator)" % (where, table))
            tables[table] = []
            continue
        m = re.match(r"#define\s+UBOT_([A-Z0-9_]+)\s+(.+?)\s*(?:/\*\s*(.*?)\s*\*/)?$", line)
        if m and not m.group(1).endswith("_H"):
            name, text, comment = m.group(1), m.group(2), m.group(3) or ""
            value = _evaluate(text, known, where)
            known["UBOT_" + name] = value
            constants.append((name, value, text, comment))
    missing = set(TABLES) - set(tables)
    if missing:
        raise HeaderError("%s: missing table(s) %s" % (header, ", ".join(sorted(missing))))
    return constants, tables


def _check(tables):
    bodies = {name: cells for name, cells, _ in tables["UBOT_BODY_TABLE"]}
    for macro in ("UBOT_REQUEST_TABLE", "UBOT_REPLY_TABLE", "UBOT_BODY_TABLE"):
        for name, cells, where in tables[macro]:
            cols = dict(zip(TABLES[macro][1], cells))
            if len(cells) != len(TABLES[macro][1]):
                raise HeaderError("%s: %s has %d columns, want %d" % (where, name, len(cells), len(TABLES[macro][1])))
            size = struct.calcsize(cols["layout"])
            if size != cols["bytes"]:
                raise HeaderError("%s: %s layout %r is %d bytes, the table says %d" % (where, name, cols["layout"], size,
                                                                                       cols["bytes"]))
            n_values = len(struct.unpack(cols["layout"], bytes(size)))
            if len(cols["fields"].split()) != n_values:
                raise HeaderError("%s: %s names %d fields for %d values" % (where, name, len(cols["fields"].split()),
                                                                             n_values))
            if macro == "UBOT_REQUEST_TABLE" and cols["ack_body"] not in bodies:
                raise HeaderError("%s: %s: no ACK body %s" % (where, name, cols["ack_body"]))


def _py(v):
    return '"%s"' % v if isinstance(v, str) else repr(v)


def render(header: Path) -> str:
    constants, tables = parse(header)
    _check(tables)
    rel = header.resolve().relative_to(REPO) if header.resolve().is_relative_to(REPO) else header
    out = ['"""GENERATED by firmware/tools/gen_protocol_py.py from %s; do not edit.' % rel.as_posix(),
           "",
           "The serial protocol of the coil firmware as plain data (docs/protocol.md): edit the",
           "header and run ``python3 firmware/tools/gen_protocol_py.py``; a test fails if this file",
           "differs from what the generator writes.",
           '"""',
           "",
           "# Constants: framing, line rate, unit scalings (wire value = physical value x scale),",
           "# the duty ceiling and the limits a request may carry.",
           ]
    for name, value, text, comment in constants:
        lit = _int_literal(text)
        shown = text.rstrip("uUlL") if lit is not None else repr(value)
        note = comment if lit is not None else ("= " + text + (" (%s)" % comment if comment else ""))
        out.append("%s = %s%s" % (name, shown, "  # " + note if note else ""))

    def table(macro, doc, shape):
        py_name, cols = TABLES[macro]
        out.extend(["", "# " + doc, "%s = {" % py_name])
        for name, cells, _ in tables[macro]:
            out.append('    "%s": %s,' % (name, shape(dict(zip(cols, cells)))))
        out.append("}")

    def names(items, indent=8, prefix=0):
        """A tuple of strings after `prefix` columns, wrapped at 100; one element keeps its comma."""
        quoted = ['"%s"' % x for x in items]
        if len(quoted) == 1:
            return "(%s,)" % quoted[0]
        one_line = "(%s)" % ", ".join(quoted)
        if prefix + len(one_line) + 1 <= 100:
            return one_line
        rows = textwrap.wrap(", ".join(quoted), 100 - indent - 1, break_on_hyphens=False)
        return "(\n%s\n%s)" % ("\n".join(" " * indent + r for r in rows), " " * (indent - 4))

    def fields(key, s):
        return names(s.split(), prefix=len('    "%s": ' % key)) if s else "()"

    table("UBOT_REQUEST_TABLE", "request name -> (code, payload struct layout, payload bytes)",
          lambda c: "(0x%02X, %s, %d)" % (c["code"], _py(c["layout"]), c["bytes"]))
    out.extend(["", "# request name -> the ACK body that answers it (a key of BODIES)", "ACK_BODY = {"])
    out.extend('    "%s": "%s",' % (n, c[3]) for n, c, _ in tables["UBOT_REQUEST_TABLE"])
    out.append("}")
    out.extend(["", "# request name -> payload field names, in layout order", "REQUEST_FIELDS = {"])
    out.extend('    "%s": %s,' % (n, fields(n, c[4])) for n, c, _ in tables["UBOT_REQUEST_TABLE"])
    out.append("}")
    table("UBOT_REPLY_TABLE", "reply name -> (code, header struct layout, header bytes)",
          lambda c: "(0x%02X, %s, %d)" % (c["code"], _py(c["layout"]), c["bytes"]))
    out.extend(["", "# reply name -> header field names", "REPLY_FIELDS = {"])
    out.extend('    "%s": %s,' % (n, fields(n, c[3])) for n, c, _ in tables["UBOT_REPLY_TABLE"])
    out.append("}")
    table("UBOT_BODY_TABLE", "ACK body name -> (struct layout, bytes)", lambda c: "(%s, %d)" % (_py(c["layout"]), c["bytes"]))
    out.extend(["", "# ACK body name -> field names, in layout order", "BODY_FIELDS = {"])
    out.extend('    "%s": %s,' % (n, fields(n, c[2])) for n, c, _ in tables["UBOT_BODY_TABLE"])
    out.append("}")
    table("UBOT_ERROR_TABLE", "NAK error name -> code", lambda c: "%d" % c["code"])
    out.extend(["", "# errors that mean the frame was damaged in transit: resend",
                "TRANSPORT_ERRORS = %s" % names([n for n, c, _ in tables["UBOT_ERROR_TABLE"] if c[1]], 4, 19)])
    table("UBOT_STATE_TABLE", "device state name -> code", lambda c: "%d" % c["code"])
    table("UBOT_FLAG_TABLE", "flag name -> bit number in the ACK/NAK flags byte", lambda c: "%d" % c["bit"])
    table("UBOT_RESET_TABLE", "reset cause name -> code (TELEMETRY reset_cause)", lambda c: "%d" % c["code"])
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("header", nargs="?", type=Path, default=HEADER)
    ap.add_argument("out", nargs="?", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="exit 1 if OUT differs from the generated text")
    args = ap.parse_args(argv)
    try:
        text = render(args.header)
    except (HeaderError, OSError) as exc:
        print("gen_protocol_py: error: %s" % exc, file=sys.stderr)
        return 2
    if args.check:
        old = args.out.read_text() if args.out.is_file() else ""
        if old != text:
            sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), text.splitlines(True), str(args.out),
                                                       "generated"))
            return 1
        return 0
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
