"""The layout rules of the package, checked from its source.

- no import cycle, counting function-level, lazy and ``TYPE_CHECKING`` imports;
- a layer order that no import breaks (`LAYERS`), and peers of one layer stay apart;
- at most 17 entries at the package's top level;
- no file over 700 lines, no class over 450;
- no private name (``_f``) imported from another module (private *modules* of a
  subpackage are its own business, re-exported by its ``__init__``).
"""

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
        for node in ast.walk(tree):  # TYPE_CHECKING imports count: a cycle is a cycle
            if isinstance(node, ast.Import | ast.ImportFrom):
                graph[m] |= {t for t in _targets(mods, m, node) if t != m}
                if isinstance(node, ast.ImportFrom) and node.level:  # within the package
                    for a in node.names:
                        private_name = a.name.startswith("_") and not a.name.startswith("__")
                        module = any(t.endswith("." + a.name) for t in _targets(mods, m, node))
                        if private_name and not module:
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
    assert private == []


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


#: The layers, lowest first: a module imports only from its own package or a lower layer,
#: and the packages of one layer (the two estimators; differentiation and design) stay apart.
LAYERS = [
    {"_version", "exceptions"},
    {"utils"},
    {"basis"},
    {"differentiation", "design"},
    {"files"},
    {"solvers"},
    {"simulation"},
    {"structures"},
    {"dynamics"},
    {"reporting"},
    {"state", "latent"},
    {"studies"},
    {"cli"},
]


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_no_import_breaks_the_layer_order():
    layer = {pkg: i for i, layer_set in enumerate(LAYERS) for pkg in layer_set}
    graph, _ = _graph()
    assert set(layer) | {""} >= {_package(m) for m in graph}, "a package without a layer"
    broken = []
    for m, targets in graph.items():
        src = _package(m)
        if src == "":  # the top-level __init__ composes everything
            continue
        for t in targets:
            dst = _package(t)
            if dst == "" or (dst != src and layer[dst] >= layer[src]):
                broken.append(f"{m} -> {t}")
    assert broken == []


def test_at_most_17_entries_at_the_top_level():
    # 14 subpackages, one per concern, beside __init__, _version and exceptions
    entries = [p.name for p in ROOT.iterdir() if p.name != "__pycache__"]
    assert len(entries) <= 17, sorted(entries)


def test_the_layout_guide_names_every_module_and_only_real_ones():
    """docs/guide/layout.md's map is true to the code: each subpackage's row names each of
    its modules (in backticks), every private module it names exists, and its layers are
    `LAYERS`' order."""
    import re

    guide = (ROOT.parents[1] / "docs" / "guide" / "layout.md").read_text()
    rows = re.findall(r"^\| (\d+) \| `(\w+)/` \| (.*) \|$", guide, flags=re.M)
    assert rows, "no package rows in the layout guide"
    layer = {pkg: i for i, layer_set in enumerate(LAYERS) for pkg in layer_set}
    problems = []
    for number, pkg, text in rows:
        if layer.get(pkg) != int(number):
            problems.append(f"{pkg}/ is layer {number} in the guide, {layer.get(pkg)} in LAYERS")
        files = {p.stem for p in (ROOT / pkg).glob("*.py") if p.stem != "__init__"}
        named = set(re.findall(r"`(\w+)`", text))
        problems += [f"{pkg}/{f}.py is not in the guide's row" for f in sorted(files - named)]
        ghosts = {n for n in named if n.startswith("_")} - files
        problems += [f"the guide names {pkg}/{n}.py, which does not exist" for n in sorted(ghosts)]
    on_disk = {p.name for p in ROOT.iterdir() if p.is_dir() and p.name != "__pycache__"}
    missing = on_disk - {pkg for _, pkg, _ in rows}
    assert not missing, f"subpackages without a row in the guide: {sorted(missing)}"
    assert problems == []
