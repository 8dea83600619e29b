"""The firmware's twin: the device behaviour of ``firmware_protocol/SPEC.md``. Pure logic, no I/O.

Time is passed in: ``handle(frame, now, plant_time)`` and ``tick(now, plant_time)``, where ``now``
is the firmware clock [s] (the host's monotonic clock minus the emulator process's own stalls,
:mod:`cpmctl.emulator.host_clock`; "wall clock" below means this clock) and ``plant_time`` the
emulated time [s]. Frames are decoded and
replies encoded by the protocol's own codec (the caller encodes the messages returned here).

State machine (DeviceState)::

    DISABLED --ENABLE (version checked)--> ENABLED --DISABLE--> DISABLED
    any --fault (WATCHDOG, ENCODER, BUS, ESTOP)--> FAULT --CLEAR_FAULT (causes gone)--> DISABLED

* ENABLE is refused in FAULT (REFUSED_FAULT_LATCHED) and before a VERSION_REQUEST with our major
  version (REFUSED_VERSION). WATCHDOG_CONFIG is refused while ENABLED (REFUSED_STATE) and outside
  its range (REFUSED_RANGE). CLEAR_FAULT is refused while a cause persists (an encoder fault or a
  bus-off still active: REFUSED_CAUSE_PERSISTS); the persisting bits stay, the others clear.
  ENABLE and DISABLE reset the sequence tracker (SPEC.md section 4).
* The watchdog is fed ONLY by accepted VOLTAGE_CMDs (newer sequence number). While ENABLED, if
  none arrived within the timeout, on the wall clock OR (lock-step) in plant time, the firmware
  applies 0 V, latches WATCHDOG and goes to FAULT. The wall clock catches a dead controller in
  every clock mode; plant time makes lost commands trip it deterministically in lock-step. (In
  real time, plant time is only the wall clock rounded to periods, so the wall clock alone rules.)
* Every accepted VOLTAGE_CMD is answered by ENCODER_A + ENCODER_B with its sequence number;
  stale or duplicate ones are dropped and counted (STATUS.stale_cmd_count). STATUS goes out
  after every command, on every state change, on STATUS_REQUEST and every ``status_period``.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_protocol import (
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
    CommandCode,
    CommandResult,
    DeviceCommand,
    DeviceState,
    EncoderA,
    EncoderB,
    Fault,
    FieldValueError,
    Frame,
    Heartbeat,
    Message,
    MsgId,
    ProtocolError,
    SequenceTracker,
    Status,
    StatusRequest,
    UnknownMessageError,
    VersionAnswer,
    VersionRequest,
    VoltageCommand,
    WatchdogConfig,
    decode,
    encoder_messages,
)

_COMMAND_IDS = (MsgId.DEVICE_CMD, MsgId.WATCHDOG_CONFIG)
# faults whose cause can persist; CLEAR_FAULT is refused while one is active
PERSISTENT = Fault.ENCODER | Fault.BUS


@dataclass(frozen=True)
class FirmwareTiming:
    watchdog_timeout: float = 0.05  # s, power-up value (WATCHDOG_CONFIG changes it)
    status_period: float = 0.1  # s, periodic STATUS
    firmware_build: int = 1
    plant_clock_watchdog: bool = True  # also trip on plant time (lock-step); real time: wall only


class FirmwareTwin:
    """The device state machine, watchdog, counters and message replies."""

    def __init__(self, timing: FirmwareTiming = FirmwareTiming()):
        self.timing = timing
        self.state = DeviceState.DISABLED
        self.faults = Fault.NONE
        self.fault_reasons: dict[str, str] = {}  # fault name -> why it latched
        self.active_causes = Fault.NONE  # causes present now (set by the device)
        self.version_ok = False
        self.watchdog_timeout = timing.watchdog_timeout
        self.tracker = SequenceTracker()
        self.last_voltage_seq = 0
        self.cmd_result = CommandResult.OK
        self.cmd_counter = 0
        self.heartbeat_counter = 0
        self.counters = {"voltage_accepted": 0, "voltage_stale": 0, "rx_errors": 0, "commands": 0,
                         "heartbeats": 0, "status_sent": 0, "watchdog_trips": 0}
        self._feed_wall: float | None = None
        self._feed_plant: float | None = None
        self.trip_time: float | None = None  # wall time of the last watchdog trip
        self.trip_age: float | None = None  # wall time from the last feed to that trip
        self.trip_previous_check: float | None = None  # wall time of the check before that trip
        self._last_check: float | None = None  # wall time of the last watchdog check (tick)
        self._next_status: float | None = None

    # --- queries -------------------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        return self.state == DeviceState.ENABLED

    @property
    def watchdog_tripped(self) -> bool:
        return bool(self.faults & Fault.WATCHDOG)

    @property
    def last_feed(self) -> float | None:
        """Wall time of the last watchdog feed (an accepted VOLTAGE_CMD or ENABLE)."""
        return self._feed_wall

    def power_off(self) -> None:
        """Power down: amplifiers off. (A real firmware loses its state; the twin keeps it to report.)"""
        if self.state == DeviceState.ENABLED:
            self.state = DeviceState.DISABLED

    def watchdog_age(self, now: float) -> float | None:
        """Wall time since the watchdog was last fed [s], None if never."""
        return None if self._feed_wall is None else now - self._feed_wall

    def status(self) -> Status:
        return Status(
            state=self.state,
            faults=self.faults,
            version_ok=self.version_ok,
            last_voltage_seq=self.last_voltage_seq,
            cmd_result=self.cmd_result,
            cmd_counter=self.cmd_counter & 0xF,
            stale_cmd_count=self.counters["voltage_stale"] & 0xFF,
            rx_error_count=self.counters["rx_errors"] & 0xFF,
            heartbeat_counter=self.heartbeat_counter,
        )

    def encoder_reply(self, seq: int, position, encoder_fault, voltage_limited) -> tuple[EncoderA, EncoderB]:
        """The two encoder messages answering VOLTAGE_CMD ``seq``."""
        return encoder_messages(seq, self.state, position, encoder_fault, voltage_limited)

    # --- inputs --------------------------------------------------------------------------------
    def handle(self, frame: Frame, now: float, plant_time: float) -> tuple[list[Message], VoltageCommand | None]:
        """Process one received frame. Returns (messages to send now, the accepted voltage command
        or None). The caller applies the voltage only while :attr:`enabled`."""
        try:
            msg = decode(frame)
        except ProtocolError as err:
            return self._bad_frame(frame, err, now), None
        t = type(msg)
        if t is VoltageCommand:
            if not self.tracker.accept(msg.seq):
                self.counters["voltage_stale"] += 1
                return [], None
            self.counters["voltage_accepted"] += 1
            self.last_voltage_seq = msg.seq
            self._feed_wall = now
            self._feed_plant = plant_time
            return [], msg
        if t is DeviceCommand:
            self._command(msg.command, now, plant_time)
            return self._after_command(now), None
        if t is WatchdogConfig:
            if self.state == DeviceState.ENABLED:
                self.cmd_result = CommandResult.REFUSED_STATE
            else:
                self.watchdog_timeout = float(msg.timeout)
                self.cmd_result = CommandResult.OK
            return self._after_command(now), None
        if t is StatusRequest:
            return [self._status_out(now)], None
        if t is Heartbeat:
            self.heartbeat_counter = msg.counter
            self.counters["heartbeats"] += 1
            return [], None
        if t is VersionRequest:
            self.version_ok = msg.protocol_major == PROTOCOL_MAJOR
            return [VersionAnswer(PROTOCOL_MAJOR, PROTOCOL_MINOR, self.timing.firmware_build)], None
        # a frame only the firmware sends (another node's STATUS, ENCODER, VERSION)
        self.counters["rx_errors"] += 1
        return [], None

    def tick(self, now: float, plant_time: float) -> list[Message]:
        """Watchdog and periodic STATUS. Call at least once per control period."""
        out: list[Message] = []
        previous_check, self._last_check = self._last_check, now
        if self.state == DeviceState.ENABLED and self._watchdog_expired(now, plant_time):
            self.counters["watchdog_trips"] += 1
            self.trip_time = now
            self.trip_age = None if self._feed_wall is None else now - self._feed_wall
            self.trip_previous_check = previous_check
            out.extend(self.latch(Fault.WATCHDOG, "no voltage command within "
                                  f"{self.watchdog_timeout * 1e3:g} ms while enabled", now))
        due = self._next_status
        if due is None or now >= due - 1e-9:
            # a fixed 10 Hz grid (absolute deadlines do not drift); skip ahead after a stall
            period = self.timing.status_period
            self._next_status = now + period if due is None or now > due + period else due + period
            if not out:
                out.append(self._status(counted=True))
        return out

    def latch(self, fault: Fault, reason: str, now: float) -> list[Message]:
        """Latch ``fault``: 0 V, FAULT state, and a STATUS reporting it."""
        self.faults |= fault
        for f in Fault:
            if f.value and f & fault and f.name:
                self.fault_reasons[f.name] = reason
        self.state = DeviceState.FAULT
        return [self._status_out(now)]

    # --- internals -----------------------------------------------------------------------------
    def _watchdog_expired(self, now: float, plant_time: float) -> bool:
        limit = self.watchdog_timeout
        if self._feed_wall is None or self._feed_plant is None:
            return True  # cannot happen: ENABLE feeds it
        if now - self._feed_wall > limit:
            return True
        # a tiny tolerance so that plant time, a sum of periods, does not trip one period early
        return self.timing.plant_clock_watchdog and plant_time - self._feed_plant > limit + 1e-9

    def _command(self, code: CommandCode, now: float, plant_time: float) -> None:
        if code == CommandCode.ENABLE:
            if self.state == DeviceState.FAULT:
                self.cmd_result = CommandResult.REFUSED_FAULT_LATCHED
            elif not self.version_ok:
                self.cmd_result = CommandResult.REFUSED_VERSION
            else:
                if self.state != DeviceState.ENABLED:
                    self.state = DeviceState.ENABLED
                    self.tracker.reset()
                    self._feed_wall = now  # the timeout runs from ENABLE
                    self._feed_plant = plant_time
                self.cmd_result = CommandResult.OK
        elif code == CommandCode.DISABLE:
            if self.state == DeviceState.ENABLED:
                self.state = DeviceState.DISABLED
            self.tracker.reset()
            self.cmd_result = CommandResult.OK
        elif code == CommandCode.CLEAR_FAULT:
            if self.state == DeviceState.FAULT:
                persisting = self.faults & self.active_causes & PERSISTENT
                self.faults = persisting
                for f in Fault:
                    if f.value and f.name and not f & persisting:
                        self.fault_reasons.pop(f.name, None)
                if persisting:
                    self.cmd_result = CommandResult.REFUSED_CAUSE_PERSISTS
                else:
                    self.state = DeviceState.DISABLED
                    self.cmd_result = CommandResult.OK
            else:
                self.cmd_result = CommandResult.OK
        elif code == CommandCode.ESTOP:
            self.latch(Fault.ESTOP, "ESTOP command", now)
            self.cmd_result = CommandResult.OK

    def _after_command(self, now: float) -> list[Message]:
        self.cmd_counter = (self.cmd_counter + 1) & 0xF
        self.counters["commands"] += 1
        return [self._status_out(now)]

    def _bad_frame(self, frame: Frame, err: ProtocolError, now: float) -> list[Message]:
        self.counters["rx_errors"] += 1
        if isinstance(err, UnknownMessageError) or frame.can_id not in _COMMAND_IDS:
            return []
        # a command we could not decode: say so in STATUS
        if frame.can_id == MsgId.WATCHDOG_CONFIG and isinstance(err, FieldValueError):
            self.cmd_result = CommandResult.REFUSED_RANGE
        else:
            self.cmd_result = CommandResult.REFUSED_UNKNOWN
        return self._after_command(now)

    def _status_out(self, now: float) -> Status:
        """A STATUS sent on an event (command, state change, request)."""
        return self._status(counted=True)

    def _status(self, counted: bool) -> Status:
        if counted:
            self.counters["status_sent"] += 1
        return self.status()

