"""The import-layer contract: docs/architecture.md section 2's layer table, against the imports.

Every ``import`` of a project module (module level or inside a function, ``TYPE_CHECKING``
blocks included) is read with :mod:`ast`. Each module belongs to one layer of the table in
docs/architecture.md section 2 (the table is parsed, so the document and the code cannot drift
apart). A layer may import its own layer and the layers of a lower rank, never a higher one;
no two modules may import each other through a chain (a circle), except the master's
``diagram.core`` <-> ``diagram.subsystem`` (a subsystem is a diagram inside a block).
``KNOWN`` lists the violations that the re-layout has not removed yet, each with the reason:
the test fails on any new one, and on a listed one that is gone (so the list only shrinks).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: repository folder -> installed package (pyproject's package-dir)
FOLDERS = {
    "nnpid_cosim": "nnpid_cosim",
    "plants": "nnpid_cosim.plants",
    "analysis": "nnpid_cosim.analysis",
    "fmus": "nnpid_cosim.fmus",
}
#: (importing module, imported module) pairs that break the contract today, with the reason.
KNOWN_UPWARD: dict[tuple[str, str], str] = {
    ("nnpid_cosim.blocks.controller", "nnpid_cosim.controllers"): (
        "the Controller block looks up the controller registry"
    ),
    ("nnpid_cosim.diagram.core", "nnpid_cosim.files.diagram_toml"): (
        "Diagram.to_toml is a method of the master and works with only nnpid_cosim.diagram "
        "imported (tests/test_scopes.py); a writer registered by files/ would make it "
        "depend on what else was imported"
    ),
}
#: circles (sets of modules) allowed or not removed yet
ALLOWED_CIRCLES = [{"nnpid_cosim.diagram.core", "nnpid_cosim.diagram.subsystem"}]


def _module_of(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    name = ".".join([FOLDERS[parts[0]], *parts[1:]])
    if parts[-1] == "__init__":
        return name.rsplit(".", 1)[0], True
    return name, False


def _imports() -> dict[str, set[str]]:
    """module -> the project modules (or names in them) it imports."""
    found: dict[str, set[str]] = defaultdict(set)
    for folder in FOLDERS:
        for path in (ROOT / folder).rglob("*.py"):
            if "build" in path.relative_to(ROOT).parts:
                continue
            module, is_package = _module_of(path)
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    if node.level:
                        base = module if is_package else module.rsplit(".", 1)[0]
                        for _ in range(node.level - 1):
                            base = base.rsplit(".", 1)[0]
                        base += f".{node.module}" if node.module else ""
                    else:
                        base = node.module or ""
                    names = [base] + [f"{base}.{a.name}" for a in node.names]
                else:
                    continue
                found[module].update(n for n in names if n.startswith("nnpid_cosim"))
    return found


def _resolve(name: str, modules: set[str]) -> str | None:
    """The module a dotted name refers to (``pkg.mod.Name`` -> ``pkg.mod``)."""
    while name not in modules and "." in name:
        name = name.rsplit(".", 1)[0]
    return name if name in modules else None


def _module_graph() -> dict[str, set[str]]:
    """module -> modules it imports, without a module's own parent packages."""
    raw = _imports()
    modules = set(raw) | {_module_of(p)[0] for f in FOLDERS for p in (ROOT / f).rglob("*.py")}
    graph: dict[str, set[str]] = defaultdict(set)
    for source, names in raw.items():
        for name in names:
            target = _resolve(name, modules)
            if target and target != source and not source.startswith(target + "."):
                graph[source].add(target)
    return graph


def _layer_table() -> list[tuple[int, list[str]]]:
    """(rank, layer prefixes) rows of docs/architecture.md section 2's table."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## 2.", 1)[1].split("\n## 3.", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[0].isdigit():
            names = re.findall(r"`([\w.]+)`", cells[1])
            prefixes = [n if n == "nnpid_cosim" else f"nnpid_cosim.{n}" for n in names]
            rows.append((int(cells[0]), prefixes))
    return rows


def _layer(module: str, table: list[tuple[int, list[str]]]) -> tuple[int, str]:
    """The rank and the prefix of the longest layer prefix that holds ``module``."""
    best = None
    for rank, prefixes in table:
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (
                best is None or len(p) > len(best[1])
            ):
                best = (rank, p)
    assert best is not None, f"{module} is in no layer of docs/architecture.md section 2"
    return best


def _circles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(component)
    return found


#: circles not removed yet, with the reason
KNOWN_CIRCLES: list[tuple[set[str], str]] = [
    (
        {
            "nnpid_cosim.diagram.core",
            "nnpid_cosim.diagram.draw",
            "nnpid_cosim.diagram.linearize",
            "nnpid_cosim.diagram.ssp",
            "nnpid_cosim.diagram.subsystem",
        },
        "Diagram.draw, .linearize and .to_ssp import their modules when called, and those "
        "import Diagram (core <-> subsystem alone is allowed)",
    ),
    (
        {"nnpid_cosim.experiments.scenario_records", "nnpid_cosim.experiments.tasks"},
        "get_scenario finds the tasks by name; the tasks are built from Scenario",
    ),
]


def test_every_module_is_in_a_layer_of_the_documented_table() -> None:
    table = _layer_table()
    assert [rank for rank, _ in table] == sorted(rank for rank, _ in table)
    for module in _module_graph():
        _layer(module, table)


def test_no_module_imports_a_higher_layer_beyond_the_known_list() -> None:
    table = _layer_table()
    upward = set()
    for source, targets in _module_graph().items():
        source_rank, source_layer = _layer(source, table)
        for target in targets:
            target_rank, target_layer = _layer(target, table)
            if target_rank > source_rank:
                upward.add((source, target))
    known = set(KNOWN_UPWARD)
    new = sorted(upward - known)
    assert not new, f"imports into a higher layer: {new}"
    gone = sorted(known - upward)
    assert not gone, f"remove these from KNOWN_UPWARD, they are fixed: {gone}"


def test_no_import_circle_beyond_the_allowed_and_known_ones() -> None:
    graph = _module_graph()
    for source, target in KNOWN_UPWARD:
        graph[source].discard(target)
    circles = _circles(graph)
    expected = ALLOWED_CIRCLES + [c for c, _ in KNOWN_CIRCLES]
    new = [sorted(c) for c in circles if c not in expected]
    assert not new, f"import circles: {new}"
    gone = [sorted(c) for c, _ in KNOWN_CIRCLES if c not in circles]
    assert not gone, f"remove these from KNOWN_CIRCLES, they are fixed: {gone}"


def test_the_contract_catches_an_upward_import(tmp_path: Path) -> None:
    """The checker itself: a planted upward import and a planted circle are found."""
    table = [(0, ["nnpid_cosim.low"]), (1, ["nnpid_cosim.high"])]
    graph = {"nnpid_cosim.low": {"nnpid_cosim.high"}, "nnpid_cosim.high": {"nnpid_cosim.low"}}
    assert _layer("nnpid_cosim.low", table)[0] < _layer("nnpid_cosim.high", table)[0]
    assert _circles(graph) == [{"nnpid_cosim.low", "nnpid_cosim.high"}]
