"""The controller's side of the firmware protocol over one Link: receive and dispatch frames,
send this cycle's commands, and the start-up handshake. Holds no control math.

Per cycle, :meth:`FirmwareSession.receive` takes every frame waiting on the link (non-blocking,
``Link.recv_ready``: one read(2) on a byte stream),
decodes it with the protocol's codec (bad frames are counted, never raised), joins ENCODER_A and
ENCODER_B into one :class:`~firmware_protocol.EncoderCycle` (newest sequence number wins), and
keeps the latest STATUS. :meth:`send_cycle` sends any pending DEVICE_CMDs first, then the
VOLTAGE_CMD (the only message that feeds the firmware's watchdog), and a HEARTBEAT at ~10 Hz.

Start-up (:meth:`handshake`, SPEC.md section 10): VERSION_REQUEST -> VERSION_ANSWER (a major
mismatch is refused), DISABLE (which also resets the firmware's sequence tracker, so a restarted
host's seq 0 is not taken for a stale one), WATCHDOG_CONFIG, then 0 V voltage commands at the
loop period until the first fresh encoder cycle arrives.
"""

from __future__ import annotations

import time

from cpmctl.errors import BusError, TransportError, TransportTimeout
from firmware_protocol import (
    PROTOCOL_VERSION,
    SEQ_MODULO,
    CommandCode,
    CountingDecoder,
    CycleAssembler,
    DeviceCommand,
    DeviceState,
    EncoderA,
    EncoderB,
    EncoderCycle,
    Fault,
    Heartbeat,
    Status,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    check_compatible,
    encode,
    next_seq,
)
from firmware_protocol.errors import VersionMismatchError
from firmware_protocol.messages import SPEC_BY_CLASS

_HB_MODULO = SPEC_BY_CLASS[Heartbeat].fields[0].signals[0].raw_max + 1  # HEARTBEAT.counter wraps here

MAX_FRAMES_PER_CYCLE = 64  # a flood of frames must not hold the loop
CAN_BUS_KINDS = frozenset({"error_frame", "error_passive", "bus_off", "tx_buffer_full"})


def fault_names(bits: int) -> list[str]:
    """Names of the firmware fault bits set in ``bits`` (unknown bits as hex)."""
    names = [f.name for f in Fault if f.value and bits & f.value and f.name]
    known = 0
    for f in Fault:
        known |= f.value
    if bits & ~known:
        names.append(f"0x{bits & ~known:x}")
    return names


