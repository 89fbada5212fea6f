"""The house rules of docs/architecture.md, checked on the source tree (ast, not regexes).

* no import cycle between modules, nor between the subpackages of ``ubot``;
* each subpackage imports only from the layers below its own (``LAYERS``);
* no source file over ~500 lines, except those docs/architecture.md names with a reason;
* no function of ``ubot`` takes more than ``MAX_PARAMS`` parameters (``self`` and ``cls``
  not counted, ``*args`` and ``**kwargs`` one each): a longer list is a settings object;
* every module of ``learn`` is named in docs/architecture.md;
* ``ubot run``'s settings are nested: at most 12 top-level fields.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "python" / "ubot"

# Lowest first; a room may import from rooms of lower layers, never from its own layer's
# other rooms nor from above.
LAYERS = (
    ("ubot._core",),
    ("ubot", "ubot.rolling", "ubot.nominal"),
    ("ubot.io", "ubot.firmware"),
    ("ubot.vision",),
    ("ubot.sim", "ubot.learn"),
    ("ubot.control",),
    ("ubot.policies",),
    ("ubot.experiment", "ubot.twin"),
    ("ubot.loop",),
    ("ubot.demo",),
    ("ubot.cli",),
    ("ubot.__main__",),
)
MAX_LINES = 500
MAX_PARAMS = 8
SOURCE_SUFFIXES = {".py", ".pyi", ".c", ".h", ".cpp", ".hpp", ".S", ".ino", ".cmake", ".mk"}
SOURCE_NAMES = {"CMakeLists.txt", "Makefile"}


def _modules() -> dict:
    """{dotted name: path} of every module of the package."""
    out = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    out["ubot._core"] = PKG / "_core.pyi"
    return out


def _ancestors(name: str) -> list:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph() -> dict:
    """{module: set of modules it imports}, with the parent packages that importing a
    module executes first; every import counts, also those inside functions."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        if path.suffix == ".pyi":
            graph[name] = set()
            continue
        is_pkg = path.name == "__init__.py"
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.split(".")[0] == "ubot"}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    anchor = base[: len(base) - node.level + 1]
                    mod = ".".join(anchor + ([node.module] if node.module else []))
                elif node.module and node.module.split(".")[0] == "ubot":
                    mod = node.module
                else:
                    continue
                for a in node.names:  # `from pkg import sub` imports the module pkg.sub
                    targets.add(f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod)
        edges = set()
        own = set(_ancestors(name)) | {name}
        for t in targets:
            while t not in mods and "." in t:
                t = t.rsplit(".", 1)[0]
            edges.add(t)
            edges |= {a for a in _ancestors(t) if a not in own}
        graph[name] = edges - {name}
    return graph


def _cycles(graph: dict) -> list:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def room(module: str) -> str:
    """The subpackage (or top-level module) a module belongs to."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def test_no_import_cycle_between_modules():
    assert _cycles(import_graph()) == []


def test_no_import_cycle_between_subpackages():
    rooms = {}
    for a, bs in import_graph().items():
        rooms.setdefault(room(a), set()).update(room(b) for b in bs if room(b) != room(a))
    assert _cycles(rooms) == []


def test_rooms_import_only_from_lower_layers():
    layer = {r: i for i, rooms in enumerate(LAYERS) for r in rooms}
    graph = import_graph()
    assert set(map(room, graph)) <= set(layer), f"rooms not in LAYERS: {set(map(room, graph)) - set(layer)}"
    bad = sorted(f"{a} -> {b}" for a, bs in graph.items() for b in bs
                 if room(b) != room(a) and room(b) != "ubot" and layer[room(b)] >= layer[room(a)])
    assert bad == []


def test_the_checker_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _source_files():
    for p in REPO.rglob("*"):
        rel = p.relative_to(REPO)
        if rel.parts[0] in (".git", ".venv", "build", "reports", "runs") or "__pycache__" in rel.parts:
            continue
        if p.is_file() and (p.suffix in SOURCE_SUFFIXES or p.name in SOURCE_NAMES):
            yield rel


def test_no_source_file_over_500_lines_but_the_named_ones():
    doc = (REPO / "docs" / "architecture.md").read_text()
    long = {str(rel): sum(1 for _ in open(REPO / rel, encoding="utf-8", errors="replace"))
            for rel in _source_files()}
    over = {f: n for f, n in long.items() if n > MAX_LINES and f"`{f}`" not in doc}
    assert over == {}, f"files over {MAX_LINES} lines not named in docs/architecture.md: {over}"


@pytest.mark.parametrize("name", sorted(n for n in _modules() if n.count(".") == 1 and n != "ubot._core"))
def test_every_room_says_what_it_holds(name):
    path = _modules()[name]
    assert ast.get_docstring(ast.parse(path.read_text())), f"{path} has no docstring"


def parameter_counts(tree: ast.AST):
    """(line, name, count) of each function in ``tree`` (``MAX_PARAMS``' counting)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
            if names and names[0] in ("self", "cls"):
                names = names[1:]
            yield node.lineno, node.name, len(names) + (a.vararg is not None) + (a.kwarg is not None)


def test_no_function_takes_more_than_eight_parameters():
    long = [f"{path.relative_to(REPO)}:{line} {name} ({n})" for path in sorted(PKG.rglob("*.py"))
            for line, name, n in parameter_counts(ast.parse(path.read_text())) if n > MAX_PARAMS]
    assert long == [], f"functions over {MAX_PARAMS} parameters (group them in a settings dataclass): {long}"


def test_the_parameter_count_counts_what_a_caller_passes():
    src = "class A:\n    def m(self, a, b=1, *c, d, **e): ...\ndef f(a, /, b): ...\n"
    assert sorted(n for _line, _name, n in parameter_counts(ast.parse(src))) == [2, 5]


def test_the_architecture_names_every_module_of_learn():
    doc = (REPO / "docs" / "architecture.md").read_text()
    missing = [p.stem for p in sorted((PKG / "learn").glob("*.py")) if p.stem != "__init__" and f"`learn.{p.stem}`" not in doc]
    assert missing == [], f"modules of learn/ not named in docs/architecture.md: {missing}"


MAX_RUN_SETTINGS = 12


def test_the_run_settings_are_nested_not_flat():
    """``RunConfig`` groups its settings in sections: at most ``MAX_RUN_SETTINGS``
    top-level fields, and every section small enough to read at once."""
    from dataclasses import fields, is_dataclass

    from ubot.loop.config import RunConfig

    top = fields(RunConfig)
    assert len(top) <= MAX_RUN_SETTINGS, [f.name for f in top]
    for f in top:
        value = getattr(RunConfig(), f.name)
        if is_dataclass(value):
            assert len(fields(value)) <= MAX_RUN_SETTINGS, f.name
