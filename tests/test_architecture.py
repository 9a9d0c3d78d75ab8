"""The layering the README and docs/architecture.md promise, checked against the code's imports.

* no import cycle between modules of ``showctl`` and ``sitl`` (imports under ``TYPE_CHECKING`` are
  for the type checker only and are not followed);
* every row of the ownership table (``| path | owns | may import |``, the same in README.md and
  docs/architecture.md) allows every ``showctl`` module that the files of its path import;
* the emulator library imports nothing from showctl (``sitl/__main__.py`` may, only inside its
  ``--show`` branch), and only the flight stack (``showctl/link/``, ``showctl/flight/``) and
  ``sitl/`` import pymavlink: planning code never does.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("showctl", "sitl")


def _module_name(path: Path) -> str:
    name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    return name[: -len(".__init__")] if name.endswith(".__init__") else name


MODULES: dict[str, Path] = {
    _module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
}


def _resolve(name: str) -> str | None:
    """The module of ours that ``import name`` loads last (a package for a name inside it)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path) -> tuple[set[str], set[str], list[int]]:
    """(modules of ours, third-party top-level names, lines of imports inside functions)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for n in ast.walk(node))
    ours: set[str] = set()
    third: set[str] = set()
    lazy: list[int] = []
    functions = [
        n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
    ]
    in_function = {id(n) for f in functions for n in ast.walk(f)}
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            base = _resolve(node.module)
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                targets.append(sub if sub in MODULES else (base or node.module))
        else:
            continue
        for target in targets:
            mine = _resolve(target)
            if mine is not None:
                ours.add(mine)
                if id(node) in in_function:
                    lazy.append(node.lineno)
            else:
                third.add(target.split(".")[0])
    return ours, third, lazy


IMPORTS = {name: _imports(path) for name, path in MODULES.items()}


def test_no_import_cycles() -> None:
    graph = {m: {t for t in IMPORTS[m][0] if t != m} for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    assert cycles == [], f"import cycles: {cycles}"


ROW = re.compile(r"^\|\s*(?P<path>[^|]+?)\s*\|\s*(?P<owns>[^|]+?)\s*\|\s*(?P<may>[^|]+?)\s*\|\s*$")


def _ownership_table(doc: Path) -> list[tuple[list[str], str]]:
    """Rows ``(paths, may-import cell)`` of the table headed ``| path | owns | may import |``."""
    lines = doc.read_text(encoding="utf-8").splitlines()
    start = next(
        i for i, line in enumerate(lines) if re.match(r"^\|\s*path\s*\|\s*owns\s*\|", line)
    )
    rows = []
    for line in lines[start + 2 :]:
        m = ROW.match(line)
        if not m:
            break
        paths = re.findall(r"`([^`]+)`", m["path"])
        rows.append((paths, m["may"]))
    return rows


def _row_modules(paths: list[str]) -> set[str]:
    out: set[str] = set()
    for p in paths:
        stem = p.rstrip("/").removesuffix(".py").replace("/", ".")
        out.update(m for m in MODULES if m == stem or m.startswith(stem + "."))
    return out


def _allowed(cell: str) -> tuple[set[str], bool]:
    """The showctl modules a row may import (``show`` = ``showctl.show`` and below), and whether
    the cell says ``all``."""
    names = re.findall(r"`([^`]+)`", cell)
    allowed = {n if n.startswith(("sitl", "showctl")) else f"showctl.{n}" for n in names}
    return allowed, bool(re.search(r"\ball\b", cell))


def _permitted(target: str, allowed: set[str]) -> bool:
    return any(target == a or target.startswith(a + ".") for a in allowed)


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md"])
def test_ownership_table_matches_imports(doc: str) -> None:
    rows = _ownership_table(ROOT / doc)
    assert rows, f"{doc}: no ownership table"
    covered: set[str] = set()
    problems: list[str] = []
    for paths, cell in rows:
        modules = _row_modules(paths)
        assert modules, f"{doc}: row {paths} names no module"
        covered |= modules
        allowed, everything = _allowed(cell)
        if everything:
            continue
        own = {m for p in paths for m in _row_modules([p])}
        for module in sorted(modules):
            for target in sorted(IMPORTS[module][0]):
                if target in own or _permitted(target, allowed):
                    continue
                if target.split(".")[0] == module.split(".")[0] and target in {"showctl", "sitl"}:
                    continue
                problems.append(f"{module} imports {target}, not in the row of {paths}")
    missing = sorted(
        m for m in MODULES if m not in covered and m not in {"showctl", "showctl.__main__", "sitl"}
    )
    assert not missing, f"{doc}: modules in no row: {missing}"
    assert not problems, "\n".join(problems)


def test_readme_and_architecture_tables_agree() -> None:
    assert _ownership_table(ROOT / "README.md") == _ownership_table(ROOT / "docs/architecture.md")


def test_emulator_library_imports_no_showctl() -> None:
    offenders = {
        m: sorted(t for t in IMPORTS[m][0] if t.startswith("showctl"))
        for m in MODULES
        if m.startswith("sitl") and m != "sitl.__main__"
    }
    assert {m: t for m, t in offenders.items() if t} == {}
    ours, _, lazy = IMPORTS["sitl.__main__"]
    showctl_imports = [t for t in ours if t.startswith("showctl")]
    assert len(lazy) >= len(showctl_imports), "sitl/__main__ imports showctl outside a function"


def test_only_the_flight_stack_imports_pymavlink() -> None:
    users = sorted(m for m in MODULES if "pymavlink" in IMPORTS[m][1])
    stray = [m for m in users if not m.startswith(("showctl.link", "showctl.flight", "sitl"))]
    assert users, "nothing imports pymavlink: the check itself is broken"
    assert stray == []


def test_every_module_is_read() -> None:
    by_package: defaultdict[str, int] = defaultdict(int)
    for m in MODULES:
        by_package[m.split(".")[0]] += 1
    assert by_package["showctl"] > 50 and by_package["sitl"] > 10


def test_kernel_imports_nothing_of_control() -> None:
    """The compiled kernels sit below the law: ``showctl.control`` picks them (the barrier's
    compiled decision through ``control.safety.barrier_filter``), never the other way round."""
    kernel = [m for m in MODULES if m == "showctl.kernel" or m.startswith("showctl.kernel.")]
    assert "showctl.kernel.barrier" in kernel
    offenders = {m: sorted(t for t in IMPORTS[m][0] if t.startswith("showctl.control"))
                 for m in kernel}
    assert {m: t for m, t in offenders.items() if t} == {}
    users = [m for m in MODULES if m.startswith("showctl.control.")
             and any(t.startswith("showctl.kernel") for t in IMPORTS[m][0])]
    assert users, "control imports no kernel: the direction checked is moot"


def test_preflight_imports_no_flight_at_module_level() -> None:
    """fly's gate imports preflight; preflight uses the flight stack only inside the functions
    that need it (and the parameter protocol from ``showctl.link.params``), so importing
    ``showctl.preflight`` never loads ``showctl.flight``."""
    top: dict[str, list[str]] = {}
    for module in sorted(m for m in MODULES if m.startswith("showctl.preflight")):
        tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
        for node in tree.body:  # module level only: not functions, not TYPE_CHECKING blocks
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            hits = [n for n in names if n == "showctl.flight" or n.startswith("showctl.flight.")]
            if hits:
                top.setdefault(module, []).append(f"line {node.lineno}: {hits[0]}")
    assert top == {}, top
    assert "showctl.preflight.live" in MODULES  # the check reads the live checks too
    # nor through another package: import it in a fresh interpreter and look
    code = ("import sys, showctl.preflight, showctl.preflight.live; "
            "print(sorted(m for m in sys.modules if m.startswith('showctl.flight')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == "[]", out.stdout
