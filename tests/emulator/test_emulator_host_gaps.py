"""The emulated firmware's clock during host stalls (cpmctl/emulator/host_clock.py,
docs/emulator-time.md), on fake clocks. A running emulator is one whose device is called every
millisecond; a controller that runs sends one VOLTAGE_CMD per millisecond. The three stalls:

* both processes stopped together (a VM stall): no emulated time passes, no trip;
* the emulator alone: the commands sent meanwhile are found queued, paced one plant period each,
  no trip, and emulated time keeps up with the controller;
* the controller alone: the emulator ran and saw no command: WATCHDOG at 50 ms, as on the robot.
"""

from __future__ import annotations

import numpy as np
import pytest

from cpmctl.config.emulator import load_emulator
from cpmctl.emulator.device import LOCKSTEP, REALTIME, EmulatedDevice
from cpmctl.emulator.faults import SEND
from cpmctl.emulator.host_clock import GAP_MIN, HostGapClock
from firmware_protocol import (
    CommandCode,
    CountingDecoder,
    DeviceCommand,
    EncoderA,
    VersionRequest,
    VoltageCommand,
    encode,
)

T0 = 100.0
MS = 0.001
U = (0.0, 8.0, 0.0, 0.0)  # shoulder moving, so every period changes the reading


@pytest.fixture(scope="module")
def nominal(repo):
    return load_emulator(str(repo / "config" / "emulator-nominal.yaml"))


class Rig:
    """A device on a fake host clock, with a 1 kHz controller that can be stopped."""

    def __init__(self, cfg, clock=REALTIME, detect=True):
        self.dev = EmulatedDevice(cfg, clock, detect_host_gaps=detect)
        self.t = T0
        self.seq = 0
        self.dev.update(self.t)
        self.dev.receive(encode(VersionRequest()), self.t)
        self.dev.receive(encode(DeviceCommand(CommandCode.ENABLE)), self.t)
        assert self.dev.firmware.enabled

    def command(self):
        self.seq = (self.seq + 1) & 0xFF
        return encode(VoltageCommand(self.seq, U))

    def run(self, ms: int, controller: bool = True):
        """Both running for ``ms`` milliseconds (the controller only if ``controller``)."""
        for _ in range(ms):
            self.t += MS
            if controller:
                self.dev.receive_batch([self.command()], self.t)
            self.dev.update(self.t)

    def resume_after(self, ms: int, queued: int):
        """The emulator comes back after ``ms`` milliseconds and finds ``queued`` commands."""
        self.t += ms * MS
        out = self.dev.receive_batch([self.command() for _ in range(queued)], self.t) if queued else []
        out += self.dev.update(self.t)
        return out


def _shoulder_readings(out):
    dec = CountingDecoder()
    msgs = [dec.decode(frame) for kind, frame in out if kind == SEND]
    return [m.shoulder_extension for m in msgs if isinstance(m, EncoderA)]


@pytest.mark.parametrize("clock", [REALTIME, LOCKSTEP])
def test_both_stalled_together_nothing_happens_in_emulated_time(nominal, clock):
    """A VM stall of 80 ms (watchdog 50 ms) stops both: the emulator finds nothing queued. Its
    firmware clock left the gap out: no trip, and the run goes on."""
    rig = Rig(nominal, clock)
    rig.run(100)
    cycles = rig.dev.cycle
    rig.resume_after(80, queued=0)
    fw = rig.dev.firmware
    assert fw.enabled and not fw.watchdog_tripped
    assert rig.dev.cycle - cycles <= 1  # the plant did not run the stall's 80 periods
    rig.run(100)
    assert fw.enabled and not fw.watchdog_tripped
    gaps = rig.dev.status(rig.t)["host_gaps"]
    assert gaps["count"] == 1 and gaps["longest_s"] == pytest.approx(0.079, abs=1e-9)


@pytest.mark.parametrize("clock", [REALTIME, LOCKSTEP])
def test_without_gap_detection_the_same_stall_trips_the_watchdog(nominal, clock):
    """The check above can fail: with the firmware on the raw host clock, the VM stall trips it
    (the behaviour this design removes)."""
    rig = Rig(nominal, clock, detect=False)
    rig.run(100)
    rig.resume_after(80, queued=0)
    assert rig.dev.firmware.watchdog_tripped


def test_emulator_alone_stalled_its_queue_is_paced_and_nothing_trips(nominal):
    """The emulator alone stops for 80 ms; the controller kept sending: 80 commands are queued.
    Each is answered one plant period after the one before (even steps of the moving shoulder),
    the watchdog is fed by each, and emulated time keeps up with the controller's."""
    rig = Rig(nominal)
    rig.run(100)
    cycles = rig.dev.cycle
    out = rig.resume_after(80, queued=80)
    fw = rig.dev.firmware
    assert fw.enabled and not fw.watchdog_tripped
    readings = _shoulder_readings(out)
    assert len(readings) == 80
    steps = np.diff(readings)
    assert np.all(steps > 0.0) and np.ptp(steps) < 0.5 * steps.mean()  # one period apart, no jump
    assert rig.dev.cycle - cycles == pytest.approx(80, abs=1)
    gaps = rig.dev.status(rig.t)["host_gaps"]
    assert gaps["count"] == 1 and gaps["credited_periods"] == 79
    assert abs(gaps["removed_s"]) < 1.5e-3  # the queue accounts for the gap: no time lost
    rig.run(100)
    assert fw.enabled and not fw.watchdog_tripped


