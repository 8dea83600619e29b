"""The daemon's logging: journald priorities and fields under systemd, and no log I/O on the loop thread.

Every handler sits behind one :class:`logging.handlers.QueueHandler`: a ``log.warning(...)`` on
the real-time loop thread only puts the record on a queue (no formatting, no write); a listener
thread formats and writes it.

Where the lines go:

* ``JOURNAL_STREAM`` set and naming our stderr (systemd connected stderr to the journal, see
  systemd.exec(5)) and the journal's native socket reachable: each record is one datagram in
  the native protocol, with ``PRIORITY`` (syslog level), ``MESSAGE``, ``SYSLOG_IDENTIFIER``,
  ``LOGGER``, and ``MODE=`` / ``FAULT=`` for mode changes and faults (``journalctl -p warning``,
  ``journalctl MODE=FAULT``);
* ``JOURNAL_STREAM`` set but no native socket: stderr lines prefixed ``<N>`` (sd-daemon(3)),
  which journald turns into the priority;
* otherwise (a terminal, a test): plain ``LEVEL logger: message`` lines on stderr.

A record carries the fields through ``extra``: ``log.error("...", extra={"cpm_mode": "FAULT",
"cpm_fault": "ENCODER_FAULT"})`` (see :meth:`cpmctl.runtime.modes.ModeMachine.transition`).
"""

from __future__ import annotations

import contextlib
import logging
import logging.handlers
import os
import queue
import socket
import struct
import sys
from collections.abc import Mapping
from typing import TextIO

JOURNAL_SOCKET = "/run/systemd/journal/socket"
IDENTIFIER = "cpmctl"
PLAIN_FORMAT = "%(levelname)s %(name)s: %(message)s"
# the record attributes that become journal fields (``extra={...}``)
FIELDS = {"cpm_mode": "MODE", "cpm_fault": "FAULT"}


def syslog_priority(levelno: int) -> int:
    """logging level -> syslog priority: 3 err, 4 warning, 6 info, 7 debug (2 crit)."""
    if levelno >= logging.CRITICAL:
        return 2
    if levelno >= logging.ERROR:
        return 3
    if levelno >= logging.WARNING:
        return 4
    if levelno >= logging.INFO:
        return 6
    return 7


def journal_stream_is(stream: TextIO, env: Mapping[str, str]) -> bool:
    """True when ``$JOURNAL_STREAM`` ("dev:inode") names the file ``stream`` writes to."""
    value = env.get("JOURNAL_STREAM", "")
    try:
        dev, ino = (int(x) for x in value.split(":"))
        st = os.fstat(stream.fileno())
    except (ValueError, OSError, AttributeError):
        return False
    return (st.st_dev, st.st_ino) == (dev, ino)


class PrefixFormatter(logging.Formatter):
    """``<N>logger: message``: the sd-daemon priority prefix for a stream journald reads."""

    def format(self, record: logging.LogRecord) -> str:
        text = f"{record.name}: {record.getMessage()}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        prefix = f"<{syslog_priority(record.levelno)}>"
        return "\n".join(prefix + line for line in text.split("\n"))


def encode_native(fields: Mapping[str, str]) -> bytes:
    """The journal's native datagram: ``KEY=value\\n``, or ``KEY\\n<u64 LE length>value\\n`` when
    the value holds a newline (systemd's "Native Journal Protocol")."""
    out = bytearray()
    for key, value in fields.items():
        data = value.encode("utf-8", "replace")
        if b"\n" in data:
            out += key.encode() + b"\n" + struct.pack("<Q", len(data)) + data + b"\n"
        else:
            out += key.encode() + b"=" + data + b"\n"
    return bytes(out)


class JournalHandler(logging.Handler):
    """Send each record to journald's native socket, with priority and the MODE/FAULT fields."""

    def __init__(self, path: str = JOURNAL_SOCKET, identifier: str = IDENTIFIER):
        super().__init__()
        self.path = path
        self.identifier = identifier
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.connect(path)  # OSError if journald is not there: the caller falls back

    def fields(self, record: logging.LogRecord) -> dict[str, str]:
        message = record.getMessage()
        if record.exc_info:
            message += "\n" + logging.Formatter().formatException(record.exc_info)
        f = {
            "MESSAGE": message,
            "PRIORITY": str(syslog_priority(record.levelno)),
            "SYSLOG_IDENTIFIER": self.identifier,
            "LOGGER": record.name,
            "CODE_FILE": record.pathname,
            "CODE_LINE": str(record.lineno),
            "CODE_FUNC": record.funcName,
        }
        for attr, name in FIELDS.items():
            value = getattr(record, attr, None)
            if value is not None:
                f[name] = str(value)
        return f

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.sock.send(encode_native(self.fields(record)))
        except Exception:  # noqa: BLE001 - logging must never raise into the daemon
            self.handleError(record)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()
        super().close()


class _DeferredQueueHandler(logging.handlers.QueueHandler):
    """Queue the record as it is: the listener thread formats it (QueueHandler.prepare would
    format on the caller's thread, the real-time loop)."""

    def prepare(self, record: logging.LogRecord) -> logging.LogRecord:
        return record


class LogSetup:
    """The installed handlers; :meth:`close` flushes the queue and removes them."""

    def __init__(self, kind: str, listener: logging.handlers.QueueListener, queue_handler: logging.Handler,
                 target: logging.Handler):
        self.kind = kind  # "journal", "prefix" or "plain"
        self.listener = listener
        self.queue_handler = queue_handler
        self.target = target

    def close(self) -> None:
        root = logging.getLogger()
        root.removeHandler(self.queue_handler)
        self.listener.stop()  # writes what is queued, then joins the thread
        self.target.close()


def setup_logging(level: int = logging.INFO, stream: TextIO | None = None,
                  env: Mapping[str, str] | None = None, journal_socket: str = JOURNAL_SOCKET) -> LogSetup:
    """Install the root handler as the module doc says; returns the :class:`LogSetup`."""
    stream = stream if stream is not None else sys.stderr
    env = os.environ if env is None else env
    target: logging.Handler
    kind = "plain"
    if journal_stream_is(stream, env):
        try:
            target = JournalHandler(journal_socket)
            kind = "journal"
        except OSError:
            target = logging.StreamHandler(stream)
            target.setFormatter(PrefixFormatter())
            kind = "prefix"
    else:
        target = logging.StreamHandler(stream)
        target.setFormatter(logging.Formatter(PLAIN_FORMAT))
    q: queue.SimpleQueue = queue.SimpleQueue()
    qh = _DeferredQueueHandler(q)
    listener = logging.handlers.QueueListener(q, target, respect_handler_level=False)
    root = logging.getLogger()
    root.setLevel(level)
    root.addHandler(qh)
    listener.start()
    return LogSetup(kind, listener, qh, target)
