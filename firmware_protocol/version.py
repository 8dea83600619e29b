"""Protocol version and the compatibility rule (SPEC.md, "Versioning").

Major: incompatible change (an id, a layout, a scale or a semantic changed). Peers with different
majors refuse each other. Minor: backward-compatible addition (a new message, a new fault bit,
use of a reserved bit); peers with equal majors work together.
"""

from __future__ import annotations

from .errors import VersionMismatchError

PROTOCOL_MAJOR = 1
PROTOCOL_MINOR = 0
PROTOCOL_VERSION = (PROTOCOL_MAJOR, PROTOCOL_MINOR)


def is_compatible(major: int) -> bool:
    """True if a peer speaking protocol ``major.x`` may talk to us."""
    return major == PROTOCOL_MAJOR


def check_compatible(major: int, minor: int, peer: str = "firmware") -> None:
    """Raise :class:`VersionMismatchError` unless ``major`` equals our major version."""
    if not is_compatible(major):
        raise VersionMismatchError(PROTOCOL_VERSION, (major, minor), peer)