def test_a_queue_longer_than_one_read_is_paced_across_batches(nominal):
    """300 commands queued after a 300 ms emulator stall, read in batches of 256 and 44 (the
    server's MAX_FRAMES_PER_PASS): both batches are paced, nothing trips."""
    rig = Rig(nominal)
    rig.run(10)
    cycles = rig.dev.cycle
    rig.t += 0.3
    out = rig.dev.receive_batch([rig.command() for _ in range(256)], rig.t)
    out += rig.dev.receive_batch([rig.command() for _ in range(44)], rig.t)
    out += rig.dev.update(rig.t)
    assert not rig.dev.firmware.watchdog_tripped
    steps = np.diff(_shoulder_readings(out))
    # 299 periods for 300 commands (the gap is the absence beyond the loop's 1 ms): one repeat
    assert len(steps) == 299 and np.count_nonzero(steps <= 0.0) <= 1
    assert rig.dev.cycle - cycles == pytest.approx(300, abs=1)


def test_controller_alone_stalled_trips_at_the_watchdog_timeout(nominal):
    """The controller stops (SIGSTOP of the daemon); the emulator keeps running, sees no command
    and trips 50 ms after the last one, to the millisecond it checks at: 0 V and FAULT."""
    rig = Rig(nominal)
    rig.run(100)
    fw = rig.dev.firmware
    t_feed = fw.last_feed
    for _ in range(60):
        rig.run(1, controller=False)
        if fw.watchdog_tripped:
            break
    assert fw.watchdog_tripped and not fw.enabled
    assert 0.05 < fw.trip_age <= 0.05 + MS + 1e-9
    assert fw.trip_time - t_feed == pytest.approx(fw.trip_age)
    np.testing.assert_array_equal(rig.dev.applied_voltage, 0.0)
    assert rig.dev.status(rig.t)["host_gaps"]["count"] == 0


def test_a_controller_stall_inside_an_emulator_stall_still_trips_once_the_emulator_runs(nominal):
    """Both stop for 30 ms, then the controller stays stopped: the emulator resumes, runs, and
    trips 50 ms of its own running time after the last command (not after 20 ms)."""
    rig = Rig(nominal)
    rig.run(100)
    fw = rig.dev.firmware
    rig.resume_after(30, queued=0)
    ran = 0
    while not fw.watchdog_tripped:
        rig.run(1, controller=False)
        ran += 1
        assert ran < 100
    assert 48 <= ran <= 51  # 50 ms minus the loop period counted at the gap


def test_gap_threshold_and_units():
    """Calls closer than GAP_MIN are not gaps; a gap is the absence beyond the loop's 1 ms."""
    clk = HostGapClock(0.001)
    clk.observe(1.0)
    assert clk.observe(1.0 + GAP_MIN * 0.99) == 0.0 and clk.count == 0
    gap = clk.observe(1.0 + GAP_MIN * 0.99 + 0.040)
    assert gap == pytest.approx(0.039) and clk.now(2.0) == pytest.approx(2.0 - 0.039)
    assert clk.credit(10) == 10 and clk.removed == pytest.approx(0.029)
    assert clk.credit(100) == 29 and clk.removed == pytest.approx(0.0, abs=1e-12)  # never more than the gap


def test_the_recent_gaps_keep_their_host_end_time_from_10_ms():
    """So a controller's fault can be matched with a time the emulator did not run (the soak):
    each gap of at least RECENT_MIN is kept as [host time at its end, length]; shorter ones are
    counted only."""
    from cpmctl.emulator.host_clock import RECENT_KEPT, RECENT_MIN

    clk = HostGapClock(0.001)
    clk.observe(100.0)
    clk.observe(100.0 + 0.001 + 0.008)  # an 8 ms gap: counted, not kept
    clk.observe(100.5)
    clk.observe(100.5 + 0.001 + 0.037)  # 37 ms, ending at 100.538
    st = clk.status()
    assert st["count"] == 3 and len(st["recent"]) == 2
    end, gap = st["recent"][-1]
    assert end == pytest.approx(100.538) and gap == pytest.approx(0.037) and gap >= RECENT_MIN
    t = 101.0
    for _ in range(RECENT_KEPT + 5):
        clk.observe(t)
        t += 0.001 + 0.02
        clk.observe(t)
    assert len(clk.status()["recent"]) == RECENT_KEPT  # bounded
