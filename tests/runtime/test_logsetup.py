"""journald: with JOURNAL_STREAM naming our stderr, a fault logs at priority 3 (a `<3>` prefix on
the stream, or PRIORITY=3 with MODE= and FAULT= fields in the native protocol); the log writes
happen on the listener thread, not on the thread that logs."""

from __future__ import annotations

import logging
import os
import socket
import struct
import subprocess
import sys
import threading

import pytest

from cpmctl.runtime.logsetup import encode_native, setup_logging, syslog_priority
from cpmctl.runtime.modes import Mode, ModeMachine


def parse_native(data: bytes) -> dict[str, str]:
    """Independent reader of systemd's native journal datagram (both field forms)."""
    out, i = {}, 0
    while i < len(data):
        nl = data.index(b"\n", i)
        line = data[i:nl]
        if b"=" in line:
            k, _, v = line.partition(b"=")
            out[k.decode()] = v.decode()
            i = nl + 1
        else:
            (n,) = struct.unpack("<Q", data[nl + 1:nl + 9])
            out[line.decode()] = data[nl + 9:nl + 9 + n].decode()
            assert data[nl + 9 + n:nl + 10 + n] == b"\n"
            i = nl + 10 + n
    return out


@pytest.fixture
def clean_root():
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    yield
    root.setLevel(level)
    root.handlers[:] = handlers


def _fault_through_the_mode_machine() -> None:
    m = ModeMachine()
    m.transition(Mode.HOLD, "hold command", 1.0)
    m.transition(Mode.FAULT, "ENCODER_STALE: no data for 5 cycles", 2.0, fault="ENCODER_STALE")


def test_syslog_priorities():
    assert [syslog_priority(x) for x in (logging.CRITICAL, logging.ERROR, logging.WARNING, logging.INFO,
                                         logging.DEBUG)] == [2, 3, 4, 6, 7]


def test_journal_stream_without_native_socket_prefixes_priorities(tmp_path, clean_root):
    path = tmp_path / "stderr.txt"
    with open(path, "w") as stream:
        st = os.fstat(stream.fileno())
        logs = setup_logging(logging.INFO, stream=stream, env={"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"},
                             journal_socket=str(tmp_path / "no-journal"))
        assert logs.kind == "prefix"
        _fault_through_the_mode_machine()
        logs.close()
    lines = path.read_text().splitlines()
    assert lines == ["<6>cpmctl.modes: mode DISABLED -> HOLD: hold command",
                     "<3>cpmctl.modes: mode HOLD -> FAULT: ENCODER_STALE: no data for 5 cycles"]


def test_journal_native_protocol_carries_priority_mode_and_fault(tmp_path, clean_root):
    jpath = str(tmp_path / "journal.sock")
    journal = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    journal.bind(jpath)
    journal.settimeout(10.0)
    try:
        with open(tmp_path / "stderr.txt", "w") as stream:
            st = os.fstat(stream.fileno())
            logs = setup_logging(logging.INFO, stream=stream, env={"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"},
                                 journal_socket=jpath)
            assert logs.kind == "journal"
            _fault_through_the_mode_machine()
            logging.getLogger("cpmctl.test").warning("two\nlines")
            logs.close()
        got = [parse_native(journal.recv(65536)) for _ in range(3)]
    finally:
        journal.close()
    hold, fault, multi = got
    assert hold["PRIORITY"] == "6" and hold["MODE"] == "HOLD" and "FAULT" not in hold
    assert fault["PRIORITY"] == "3" and fault["MODE"] == "FAULT" and fault["FAULT"] == "ENCODER_STALE"
    assert fault["MESSAGE"] == "mode HOLD -> FAULT: ENCODER_STALE: no data for 5 cycles"
    assert fault["SYSLOG_IDENTIFIER"] == "cpmctl" and fault["LOGGER"] == "cpmctl.modes"
    assert multi["MESSAGE"] == "two\nlines" and multi["PRIORITY"] == "4"


def test_native_encoding_of_a_value_with_a_newline():
    assert encode_native({"A": "x", "B": "1\n2"}) == b"A=x\nB\n" + struct.pack("<Q", 3) + b"1\n2\n"


def test_a_stream_journald_does_not_own_gets_plain_lines(tmp_path, clean_root):
    with open(tmp_path / "stderr.txt", "w") as stream:
        logs = setup_logging(logging.INFO, stream=stream, env={"JOURNAL_STREAM": "1:2"})
        assert logs.kind == "plain"
        _fault_through_the_mode_machine()
        logs.close()
    assert (tmp_path / "stderr.txt").read_text().splitlines()[-1] == \
        "ERROR cpmctl.modes: mode HOLD -> FAULT: ENCODER_STALE: no data for 5 cycles"


def test_the_logging_thread_does_not_write(clean_root):
    writers = []

    class Recording(logging.Handler):
        def emit(self, record):
            writers.append(threading.current_thread().name)

    logs = setup_logging(logging.INFO, env={})
    logs.listener.handlers = (Recording(),)
    logging.getLogger("cpmctl.modes").error("fault")
    logs.close()
    assert writers and threading.current_thread().name not in writers


def test_a_process_whose_stderr_is_the_journal_stream_prefixes_every_line(tmp_path):
    """The daemon's own start-up log, as systemd would collect it: priorities on every line."""
    r, w = os.pipe()
    st = os.fstat(w)
    env = {**os.environ, "JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}
    code = ("import logging, sys\n"
            "from cpmctl.runtime.logsetup import setup_logging\n"
            f"s = setup_logging(journal_socket={str(tmp_path / 'none')!r})\n"
            "logging.getLogger('cpmctl.daemon').warning('watchdog withheld')\n"
            "logging.getLogger('cpmctl.daemon').info('ready')\n"
            "s.close()\n")
    p = subprocess.Popen([sys.executable, "-c", code], stderr=w, env=env)
    os.close(w)
    with os.fdopen(r) as fh:
        out = fh.read()
    assert p.wait(60) == 0
    assert out.splitlines() == ["<4>cpmctl.daemon: watchdog withheld", "<6>cpmctl.daemon: ready"]
