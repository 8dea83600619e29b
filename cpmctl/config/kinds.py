"""The kinds of config file cpmctl reads, and how to tell them apart (for `cpmctl config check`).

Each kind names the loader that validates it fully, imported lazily. A file's kind is given
explicitly or recognised by a top-level key that only that kind has.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from cpmctl.config.yamlio import read_yaml
from cpmctl.errors import ConfigError

# kind -> (top-level key that identifies it, "module:function" loader)
KINDS: dict[str, tuple[str, str]] = {
    "robot": ("geometry", "cpmctl.config:load_robot"),
    "controller": ("controllers", "cpmctl.config.controller:load_controller"),
    "emulator": ("plant", "cpmctl.emulator.stability:load_checked"),  # the schema, then the plant's physics
}


def loader(kind: str) -> Callable[[str], Any]:
    mod, fn = KINDS[kind][1].split(":")
    return getattr(importlib.import_module(mod), fn)


def detect_kind(path: str) -> str:
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(path, "", "must be a mapping at the top level")
    for kind, (key, _) in KINDS.items():
        if key in data:
            return kind
    keys = ", ".join(f"'{k}' ({kind})" for kind, (k, _) in KINDS.items())
    raise ConfigError(path, "", f"cannot tell what kind of config this is: expected a top-level key {keys}")


def check_file(path: str, kind: str | None = None) -> tuple[str, Any]:
    """Fully load and validate ``path``; returns (kind, loaded object). Raises ConfigError."""
    if kind is None:
        kind = detect_kind(path)
    return kind, loader(kind)(path)
