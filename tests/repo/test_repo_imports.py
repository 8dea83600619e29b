"""The import graph between files (tools/import_graph.py): the checker itself, and no cycle in the repo.

Issue 12 asks for no import cycle between files, every import counted, also inside functions.
"""

from __future__ import annotations

import importlib.util
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "import_graph.py"


def load_tool():
    spec = importlib.util.spec_from_file_location("import_graph", TOOL)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve the module by name
    spec.loader.exec_module(mod)
    return mod


def write_tree(root: pathlib.Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_a_cycle_through_an_import_inside_a_function_is_found(tmp_path):
    write_tree(tmp_path, {
        "pk/__init__.py": "",
        "pk/a.py": "from pk.b import thing\n",
        "pk/b.py": "def thing():\n    from pk import a\n    return a\n",
        "pk/c.py": "import pk.a\n",  # depends on the cycle, is not part of it
    })
    ig = load_tool()
    comps, edges, files = ig.cycles(tmp_path, ("pk",))
    assert comps == [["pk.a", "pk.b"]]
    assert ig.Edge("pk.b", "pk.a", 2) in edges  # the deferred import, at its own line
    text, n = ig.report(tmp_path, packages=("pk",))
    assert n == 1 and "pk/b.py:2 imports pk/a.py" in text


def test_relative_imports_and_type_checking_blocks_count(tmp_path):
    write_tree(tmp_path, {
        "pk/__init__.py": "",
        "pk/sub/__init__.py": "",
        "pk/sub/x.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..y import Y\n",
        "pk/y.py": "from .sub import x\n",
    })
    comps, _, _ = load_tool().cycles(tmp_path, ("pk",))
    assert comps == [["pk.sub.x", "pk.y"]]


def test_a_package_reexporting_its_submodule_is_no_cycle(tmp_path):
    # pk/__init__ re-exports pk.m, and pk.m imports pk.n: Python runs pk/__init__ on the way to
    # pk.n, but no file names pk/__init__, so there is no cycle between files.
    write_tree(tmp_path, {
        "pk/__init__.py": "from pk.m import f\n",
        "pk/m.py": "from pk.n import g\ndef f():\n    return g()\n",
        "pk/n.py": "def g():\n    return 1\n",
    })
    ig = load_tool()
    comps, edges, _ = ig.cycles(tmp_path, ("pk",))
    assert comps == []
    assert {(e.src, e.dst) for e in edges} == {("pk", "pk.m"), ("pk.m", "pk.n")}


def test_from_package_import_name_resolves_to_the_package_file(tmp_path):
    # ``from pk import f`` where f is defined in pk/__init__.py is an edge to pk/__init__.py, so a
    # cycle through a package's __init__ that a file does name is found.
    write_tree(tmp_path, {
        "pk/__init__.py": "from pk.m import helper\ndef f():\n    return helper\n",
        "pk/m.py": "def helper():\n    from pk import f\n    return f\n",
    })
    comps, _, _ = load_tool().cycles(tmp_path, ("pk",))
    assert comps == [["pk", "pk.m"]]


def test_the_tool_runs_on_the_repo_and_its_exit_code_says_whether_there_are_cycles():
    comps, edges, _ = load_tool().cycles(ROOT)
    assert len(edges) > 100  # it saw the package, not an empty tree
    run = subprocess.run([sys.executable, str(TOOL)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert run.returncode == (1 if comps else 0), run.stdout + run.stderr
    assert run.stdout.count("\ncycle ") == len(comps)


def test_no_import_cycle_between_files_of_the_repo():
    text, n = load_tool().report(ROOT)
    assert n == 0, text
