"""``python -m framework.tools.deps``: pinrl's import graph, its cycles, and core → plugin imports.

Reads every module of framework/, robots/ and learners/ with :mod:`ast` (nothing is imported)
and records each ``import`` between them, at module level or inside a function ("lazy").
Prints the cycles (strongly connected components of more than one module), the imports that
go against the layering (the core, framework/*.py, importing robots/, learners/ or
framework/tools/; framework/control/ importing tools), and with ``--edges`` every edge.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("framework", "robots", "learners")


def module_name(path: Path, root: Path = ROOT) -> str:
    """``framework/tools/deps.py`` → ``framework.tools.deps`` (``__init__`` → the package)."""
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, known: set[str]) -> list[tuple[str, bool]]:
    """(imported pinrl module, lazy) for every import in ``path``, those under ``if
    TYPE_CHECKING:`` included: a circle of type-only imports is still a circle."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = {id(n) for n in tree.body}
    top |= {
        id(stmt)
        for block in tree.body
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for stmt in block.body
    }
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name:
                found.append((name, id(node) not in top))
    return sorted(set(found))


def graph(root: Path = ROOT) -> dict[str, dict[str, bool]]:
    """module → {imported module: lazy (True if only inside functions)}, for the tree at root."""
    paths = [p for pkg in PACKAGES for p in (root / pkg).rglob("*.py")]
    known = {module_name(p, root) for p in paths}
    out: dict[str, dict[str, bool]] = {}
    for p in sorted(paths):
        src, edges = module_name(p, root), {}
        for dst, lazy in imports(p, known):
            if dst != src and not src.startswith(dst + "."):  # a package's own __init__
                edges[dst] = edges.get(dst, True) and lazy
        out[src] = edges
    return out


def cycles(g: dict[str, dict[str, bool]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, {}):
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

    sys.setrecursionlimit(10_000)
    for v in sorted(g):
        if v not in index:
            visit(v)
    return sorted(found)


def layer(module: str) -> str:
    """core, control, ecosystem, tools, robots or learners."""
    parts = module.split(".")
    if parts[0] != "framework":
        return parts[0]
    rooms = ("control", "ecosystem", "tools")
    return parts[1] if len(parts) > 1 and parts[1] in rooms else "core"


ALLOWED = {
    "core": {"core"},
    "control": {"core", "control"},
    "ecosystem": {"core", "control", "ecosystem"},
    "tools": {"core", "control", "ecosystem", "tools", "robots", "learners"},
    "robots": {"core", "control", "robots"},
    "learners": {"core", "control", "learners"},
}
"""Which layers each layer may import: tools → ecosystem → control → core; robots, learners →
core."""


def violations(g: dict[str, dict[str, bool]]) -> list[tuple[str, str, bool]]:
    """(importer, imported, lazy) for each import against :data:`ALLOWED`."""
    return [(s, d, lazy) for s, edges in g.items() for d, lazy in edges.items()
            if layer(d) not in ALLOWED[layer(s)]]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Print the report; exit 1 if there is a cycle or a layering violation."""
    p = argparse.ArgumentParser(prog="python -m framework.tools.deps", description=__doc__)
    p.add_argument("--edges", action="store_true", help="also list every import edge")
    a = p.parse_args(argv)
    g = graph()
    found, bad = cycles(g), violations(g)
    n_edges = sum(len(e) for e in g.values())
    print(f"{len(g)} modules, {n_edges} imports between them")
    print(f"cycles: {len(found)}")
    for comp in found:
        print("  " + " ↔ ".join(comp))
    rule = "tools → ecosystem → control → core; plugins → core"
    print(f"imports against the layering ({rule}): {len(bad)}")
    for s, d, lazy in bad:
        print(f"  {s} → {d}{' (inside a function)' if lazy else ''}")
    if a.edges:
        for s, edges in g.items():
            for d, lazy in edges.items():
                print(f"{s} -> {d}{' [lazy]' if lazy else ''}")
    return 1 if found or bad else 0


if __name__ == "__main__":
    sys.exit(main())
