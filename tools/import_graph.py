"""The import graph between the files of ``cpmctl`` and ``firmware_protocol``, and its cycles.

Run from the repository root::

    python tools/import_graph.py            # prints the cycles; exits 1 if there is any
    python tools/import_graph.py --edges    # also prints every edge (file:line -> file)

Every ``import`` and ``from ... import`` statement of every module counts, wherever it stands:
at module level, inside functions and methods, under ``if TYPE_CHECKING:`` and in ``try:``
blocks (a deferred import is still a dependency between the two files; deferring it only hides
the cycle from the interpreter). Standard library only (``ast``): no module is imported.

Resolution of one statement to files of the two packages (anything else is ignored):

* ``import a.b.c``                  -> the file of ``a.b.c`` (``a/b/c.py`` or ``a/b/c/__init__.py``);
* ``from a.b import c``             -> the file of ``a.b.c`` if ``c`` is a submodule, else the
                                       file of ``a.b`` (``c`` is then a name defined in it);
* ``from .x import y`` / ``from .. import y``: the same, relative to the importing file's package.

The parent packages' ``__init__.py`` that Python also runs on the way (``a`` and ``a.b`` for
``import a.b.c``) are NOT counted as edges: every submodule would otherwise depend on its
package's ``__init__``, and every package whose ``__init__`` re-exports a submodule would form
a cycle that no file names. An edge is what a file's own import statement names.

A cycle is a strongly connected component of more than one file (Tarjan's algorithm).
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGES = ("cpmctl", "firmware_protocol")


@dataclass(frozen=True)
class Edge:
    """``src`` (a module name) imports ``dst`` at ``line`` of its file."""

    src: str
    dst: str
    line: int


def module_files(root: Path, packages=PACKAGES) -> dict[str, Path]:
    """{dotted module name: file} of every ``.py`` file under ``root/<package>``."""
    out: dict[str, Path] = {}
    for pkg in packages:
        base = root / pkg
        if not base.is_dir():
            raise FileNotFoundError(f"{base}: no such package directory")
        for path in sorted(base.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _is_package(name: str, files: dict[str, Path]) -> bool:
    return files[name].name == "__init__.py"


def _resolve_from(module: str, node: ast.ImportFrom, files: dict[str, Path]) -> str | None:
    """The absolute module name that ``from <...> import`` names, or None if it is outside."""
    if node.level == 0:
        return node.module
    # relative: level 1 is the importing file's own package
    pkg = module.split(".") if _is_package(module, files) else module.split(".")[:-1]
    up = node.level - 1
    if up > len(pkg) - 1:
        return None  # beyond the top-level package
    base = pkg[: len(pkg) - up]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str, files: dict[str, Path]) -> list[Edge]:
    """Every edge from ``module`` to a file of ``files``, one per imported file and statement."""
    tree = ast.parse(files[module].read_text(encoding="utf-8"), filename=str(files[module]))
    edges: list[Edge] = []
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_from(module, node, files)
            if base is None:
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                targets.append(sub if sub in files else base)
        else:
            continue
        seen = set()
        for t in targets:
            if t in files and t != module and t not in seen:
                seen.add(t)
                edges.append(Edge(module, t, node.lineno))
    return edges


def import_graph(root: Path, packages=PACKAGES) -> tuple[dict[str, Path], list[Edge]]:
    files = module_files(root, packages)
    edges = [e for m in files for e in imports_of(m, files)]
    return files, edges


def strongly_connected(nodes, edges: list[Edge]) -> list[list[str]]:
    """Tarjan's strongly connected components, each sorted, largest first then by name."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for e in edges:
        if e.dst not in succ[e.src]:
            succ[e.src].append(e.dst)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    comps: list[list[str]] = []
    counter = 0
    for start in sorted(succ):
        if start in index:
            continue
        # iterative depth-first search: (node, iterator over its successors)
        work = [(start, iter(succ[start]))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    comps.append(sorted(comp))
    return sorted(comps, key=lambda c: (-len(c), c))


def cycles(root: Path, packages=PACKAGES) -> tuple[list[list[str]], list[Edge], dict[str, Path]]:
    """(components of more than one file, all edges, files) of the tree at ``root``."""
    files, edges = import_graph(root, packages)
    return [c for c in strongly_connected(files, edges) if len(c) > 1], edges, files


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def report(root: Path, show_edges: bool = False, packages=PACKAGES) -> tuple[str, int]:
    """(the text to print, the number of cycles)."""
    comps, edges, files = cycles(root, packages)
    lines = [f"{len(files)} files, {len(edges)} import edges (every import statement, also inside functions)"]
    if show_edges:
        for e in sorted(edges, key=lambda e: (e.src, e.line)):
            lines.append(f"  {_rel(files[e.src], root)}:{e.line} -> {_rel(files[e.dst], root)}")
    if not comps:
        lines.append("no import cycles")
    for k, comp in enumerate(comps, 1):
        members = set(comp)
        lines.append(f"cycle {k}: {len(comp)} files: " + ", ".join(_rel(files[m], root) for m in comp))
        for e in sorted(edges, key=lambda e: (e.src, e.line)):
            if e.src in members and e.dst in members:
                lines.append(f"  {_rel(files[e.src], root)}:{e.line} imports {_rel(files[e.dst], root)}")
    return "\n".join(lines), len(comps)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent,
                    help="repository root (default: this checkout)")
    ap.add_argument("--edges", action="store_true", help="also print every edge")
    args = ap.parse_args(argv)
    try:
        text, n = report(args.root.resolve(), args.edges)
    except (FileNotFoundError, SyntaxError) as exc:
        print(f"import_graph: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 1 if n else 0


if __name__ == "__main__":
    sys.exit(main())
