"""Reading YAML files into plain data, with errors that name the file (the only I/O here)."""

from __future__ import annotations

import os
from typing import Any

import yaml

from cpmctl.errors import ConfigError


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys instead of silently keeping the last one."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)  # type: ignore[arg-type]
        if key in seen:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r} (line {mark.line + 1})", mark)
        seen[key] = loader.construct_object(value_node, deep=deep)  # type: ignore[arg-type]
    return seen


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """Parse a YAML file. Missing files, unreadable files and syntax errors become ConfigError."""
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError(name, "", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(name, "", "is a directory, not a YAML file") from None
    except OSError as err:
        raise ConfigError(name, "", f"cannot read: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(name, "", "is not UTF-8 text") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError(name, "", f"invalid YAML: {where}{problem}") from None
    if data is None:
        raise ConfigError(name, "", "is empty")
    return data


def resolve_relative(base_file: str, ref: str) -> str:
    """A path named inside a config file, taken relative to that file's folder."""
    if os.path.isabs(ref):
        return ref
    return os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(base_file)), ref))
