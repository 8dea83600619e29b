"""The control laws' names are string literals in at most one file of cpmctl/runtime, cli and config.

Issue 12: adding a law should be a new module plus one registry entry; a law name written as a
literal in several files of the service layers means every one of them must change with it.

What counts (by ``ast``, not grep): a string constant whose value is exactly one of LAW_NAMES.
Comments are not in the tree; docstrings and any other bare string statement are skipped, and
f-string fragments never equal a whole name.

The one false positive, and how it is excluded: ``"pid"`` is also the usual key of a process id,
as in ``{"pid": os.getpid()}`` (daemon status) or ``{"pid": child.pid}``. A ``"pid"`` literal is
taken as a process-id key, and not counted, only when it is a dict-literal key whose value is a
process-id expression: a call of ``getpid``, an attribute ``.pid`` or a variable named ``pid``.
Every other ``"pid"`` counts, so the rule can only under-count a law name written exactly in
that process-id shape.
"""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAYERS = ("cpmctl/runtime", "cpmctl/cli", "cpmctl/config")
LAW_NAMES = frozenset({"robust", "state_feedback", "state-feedback", "pid"})
MAX_FILES = 1


def _is_process_id(value: ast.expr) -> bool:
    if isinstance(value, ast.Call):
        f = value.func
        return (isinstance(f, ast.Attribute) and f.attr == "getpid") or (isinstance(f, ast.Name) and f.id == "getpid")
    if isinstance(value, ast.Attribute):
        return value.attr == "pid"
    return isinstance(value, ast.Name) and value.id == "pid"


def law_name_literals(source: str, filename: str = "<src>") -> list[tuple[int, str]]:
    """(line, name) of every string literal in ``source`` that is a law name, as the module doc says."""
    tree = ast.parse(source, filename=filename)
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            skip.add(id(node.value))  # docstrings and other bare strings
        elif isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values, strict=True):
                if isinstance(k, ast.Constant) and k.value == "pid" and _is_process_id(v):
                    skip.add(id(k))
    return sorted(
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
        and node.value in LAW_NAMES and id(node) not in skip
    )


def files_with_law_names(root: pathlib.Path = ROOT) -> dict[str, list[tuple[int, str]]]:
    out = {}
    for layer in LAYERS:
        for path in sorted((root / layer).rglob("*.py")):
            hits = law_name_literals(path.read_text(encoding="utf-8"), str(path))
            if hits:
                out[path.relative_to(root).as_posix()] = hits
    return out


def test_the_counter_sees_literals_in_code_but_not_in_comments_docstrings_or_process_ids():
    src = '''"""Module doc naming robust and pid."""
import os
# a comment: "robust"
def f(run, c):
    """Docstring: 'state_feedback'."""
    "a bare string: pid"
    if run.controller == "pid":
        return {"pid": os.getpid(), "child": {"pid": c.pid}}
    return CHOICES.get("state-feedback", "robust"), f"{run.controller} robust"
status = {"pid": "pid"}
'''
    assert law_name_literals(src) == [(7, "pid"), (9, "robust"), (9, "state-feedback"), (10, "pid"), (10, "pid")]


def test_the_layers_exist():
    # a renamed folder would make the count below vacuously 0
    for layer in LAYERS:
        assert list((ROOT / layer).glob("*.py")), layer


def test_law_names_are_literals_in_at_most_one_file_of_runtime_cli_config():
    found = files_with_law_names()
    listing = "\n".join(f"{f}: {hits}" for f, hits in found.items())
    assert len(found) <= MAX_FILES, f"{len(found)} files hold law names as literals:\n{listing}"
