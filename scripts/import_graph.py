"""The project's import graph: cycles and upward imports between its layers (ast only, nothing is imported).

    .venv/bin/python scripts/import_graph.py            # prints cycles and upward imports; exit 1 when any
    .venv/bin/python scripts/import_graph.py --edges    # also every edge, "importer -> imported (line)"

Scans ``dme``, ``index_builder``, ``service`` and ``clients/dme_client`` (as ``dme_client``); both module-level and
function-level imports count (a lazy import still ties the two modules together at run time), and so do
``TYPE_CHECKING`` blocks. Relative imports are resolved. ``from pkg import name`` is an edge to ``pkg.name`` when that
is a module of the project, else to ``pkg``. The implicit import of a parent package's ``__init__`` is not an edge.

Rules (layers from the bottom): ``dme`` ← ``index_builder`` ← ``service`` ← ``dme_client``. ``dme`` imports neither
``index_builder`` nor ``service``; ``index_builder`` does not import ``service``; the client imports none of them;
no module outside ``dme.commands`` (the commands on top of the core) imports ``dme.commands``, and only ``dme.cli``
and the commands may; the module graph has no cycle.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# package name -> directory holding it
PACKAGES: dict[str, Path] = {
    "dme": ROOT / "dme",
    "index_builder": ROOT / "index_builder",
    "service": ROOT / "service",
    "dme_client": ROOT / "clients" / "dme_client",
}
# a package may import only itself and the packages listed here
ALLOWED: dict[str, set[str]] = {
    "dme": set(),
    "index_builder": {"dme"},
    "service": {"dme", "index_builder"},
    "dme_client": set(),
}
COMMANDS = "dme.commands"
COMMAND_USERS = {"dme.cli", "dme.__main__"}


@dataclass(frozen=True)
class Edge:
    src: str
    dst: str
    line: int
    lazy: bool  # inside a function (or class body), not at module level
    dynamic: bool = False  # a module named by a string (``importlib.import_module("pkg.mod")``, a table of names)


def discover(packages: dict[str, Path] = PACKAGES) -> dict[str, Path]:
    """Module name → file, for every ``.py`` under each package directory."""
    modules: dict[str, Path] = {}
    for pkg, root in packages.items():
        if not root.is_dir():
            continue
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _resolve_relative(module: str, is_package: bool, level: int, name: str | None) -> str:
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


def _imports(tree: ast.AST) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import node with whether it sits below module level (in a function or class)."""

    def walk(node: ast.AST, lazy: bool) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import | ast.ImportFrom):
                yield child, lazy
            inner = lazy or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda | ast.ClassDef)
            yield from walk(child, inner)

    yield from walk(tree, False)


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The longest prefix of dotted ``name`` that is a project module (None: not the project's)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        cand = ".".join(parts[:n])
        if cand in modules:
            return cand
    return None


def edges(modules: dict[str, Path]) -> list[Edge]:
    out: list[Edge] = []
    for mod, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        is_pkg = path.name == "__init__.py"
        for node, lazy in _imports(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    base = _resolve_relative(mod, is_pkg, node.level, node.module)
                for a in node.names:
                    sub = f"{base}.{a.name}" if base else a.name
                    targets.append(sub if sub in modules else base)
            for t in targets:
                dst = _owner(t, modules)
                if dst is not None and dst != mod:
                    out.append(Edge(mod, dst, node.lineno, lazy))
        out.extend(_dynamic(mod, tree, modules))
    return sorted(set(out), key=lambda e: (e.src, e.dst, e.line))


def _dynamic(mod: str, tree: ast.AST, modules: dict[str, Path]) -> Iterator[Edge]:
    """String constants naming a dotted project module (not docstrings): imports by name at run time."""
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and id(node) not in docstrings
            and "." in node.value
            and node.value in modules
            and node.value != mod
        ):
            yield Edge(mod, node.value, node.lineno, True, True)


def cycles(modules: dict[str, Path], graph_edges: list[Edge]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted; sorted by first module."""
    adj: dict[str, set[str]] = {m: set() for m in modules}
    for e in graph_edges:
        adj[e.src].add(e.dst)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[list[str]] = []
    counter = 0

    def strongconnect(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(adj[v]):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(modules) + 100))
    try:
        for v in sorted(adj):
            if v not in index:
                strongconnect(v)
    finally:
        sys.setrecursionlimit(limit)
    return sorted(comps)


def upward(graph_edges: list[Edge]) -> list[Edge]:
    """Edges that break the layering (see the module docstring)."""
    return [e for e in graph_edges if _crosses_layers(e) or _uses_commands(e)]


def _crosses_layers(e: Edge) -> bool:
    src_pkg, dst_pkg = e.src.split(".")[0], e.dst.split(".")[0]
    return dst_pkg != src_pkg and dst_pkg not in ALLOWED.get(src_pkg, set())


def _uses_commands(e: Edge) -> bool:
    return _in(e.dst, COMMANDS) and not _in(e.src, COMMANDS) and e.src not in COMMAND_USERS


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def cycle_edges(comp: list[str], graph_edges: list[Edge]) -> list[Edge]:
    members = set(comp)
    return [e for e in graph_edges if e.src in members and e.dst in members]


def _fmt(e: Edge) -> str:
    how = ", by name" if e.dynamic else ", in a function" if e.lazy else ""
    return f"{e.src} -> {e.dst} (line {e.line}{how})"


def report(show_edges: bool = False) -> tuple[str, int]:
    """The printed report and the number of problems (cycles + upward imports)."""
    modules = discover()
    graph_edges = edges(modules)
    comps = cycles(modules, graph_edges)
    ups = upward(graph_edges)
    lines = [f"{len(modules)} modules, {len(graph_edges)} import edges"]
    lines.append(f"cycles: {len(comps)}")
    for i, comp in enumerate(comps, 1):
        lines.append(f"  cycle {i}: {', '.join(comp)}")
        lines.extend(f"    {_fmt(e)}" for e in cycle_edges(comp, graph_edges))
    lines.append(f"upward imports: {len(ups)}")
    lines.extend(f"  {_fmt(e)}" for e in ups)
    if show_edges:
        lines.append("edges:")
        lines.extend(f"  {_fmt(e)}" for e in sorted(graph_edges, key=lambda e: (e.src, e.dst, e.line)))
    return "\n".join(lines), len(comps) + len(ups)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--edges", action="store_true", help="also print every edge")
    args = parser.parse_args(argv)
    text, problems = report(args.edges)
    print(text)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