class FirmwareSession:
    """The protocol state the controller keeps about the firmware."""

    def __init__(self, link, heartbeat_every: int = 100):
        self.link = link
        self.decoder = CountingDecoder()
        self.assembler = CycleAssembler()
        self.seq = 0  # seq of the next VOLTAGE_CMD
        self.last_sent_seq = -1
        self.sent_at = [None] * SEQ_MODULO  # when each seq was sent [s]: the firmware samples on it
        # The clock that stamps each VOLTAGE_CMD as it is written (the daemon: time.monotonic, the
        # domain of the loop's deadlines). None: the cycle's ``now`` (lock-step, where the deadline
        # is the send time). A cycle preempted before its write sends late; the firmware samples
        # the arm when the command arrives, so the deadline would understate the interval to the
        # previous sample and make a normal motion look like an implausible jump.
        self.send_clock = None
        self.heartbeat_every = max(1, heartbeat_every)
        self._hb_count = 0
        self._hb_counter = 0
        self._pending_cmds: list[CommandCode] = []
        self._frames: list = []  # this cycle's received frames (reused)
        # what the firmware told us
        self.status: Status | None = None
        self.state = DeviceState.DISABLED  # from the newest encoder cycle or STATUS
        self.state_since = 0.0  # when it last changed [s]
        self.state_source = ""  # which message told us
        self.fw_faults = 0
        self.version: VersionAnswer | None = None
        # errors seen this cycle (the controller turns them into faults)
        self.bus_error: str | None = None
        self.link_error: str | None = None

    # --- receive ------------------------------------------------------------------------------
    def receive(self, now: float) -> EncoderCycle | None:
        """Drain the link; return the newest complete encoder cycle that arrived, if any."""
        self.bus_error = None
        self.link_error = None
        fresh = None
        frames = self._frames
        frames.clear()
        try:
            self.link.recv_ready(frames, MAX_FRAMES_PER_CYCLE)
        except BusError as err:  # the frames that came before it are still taken below
            kind = getattr(err, "kind", "")
            if kind in CAN_BUS_KINDS:
                self.bus_error = str(err)
            else:
                self.link_error = str(err)
        except (TransportError, OSError) as err:
            self.link_error = str(err)
        for frame in frames:
            msg = self.decoder.decode(frame)
            if msg is None:
                continue
            t = type(msg)
            if t is EncoderA or t is EncoderB:
                cyc = self.assembler.feed(msg)
                if cyc is not None:
                    fresh = cyc
                    if cyc.state != self.state:
                        self.state, self.state_since, self.state_source = cyc.state, now, "encoder frames"
            elif t is Status:
                self.status = msg
                self.fw_faults = int(msg.faults)
                if msg.state != self.state:
                    self.state, self.state_since, self.state_source = msg.state, now, "STATUS"
            elif t is VersionAnswer:
                self.version = msg
        return fresh

    # --- send ---------------------------------------------------------------------------------
    def command(self, code: CommandCode) -> None:
        """Queue a DEVICE_CMD for this cycle's transmission (before the voltage command)."""
        self._pending_cmds.append(code)

    def clear_faults(self) -> None:
        """Queue CLEAR_FAULT and start a fresh encoder-cycle assembly (after a reset). The fault
        bits stay what the firmware last said until its answering STATUS (SPEC 6) says otherwise."""
        self.assembler.reset()
        self.command(CommandCode.CLEAR_FAULT)

    def send_cycle(self, u, now: float | None = None) -> None:
        """Send pending DEVICE_CMDs, then VOLTAGE_CMD(seq, u) [V], and a heartbeat when due.
        ``now`` [s] is remembered as the sample time of the reply to this seq."""
        link = self.link
        try:
            if self._pending_cmds:
                for code in self._pending_cmds:
                    link.send(encode(DeviceCommand(code)))
                self._pending_cmds.clear()
            sent = now if self.send_clock is None else self.send_clock()
            link.send(encode(VoltageCommand(self.seq, (float(u[0]), float(u[1]), float(u[2]), float(u[3])))))
            self.sent_at[self.seq] = sent
            self.last_sent_seq = self.seq
            self.seq = next_seq(self.seq)
            self._hb_count += 1
            if self._hb_count >= self.heartbeat_every:
                self._hb_count = 0
                self._hb_counter = (self._hb_counter + 1) % _HB_MODULO
                link.send(encode(Heartbeat(self._hb_counter)))
        except BusError as err:
            if getattr(err, "kind", "") in CAN_BUS_KINDS:
                self.bus_error = str(err)
            else:
                self.link_error = str(err)
        except (TransportError, OSError) as err:
            self.link_error = str(err)

    def send_now(self, msg) -> None:
        """Send one message outside the cycle (start-up, shutdown)."""
        self.link.send(encode(msg))

    # --- start-up -----------------------------------------------------------------------------
    def handshake(self, timeout: float, watchdog_timeout: float, period: float,
                  clock=time.monotonic, sleep=time.sleep) -> EncoderCycle:
        """Version check, watchdog configuration, first fresh encoder cycle. Raises TransportError
        (TransportTimeout when the firmware does not answer) or VersionMismatchError."""
        t_end = clock() + timeout
        self.send_now(VersionRequest(*PROTOCOL_VERSION))
        next_try = clock() + 0.2
        while self.version is None:
            self.receive(clock())
            if self.version is not None:
                break
            if clock() > t_end:
                raise TransportTimeout(f"{self.link.name}: no VERSION_ANSWER from the firmware within {timeout:g} s "
                                       "(is the device connected and powered?)")
            if clock() > next_try:
                self.send_now(VersionRequest(*PROTOCOL_VERSION))
                next_try = clock() + 0.2
            sleep(min(0.002, period))
        v = self.version
        try:
            check_compatible(v.protocol_major, v.protocol_minor)
        except VersionMismatchError as err:
            raise TransportError(f"{self.link.name}: {err}") from None
        self.send_now(DeviceCommand(CommandCode.DISABLE))  # SPEC 10.2: also resets the fw's seq tracker
        self.send_now(WatchdogConfig(watchdog_timeout))
        while True:  # 0 V voltage commands at the loop period until the encoders answer
            self.send_cycle((0.0, 0.0, 0.0, 0.0), clock())
            sleep(period)
            fresh = self.receive(clock())
            if fresh is not None:
                return fresh
            if self.link_error:
                raise TransportError(self.link_error)
            if clock() > t_end:
                raise TransportTimeout(f"{self.link.name}: firmware answered the version request but sent no "
                                       f"encoder frames within {timeout:g} s")

    # --- for status -------------------------------------------------------------------------------
    def describe(self) -> dict:
        st = self.status
        return {
            "state": DeviceState(self.state).name,
            "faults": fault_names(self.fw_faults),
            "version": None if self.version is None else
            f"{self.version.protocol_major}.{self.version.protocol_minor} (build {self.version.firmware_build})",
            "cmd_result": None if st is None else st.cmd_result.name,
            "stale_cmd_count": None if st is None else st.stale_cmd_count,
            "rx_error_count": None if st is None else st.rx_error_count,
            "decoder": dict(self.decoder.counters),
            "assembler": dict(self.assembler.counters),
        }
