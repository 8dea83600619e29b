"""A sustained 1 kHz control-cycle exchange for 10 s over every transport, with zero loss.

The host sends VOLTAGE_CMD at 1 kHz on absolute deadlines; a firmware stand-in in a thread
answers each with ENCODER_A + ENCODER_B carrying values derived from the command, so every
cycle is checked for loss, order and content. The achieved rate and the number of replies
that missed their 1 ms slot are recorded as test properties, not asserted (no timed asserts).
"""

from __future__ import annotations

import threading
import time

import pytest

import firmware_protocol as fp
from cpmctl.transport import PAIR_KINDS, open_link_pair
from firmware_protocol import DeviceState

CYCLES = 10_000
PERIOD = 0.001


pytestmark = pytest.mark.usefixtures("no_leaked_links")


def _voltages(k: int) -> tuple[float, float, float, float]:
    return ((k % 1000) * 0.02 - 10.0, -((k % 700) * 0.004), 1.0, -1.0)


def _reply_positions(cmd: fp.VoltageCommand) -> tuple[float, float, float, float]:
    # what the stand-in firmware reports: a function of the command it answers
    return (cmd.seq * 0.5, cmd.u[0] / 100.0, cmd.u[1] / 100.0, 0.25)


class FirmwareStandIn(threading.Thread):
    def __init__(self, link):
        super().__init__(daemon=True)
        self.link = link
        self.stop = threading.Event()
        self.tracker = fp.SequenceTracker()
        self.decoder = fp.CountingDecoder()
        self.error: BaseException | None = None

    def run(self):
        try:
            while not self.stop.is_set():
                frame = self.link.recv(0.05)
                if frame is None:
                    continue
                cmd = self.decoder.decode(frame)
                if isinstance(cmd, fp.VoltageCommand) and self.tracker.accept(cmd.seq):
                    a, b = fp.encoder_messages(cmd.seq, DeviceState.ENABLED, _reply_positions(cmd))
                    self.link.send(fp.encode(a))
                    self.link.send(fp.encode(b))
        except BaseException as err:  # reported by the test
            self.error = err


@pytest.mark.slow
@pytest.mark.parametrize("kind", PAIR_KINDS)
def test_sustained_1khz_exchange_for_10_s_with_zero_loss(kind, request):
    host, device = open_link_pair(kind)
    firmware = FirmwareStandIn(device)
    firmware.start()
    assembler = fp.CycleAssembler()
    decoder = fp.CountingDecoder()
    expected: dict[int, tuple] = {}
    cycles: list[fp.EncoderCycle] = []
    missed_slot = 0

    def take(frame) -> fp.EncoderCycle | None:
        msg = decoder.decode(frame)
        cyc = assembler.feed(msg) if isinstance(msg, (fp.EncoderA, fp.EncoderB)) else None
        if cyc is not None:
            cycles.append(cyc)
        return cyc

    try:
        t0 = time.monotonic()
        deadline = t0
        for k in range(CYCLES):
            seq = k % fp.SEQ_MODULO
            cmd = fp.VoltageCommand(seq, _voltages(k))
            frame = fp.encode(cmd)
            expected[seq] = _reply_positions(fp.decode(frame))
            host.send(frame)
            deadline += PERIOD
            done = False
            while not done:
                frame = host.recv(max(0.0, deadline - time.monotonic()))
                if frame is None:
                    break
                cyc = take(frame)
                done = cyc is not None and cyc.seq == seq
            missed_slot += not done
            # wait out the rest of the period (absolute deadline, no drift)
            while (rest := deadline - time.monotonic()) > 0:
                frame = host.recv(rest)
                if frame is not None:
                    take(frame)
            if len(cycles) < k - 200:  # far behind: let the stand-in catch up (a starved thread
                stall_end = time.monotonic() + 5.0  # on a loaded machine), unless it stopped answering
                while len(cycles) < k - 10 and time.monotonic() < stall_end:
                    if (frame := host.recv(0.05)) is not None:
                        take(frame)
                if len(cycles) < k - 200:
                    break
                deadline = time.monotonic()  # go on from now, not by sending a burst
        elapsed = time.monotonic() - t0
        end = time.monotonic() + 2.0
        while len(cycles) < CYCLES and time.monotonic() < end:
            frame = host.recv(0.05)
            if frame is not None:
                take(frame)
    finally:
        firmware.stop.set()
        firmware.join(2.0)
        host.close()
        device.close()

    # measurements, not assertions: shown in the junit report and with -rP
    request.node.user_properties += [("cycles_per_second", round(CYCLES / elapsed, 1)),
                                     ("replies_missing_their_1ms_slot", missed_slot)]
    print(f"{kind}: {CYCLES / elapsed:.1f} cycles/s, {missed_slot} replies missed their slot")
    assert firmware.error is None, firmware.error
    # zero loss, in order, right content
    assert len(cycles) == CYCLES
    assert [c.seq for c in cycles] == [k % 256 for k in range(CYCLES)]
    assert assembler.counters == {"complete": CYCLES, "incomplete": 0, "lost": 0,
                                  "duplicate": 0, "stale": 0, "state_mismatch": 0}
    for k in (0, 1, 255, 256, 4321, CYCLES - 1):
        want = (k % 256 * 0.5, _voltages(k)[0] / 100.0, _voltages(k)[1] / 100.0, 0.25)
        assert cycles[k].position == pytest.approx(want, abs=fp.MOTOR_ANGLE_LSB)
    assert decoder.errors == 0 and firmware.decoder.errors == 0
    assert firmware.tracker.counters == {"accepted": CYCLES, "duplicate": 0, "stale": 0,
                                         "lost": 0, "resync": 0}
    for link in (host, device):
        c = link.counters
        errors = {k: v for k, v in c.items() if k not in ("tx_frames", "rx_frames", "commands",
                                                          "host_frames", "delivered")}
        assert all(v == 0 for v in errors.values()), (link.name, errors)
    assert host.counters["tx_frames"] == CYCLES and host.counters["rx_frames"] == 2 * CYCLES
    assert device.counters["rx_frames"] == CYCLES and device.counters["tx_frames"] == 2 * CYCLES
