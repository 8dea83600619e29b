"""The stale-compiled-layout guard (cpmctl.layout_guard): every kernel module that reads a packed
layout carries it, and a numba cache written under another layout is refused at import."""

from __future__ import annotations

import ast
import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cpmctl import layout_guard
from cpmctl.errors import CpmError, StaleKernelCache

PKG = Path(layout_guard.__file__).resolve().parent
GUARDED_PACKAGES = ("model", "control", "paths", "runtime")  # the emulator has its own guard (plant_layout)


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(PKG.parent).with_suffix("").parts)


def _is_kernel_module(tree: ast.Module) -> bool:
    """Has a function decorated with njit(cache=True)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "njit":
            if any(k.arg == "cache" and getattr(k.value, "value", False) is True for k in node.keywords):
                return True
    return False


def _sources():
    for package in GUARDED_PACKAGES:
        for path in sorted((PKG / package).glob("*.py")):
            yield path, ast.parse(path.read_text())


KERNEL_MODULES = {_module_name(p) for p, tree in _sources() if _is_kernel_module(tree)}


def _reads_a_layout(tree: ast.Module) -> bool:
    """Imports from a layout module or from another kernel module (whose code it then embeds)."""
    read = set(layout_guard.LAYOUT_MODULES) | KERNEL_MODULES
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = {node.module} | {f"{node.module}.{a.name}" for a in node.names}  # from cpmctl.model import layout
        elif isinstance(node, ast.Import):
            names = {a.name for a in node.names}
        else:
            continue
        if names & read:
            return True
    return False


def _must_be_guarded():
    return sorted(_module_name(p) for p, tree in _sources()
                  if _is_kernel_module(tree) and _reads_a_layout(tree)
                  and _module_name(p) not in layout_guard.LAYOUT_MODULES)  # a layout's own helpers cannot be stale


def test_every_kernel_module_that_reads_a_layout_checks_it_at_import():
    guarded = _must_be_guarded()
    assert "cpmctl.control.tfl" in guarded and "cpmctl.runtime.servo" in guarded  # the scan sees them
    for name in guarded:
        text = (PKG.parent / (name.replace(".", "/") + ".py")).read_text()
        assert "\ncheck_compiled_layout(layout_seen_k)\n" in text, f"{name}: no import-time layout check"
        mod = importlib.import_module(name)
        assert mod.layout_seen_k() == layout_guard.FINGERPRINT, name


def test_a_kernel_compiled_against_another_layout_is_refused_with_a_clear_error():
    stale = lambda: layout_guard.FINGERPRINT ^ 1  # what an old cache answers  # noqa: E731
    stale.__module__ = "cpmctl.control.tfl"
    with pytest.raises(StaleKernelCache, match=r"cpmctl\.control\.tfl: numba's cache holds kernels compiled "
                                                r"against another packed-array layout.*\*\.nbi and \*\.nbc"):
        layout_guard.check_compiled_layout(stale)
    assert issubclass(StaleKernelCache, CpmError) and issubclass(StaleKernelCache, ImportError)  # one line in the CLI


def test_the_fingerprint_covers_every_index_of_the_layouts():
    names = {n for m in layout_guard.LAYOUT_MODULES for n, _ in layout_guard.layout_constants(m)}
    assert {"S_STARTED", "G_VLIM", "PG_AUTH_FLOOR", "W_M", "WORK_LEN", "MOT0", "ACT_PER", "C_RADIUS", "R_Q"} <= names


_IMPORT = "import cpmctl.control.tfl, cpmctl.runtime.servo; print('loaded')"


@pytest.mark.slow
def test_moving_an_index_after_the_kernels_were_cached_refuses_the_stale_cache(tmp_path):
    """The real thing in a copy of the package: cache the kernels, move two indices of the TFL
    state in control/layout.py (tfl.py itself unchanged, so numba would load its cache), import again."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    for pkg in ("cpmctl", "firmware_protocol"):
        shutil.copytree(PKG.parent / pkg, src / pkg, ignore=ignore, symlinks=True)
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))

    def load():
        return subprocess.run([sys.executable, "-c", _IMPORT], env=env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=600)

    first = load()
    assert first.returncode == 0 and "loaded" in first.stdout, first.stderr
    layout = src / "cpmctl" / "control" / "layout.py"
    text = layout.read_text()
    assert "S_PI_PREV = 2" in text and "S_STARTED = 3" in text
    layout.write_text(text.replace("S_PI_PREV = 2", "S_PI_PREV = 3").replace("S_STARTED = 3", "S_STARTED = 2"))
    second = load()
    assert second.returncode != 0
    assert "StaleKernelCache" in second.stderr and "compiled against another packed-array layout" in second.stderr
    for f in [*(tmp_path / "numba-cache").rglob("*.nbi"), *(tmp_path / "numba-cache").rglob("*.nbc")]:
        f.unlink()  # what the message says to do
    third = load()
    assert third.returncode == 0 and "loaded" in third.stdout, third.stderr
