"""The one registry of path kinds: what the config schema, the kernels and the experiments know of one.

Each :class:`PathKind` names the kind as controller.yaml writes it (``kind:``), the int id the
jitted dispatcher :mod:`cpmctl.paths.kernels` branches on, the length of its packed parameters,
the validated spec class (its NumPy geometry: :mod:`cpmctl.paths.spec`) and its config section.
Named paths (paper-fig3, paper-fig4, vertical-ellipse) are entries of controller.yaml's ``paths:``,
the operator's one definition of them; this registry holds the kinds they are made of.

No numba here (the config loader imports it). Adding a kind: docs/extending.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import cpmctl.paths.layout as L
from cpmctl.paths.ellipse_spec import EllipsePath, EllipseSection
from cpmctl.paths.spec import CirclePath, CircleSection


@dataclass(frozen=True)
class PathKind:
    name: str  # `kind:` in controller.yaml
    kind: int  # the kernels' id (cpmctl.paths.layout PATH_*)
    params_len: int  # length of spec.params()
    spec: type  # the validated path (CirclePath, ...)
    section: type  # its controller.yaml section (with to_path(name) -> spec)
    help: str


_ENTRIES = (
    PathKind("circle", L.PATH_CIRCLE, L.CIRCLE_LEN, CirclePath, CircleSection,
             "a circle: cylinder and plane (16)-(19)"),
    PathKind("ellipse", L.PATH_ELLIPSE, L.ELLIPSE_LEN, EllipsePath, EllipseSection,
             "an ellipse: elliptic cylinder and plane, arc-length projection (cpmctl.paths.ellipse)"),
)

KINDS: Mapping[str, PathKind] = MappingProxyType({k.name: k for k in _ENTRIES})
DEFAULT_KIND = "circle"  # a `paths:` entry without `kind:`
SECTIONS: Mapping[str, type] = MappingProxyType({k.name: k.section for k in _ENTRIES})
if len({k.kind for k in _ENTRIES}) != len(_ENTRIES):  # pragma: no cover - a registry edit gone wrong
    raise RuntimeError("cpmctl.paths.registry: two path kinds share a kernel id")


def kind_of(path) -> PathKind:
    """The registry entry of a path spec."""
    for k in _ENTRIES:
        if isinstance(path, k.spec):
            return k
    raise TypeError(f"{type(path).__name__} is not a registered path kind")
