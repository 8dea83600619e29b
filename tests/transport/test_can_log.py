"""`cpmctl daemon --can-log FILE`: the link's tap hands every frame, sent and received, to a writer
process that writes python-can's log formats; read back with python-can's own readers and
decoded with cpm.dbc. A bad file name is a usage error (exit 2)."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

import firmware_protocol as fp
from cpmctl.cli import main
from cpmctl.transport.can_link import CanLink
from cpmctl.transport.can_log import BATCH, CanLogWriter

DBC = Path(fp.__file__).parent / "cpm.dbc"


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log", ".csv"])
def test_every_frame_through_the_tap_is_in_the_log(tmp_path, suffix):
    out = tmp_path / f"bus{suffix}"
    channel = f"tools-canlog-{suffix[1:]}"
    host, fw = CanLink("virtual", channel), CanLink("virtual", channel)
    writer = CanLogWriter(out, channel="can0").start()
    sent, received = [], []
    with host, fw:
        host.tap = writer.offer
        for k in range(2 * BATCH + 5):  # more than two batches, and a partial one at close
            v = fp.encode(fp.VoltageCommand(k % 256, (1.0, -2.0, 0.5 * (k % 7), 0.0)))
            host.send(v)
            sent.append(v)
            e = fp.encode(fp.Heartbeat(k % 256))  # stands in for the firmware's reply
            fw.send(e)
            got = host.recv(2.0)
            assert got == e
            received.append(got)
    assert writer.close() == 0 and writer.dropped == 0
    msgs = list(can.LogReader(str(out)))
    assert len(msgs) == len(sent) + len(received)
    keeps_direction = suffix in (".blf", ".asc")
    tx = [fp.Frame(m.arbitration_id, bytes(m.data)) for m in msgs if not m.is_rx]
    frames = [fp.Frame(m.arbitration_id, bytes(m.data)) for m in msgs]
    assert frames[0::2] == sent and frames[1::2] == received
    if keeps_direction:
        assert tx == sent
    times = [m.timestamp for m in msgs]
    assert times == sorted(times)
    if suffix != ".asc":  # ASC stores times relative to its header's date
        assert times[0] > 1.6e9  # wall-clock epoch seconds


def test_the_log_decodes_with_the_dbc(tmp_path):
    cantools = pytest.importorskip("cantools")
    db = cantools.database.load_file(str(DBC))
    out = tmp_path / "bus.asc"
    w = CanLogWriter(out).start()
    frame = fp.encode(fp.VoltageCommand(7, (1.0, -2.0, 3.0, -4.0)))
    w.offer(frame, True)
    w.close()
    (m,) = list(can.LogReader(str(out)))
    sig = db.decode_message(m.arbitration_id, bytes(m.data))
    assert db.get_message_by_frame_id(m.arbitration_id).name == "VOLTAGE_CMD"
    assert sig["seq"] == 7 and sig["u_3"] == pytest.approx(-4.0)


@pytest.mark.parametrize("name,message", [("bus.pcap", "unknown log format '.pcap'"),
                                          ("no/such/dir/bus.blf", "does not exist")])
def test_a_bad_can_log_path_is_a_usage_error(tmp_path, capsys, name, message):
    code = main(["daemon", "--config", "config/controller.yaml", "--can-log", str(tmp_path / name)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


@pytest.mark.slow
def test_daemon_can_log_records_the_control_cycle(tmp_path):
    import os
    import signal

    from e2e_helpers import START_TIMEOUT, Procs, daemon_config, start_emulator, status, terminate, wait_for

    procs = Procs(tmp_path)
    try:
        _, link, _ = start_emulator(procs)
        sock = str(tmp_path / "d.sock")
        out = tmp_path / "bus.blf"
        d = procs.spawn("daemon", ["daemon", "--config", daemon_config(tmp_path), "--transport", "serial",
                                   "--port", link, "--socket", sock, "--can-log", str(out)])
        wait_for(lambda: os.path.exists(sock) and status(sock)["ok"], START_TIMEOUT, "daemon", d)
        wait_for(lambda: status(sock)["daemon"]["can_log"]["offered"] > 3000, 60, "frames through the tap", d)
        assert terminate(d, signal.SIGTERM) == 0
    finally:
        procs.close()
    ids = [(m.arbitration_id, m.is_rx) for m in can.LogReader(str(out))]
    assert (0x100, False) in ids and (0x110, True) in ids and (0x111, True) in ids  # VOLTAGE_CMD, ENCODER_A/B
    assert (0x400, False) in ids and (0x401, True) in ids  # the version handshake at start-up
