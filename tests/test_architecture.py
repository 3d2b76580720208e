"""The layout rules of the package, checked from its source: no import cycle (function-level
and lazy imports included; ``TYPE_CHECKING`` blocks excluded), no file over 700 lines, no
class over 450, and no private name imported from another module."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "taylorid"


def _modules() -> dict[str, Path]:
    mods = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = f
    return mods


def _targets(mods: dict[str, Path], current: str, node: ast.AST) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    assert isinstance(node, ast.ImportFrom)
    base = current.split(".")
    if mods[current].name != "__init__.py":
        base = base[:-1]
    if node.level:
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    out = []
    for a in node.names:
        sub = f"{target}.{a.name}"
        out.append(sub if sub in mods else target)
    return [t for t in out if t in mods]


def _graph() -> tuple[dict[str, set[str]], list[tuple[str, str]]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    private = []
    for m, f in mods.items():
        tree = ast.parse(f.read_text())
        typing_only = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
                typing_only |= {id(s) for s in ast.walk(node)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom) and id(node) not in typing_only:
                graph[m] |= {t for t in _targets(mods, m, node) if t != m}
                if isinstance(node, ast.ImportFrom) and node.level:  # within the package
                    for a in node.names:
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            private.append((m, a.name))
    return graph, private


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    graph, _ = _graph()
    assert _cycles(graph) == []


def test_no_private_name_crosses_a_module():
    _, private = _graph()
    modules = {"_optional", "_params", "_validation", "_linalg", "_version", "_app"}
    assert [p for p in private if p[1] not in modules] == []  # ground-floor modules may be named


def test_no_file_over_700_lines_and_no_class_over_450():
    long_files, long_classes = [], []
    for f in ROOT.rglob("*.py"):
        text = f.read_text()
        if len(text.splitlines()) > 700:
            long_files.append(f.name)
        for node in ast.parse(text).body:
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > 450:
                long_classes.append(node.name)
    assert long_files == [] and long_classes == []
