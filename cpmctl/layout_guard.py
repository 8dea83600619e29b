"""The stale-compiled-layout guard of every numba kernel module outside the emulator.

The kernels read flat float64 arrays by indices defined in the layout modules
(:data:`LAYOUT_MODULES`), and numba compiles those indices in as constants, also into every
kernel that calls a kernel of another file. numba's on-disk cache (``cache=True``) keys a
kernel on the stamp of its OWN source file only, so after an index moves in a layout module a
cached kernel compiled against the old indices would load and silently read the wrong entries.

So every kernel module that reads a layout (directly, or through a kernel of another file)
compiles :data:`FINGERPRINT` into its own ``layout_seen_k`` and checks it when it is imported::

    from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout

    @njit(cache=True)
    def layout_seen_k():
        return FINGERPRINT

    check_compiled_layout(layout_seen_k)

The check loads ``layout_seen_k`` from the cache (or compiles it) at import, before any other
kernel of the module can run; a cache written under another layout answers with the old
fingerprint, and :func:`check_compiled_layout` raises :class:`~cpmctl.errors.StaleKernelCache`
naming the module and the files to delete. ``tests/test_kernels_layout_guard.py`` checks that
every kernel module carries the guard (docs/kernels.md). (The emulator's plant kernels have their own guard:
``cpmctl.emulator.plant_layout.check_compiled_layout``.)
"""

from __future__ import annotations

import zlib
from importlib import import_module

from cpmctl.errors import StaleKernelCache

# every module whose constants a kernel compiles in (the packed P, path, law and record layouts)
LAYOUT_MODULES = ("cpmctl.model.layout", "cpmctl.paths.layout", "cpmctl.control.layout", "cpmctl.runtime.record")


def layout_constants(module_name: str) -> list[tuple[str, int | float]]:
    """The (name, value) of every upper-case int or float constant of a layout module, sorted."""
    mod = import_module(module_name)
    return sorted((k, v) for k, v in vars(mod).items() if k.isupper() and type(v) in (int, float))


def fingerprint(module_names=LAYOUT_MODULES) -> int:
    """CRC-32 of every layout constant (names and values) of ``module_names``: any moved, added
    or removed index changes it. Deterministic across processes (no hash randomisation)."""
    text = repr([(m, layout_constants(m)) for m in module_names])
    return zlib.crc32(text.encode())


FINGERPRINT = fingerprint()


def check_compiled_layout(*layout_seen_functions) -> None:
    """Raise StaleKernelCache if a kernel module's cached kernels were compiled against another layout."""
    for fn in layout_seen_functions:
        seen = int(fn())
        if seen != FINGERPRINT:
            cache = getattr(getattr(fn, "_cache", None), "_cache_path", None)  # numba's, where it can say
            where = f" in {cache}" if cache else " (__pycache__ beside the module, or under NUMBA_CACHE_DIR)"
            raise StaleKernelCache(
                f"{fn.__module__}: numba's cache holds kernels compiled against another packed-array layout "
                f"(fingerprint {seen:#010x}, now {FINGERPRINT:#010x}); delete the cached kernels{where}: "
                f"the *.nbi and *.nbc files"
            )
