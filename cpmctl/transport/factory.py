"""Build a link from the transport section of the config: choosing a transport is a config
entry, not a code change.

Keys (a mapping, or an object with these attributes such as ``TransportConfig``)::

    kind           "can" | "serial"                      (alias: "transport")
    port           serial device path or pyserial URL    (serial)
    baudrate       serial line rate                      (serial, default 2000000)
    can_interface  python-can interface name             (can: socketcan, slcan, virtual, ...)
    can_channel    python-can channel                    (can: can0, /dev/ttyACM0, ...)
    can_bitrate    bit/s, or None to leave the interface as configured (can)
    can_options    mapping of extra can.Bus keyword arguments (can, optional)

Keys the daemon uses itself (``handshake_timeout``, ``watchdog_timeout``) are allowed and
ignored here; any other key is a :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from cpmctl.errors import ConfigError

from .base import Link
from .can_link import CanLink
from .serial_link import SerialLink

LINK_KEYS = frozenset({"kind", "transport", "port", "baudrate", "can_interface", "can_channel",
                       "can_bitrate", "can_options"})
DAEMON_KEYS = frozenset({"handshake_timeout", "watchdog_timeout"})


def _as_dict(cfg) -> dict:
    if isinstance(cfg, Mapping):
        return dict(cfg)
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    raise ConfigError("<transport>", "", f"expected a mapping or a config object, got "
                                         f"{type(cfg).__name__}")


def make_link(cfg, source: str = "<transport>", key_path: str = "transport") -> Link:
    """A closed :class:`Link` described by ``cfg``; open it with ``with link:`` or ``open()``.

    ``source`` and ``key_path`` name where the settings came from, for error messages."""
    d = _as_dict(cfg)
    unknown = sorted(set(d) - LINK_KEYS - DAEMON_KEYS)
    if unknown:
        raise ConfigError(source, f"{key_path}.{unknown[0]}",
                          f"unknown key (allowed: {', '.join(sorted(LINK_KEYS | DAEMON_KEYS))})")
    if "kind" in d and "transport" in d and d["kind"] != d["transport"]:
        raise ConfigError(source, f"{key_path}.kind", "kind and transport disagree")
    kind = d.get("kind", d.get("transport"))
    if kind == "serial":
        port = d.get("port")
        if not isinstance(port, str) or not port:
            raise ConfigError(source, f"{key_path}.port", f"must be a device path or URL, got {port!r}")
        baud = d.get("baudrate", 2_000_000)
        if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
            raise ConfigError(source, f"{key_path}.baudrate", f"must be an int > 0, got {baud!r}")
        return SerialLink(port, baud)
    if kind == "can":
        iface, chan = d.get("can_interface"), d.get("can_channel")
        for key, value in (("can_interface", iface), ("can_channel", chan)):
            if not isinstance(value, str) or not value:
                raise ConfigError(source, f"{key_path}.{key}", f"must be a non-empty string, got {value!r}")
        bitrate = d.get("can_bitrate")
        if bitrate is not None and (isinstance(bitrate, bool) or not isinstance(bitrate, int)
                                    or bitrate <= 0):
            raise ConfigError(source, f"{key_path}.can_bitrate", f"must be an int > 0, got {bitrate!r}")
        options = d.get("can_options") or {}
        if not isinstance(options, Mapping):
            raise ConfigError(source, f"{key_path}.can_options", f"must be a mapping, got {options!r}")
        return CanLink(iface, chan, bitrate, **dict(options))
    raise ConfigError(source, f"{key_path}.kind", f"must be 'can' or 'serial', got {kind!r}")
