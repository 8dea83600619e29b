"""Schema of the daemon's sections of ``config/controller.yaml``: loop, estimator, safety, hold,
jog, stop, transport, socket, state directory, telemetry and flight recorder.

Every value is SI (m, rad, s, V, Hz). The top-level :class:`~cpmctl.config.controller.ControllerConfig`
(law engineer) carries these sections next to ``model:``, ``paths:`` and ``controllers:``; every
section has defaults, so a controller.yaml without them gives a working development daemon.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from cpmctl.config.cpus import cpu_spec_error
from cpmctl.config.schema import between, each, ge, gt, param
from cpmctl.ipc_guard import Limits

Err = Callable[[str, str], None]


def _socket_path(v: str) -> str | None:
    if not v.startswith("/") and not v.startswith("./"):
        return f"must be a filesystem path (absolute, or starting with ./), got {v!r}"
    if len(v.encode()) > 107:
        return f"is {len(v.encode())} bytes long; a Unix socket path must be at most 107 bytes"
    return None


def nonempty(v: str) -> str | None:
    return None if v.strip() else "must not be empty"


@dataclass(frozen=True)
class RealtimeConfig:
    """How the process's real-time thread is scheduled (docs/realtime.md): SCHED_FIFO or a nice
    level, CPU affinity, mlockall. The daemon's loop.realtime and the emulator's host.realtime."""

    sched_fifo: bool = param(default=False, doc="run the loop thread SCHED_FIFO")
    priority: int = param(default=80, rule=between(1, 99), doc="SCHED_FIFO priority")
    nice: int = param(default=0, rule=between(-20, 19),
                      doc="the loop thread's nice level under normal scheduling (ignored with sched_fifo)")
    cpus: str = param(default="", rule=cpu_spec_error,
                      doc="CPU affinity: '1', '2,3', '0-3', 'first', 'last' (of the CPUs this process may use); "
                          "'' = unchanged")
    mlockall: bool = param(default=False, doc="lock all current and future pages in RAM")


@dataclass(frozen=True)
class LoopConfig:
    """The fixed-rate loop: absolute deadlines on the monotonic clock, sleep then spin."""

    rate_hz: float = param(unit="Hz", default=1000.0, rule=between(10.0, 10000.0))
    spin_us: float = param(
        unit="us", default=200.0, rule=between(0.0, 5000.0),
        doc="sleep until this long before the deadline, then spin (busy-wait) to it; the default "
            "suits a PREEMPT_RT or shared machine, config/controller.yaml ships 950 (a busy-wait) for VMs",
    )
    idle_spin_us: float = param(
        unit="us", default=0.0, rule=between(0.0, 5000.0),
        doc="the spin while no mode drives the motors (DISABLED, FAULT at 0 V); at most spin_us",
    )
    quiet_us: float = param(
        unit="us", default=300.0, rule=between(0.0, 900.0),
        doc="the control socket's thread starts no new work in the last quiet_us before each deadline, "
            "so the cycle does not wait for the GIL; the rest of each period after the cycle is its own",
    )
    gil_free_spin: bool = param(
        default=True, doc="busy-wait in compiled code without the GIL (cpmctl/runtime/spin.py); false: spin in Python",
    )
    max_consecutive_misses: int = param(
        default=100, rule=ge(1),
        doc="FAULT (LOOP_OVERRUN) after this many consecutive cycles that missed their deadline, each counted "
            "once however many periods it skipped",
    )
    realtime: RealtimeConfig = param(default=RealtimeConfig())

    @property
    def period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz

    def _check(self, err: Err) -> None:
        if self.spin_us * 1e-6 >= self.period:
            err("spin_us", f"must be shorter than the period ({self.period * 1e6:g} us), got {self.spin_us:g}")
        if self.quiet_us * 1e-6 >= self.period:
            err("quiet_us", f"must be shorter than the period ({self.period * 1e6:g} us), got {self.quiet_us:g}")
        if self.idle_spin_us > self.spin_us:
            err("idle_spin_us", f"must be at most spin_us ({self.spin_us:g} us), got {self.idle_spin_us:g}")


@dataclass(frozen=True)
class EstimatorConfig:
    """Encoders -> q (l_i^-1 of (14)) and q' (first-order low-pass of the finite difference)."""

    velocity_cutoff_hz: float = param(
        unit="Hz", default=50.0, rule=gt(0.0),
        doc="cutoff of the first-order low-pass on the finite-difference velocity",
    )
    stroke_tolerance: float = param(
        unit="m", default=0.001, rule=ge(0.0),
        doc="an extension further than this outside the stroke is an implausible reading",
    )
    max_extension_rate: float = param(
        unit="m/s", default=0.25, rule=gt(0.0), doc="|d d_i / dt| above this is an implausible reading"
    )
    max_waist_rate: float = param(
        unit="rad/s", default=12.0, rule=gt(0.0),
        doc="|q1'| (joint, after the worm gear) above this is implausible; the waist's top speed at 24 V is 4.8",
    )


@dataclass(frozen=True)
class SafetyConfig:
    """The supervisor's limits; each violation latches FAULT with a code and a reason."""

    stale_timeout: float = param(
        unit="s", default=0.02, rule=gt(0.0),
        doc="encoder data older than this (the loop's own lateness not counted) is ENCODER_STALE while a mode "
            "drives the motors at full speed, and not-ready while disabled; below transport.watchdog_timeout",
    )
    stale_timeout_max: float = param(
        unit="s", default=0.0, rule=ge(0.0),
        doc="while the motors are driven at a fraction f of their top speed (the larger of |u| / voltage_limit "
            "and |q'| / top speed, over the joints), the bound is stale_timeout / f, up to this: the blind "
            "travel stays what stale_timeout at top speed allows; 0: stale_timeout at every speed",
    )
    joint_limit_tolerance: float = param(
        unit="rad", default=0.0, rule=ge(0.0), doc="soft joint limits = cpm.yaml joint_limits widened by this"
    )
    stroke_margin: float = param(
        unit="m", default=0.002, rule=ge(0.0), doc="soft stroke limits = actuator stroke shrunk by this"
    )
    deviation_limit: float = param(
        unit="m", default=0.010, rule=gt(0.0), doc="path-deviation (following-error) bound at standstill"
    )
    deviation_per_speed: float = param(
        unit="s", default=0.05, rule=ge(0.0), doc="the bound grows by this times the path speed |eta_2^2|"
    )
    deviation_arm_fraction: float = param(
        default=0.5, rule=between(0.01, 1.0),
        doc="the check arms once the error first falls below this fraction of the bound (overshoot margin)",
    )
    approach_timeout: float = param(
        unit="s", default=20.0, rule=ge(0.0),
        doc="FAULT if the path-deviation check has not armed (error below the bound) by then; 0 = never",
    )
    singularity_margin_floor: float = param(
        default=2e-3, rule=ge(0.0),
        doc="FAULT (controlled stop) when rcond_1(beta) (TFL) or rcond_1(J) (PID) falls below this; keep it "
        "above controllers.singularity.margin_floor so the supervisor acts before the law zeroes u",
    )
    following_error_min: float = param(
        unit="rad", default=0.02, rule=gt(0.0),
        doc="joint following error bound at standstill (LinuxCNC min_ferror): HOLD, JOG, TRAJECTORY",
    )
    following_error_per_speed: float = param(
        unit="s", default=0.1, rule=ge(0.0), doc="the bound grows by this times |q'_ref| (LinuxCNC ferror)"
    )
    stall_voltage: float = param(
        unit="V", default=6.0, rule=gt(0.0),
        doc="a command this far beyond the gravity-hold voltage asks for motion (stall check)",
    )
    stall_speed: float = param(
        unit="rad/s", default=0.02, rule=gt(0.0), doc="|q'| below this is no measured motion (stall check)"
    )
    stall_time: float = param(
        unit="s", default=0.15, rule=gt(0.0), doc="STALL after a large command with no motion for this long"
    )
    enable_timeout: float = param(
        unit="s", default=0.5, rule=gt(0.0), doc="the firmware must report ENABLED this soon after ENABLE"
    )
    controlled_stop_time: float = param(
        unit="s", default=0.3, rule=ge(0.0),
        doc="category-1 faults hold the pose this long before 0 V and DISABLE; at most 10 time constants "
            "1 / hold.natural_frequency of the servo that stops the arm",
    )
    max_path_speed: float = param(unit="m/s", default=0.2, rule=gt(0.0), doc="largest |speed| a start may ask")
    max_bus_errors: int = param(default=1, rule=ge(1), doc="FAULT after this many CAN bus errors")


@dataclass(frozen=True)
class HoldConfig:
    """Joint-space servo of HOLD and JOG: u = A^-1 (M (kp e + kd e' + ki int e) + C~ q' + G)."""

    natural_frequency: tuple[float, ...] = param(
        unit="rad/s", shape=(4,), default=(20.0, 20.0, 20.0, 20.0), rule=each(gt(0.0))
    )
    damping_ratio: float = param(default=1.0, rule=gt(0.0))
    integral_rate: float = param(
        unit="1/s", default=4.0, rule=ge(0.0), doc="ki = omega^2 * integral_rate (0 = PD only)"
    )
    integral_limit: float = param(
        unit="rad", default=0.02, rule=ge(0.0), doc="|integral_rate * int e dt| <= this"
    )


@dataclass(frozen=True)
class JogConfig:
    """Velocity-bounded, lease-based jog (a lapsed lease ends in HOLD)."""

    max_joint_velocity: tuple[float, ...] = param(
        unit="rad/s", shape=(4,), default=(0.3, 0.3, 0.3, 0.5), rule=each(gt(0.0))
    )
    max_cartesian_velocity: float = param(unit="m/s", default=0.05, rule=gt(0.0))
    lease: float = param(
        unit="s", default=0.2, rule=between(0.01, 0.2), doc="a jog lapses to HOLD unless renewed within this"
    )
    max_lead: float = param(
        unit="rad", default=0.05, rule=gt(0.0), doc="the jog reference never runs further than this ahead of q"
    )


@dataclass(frozen=True)
class StopConfig:
    """Controlled stop (STOPPING): ramp the path speed reference to 0, then HOLD."""

    deceleration: float = param(unit="m/s^2", default=0.25, rule=gt(0.0))
    settle_speed: float = param(
        unit="m/s", default=0.003, rule=gt(0.0), doc="HOLD once the ramp is at 0 and |eta_2^2| is below this"
    )
    timeout: float = param(unit="s", default=3.0, rule=gt(0.0), doc="HOLD anyway this long after the ramp ends")


@dataclass(frozen=True)
class ApproachConfig:
    """The approach governor: a start far from the path first moves the arm in joint space to the
    nearest path point (bounded speeds), then hands over to path following (docs/approach.md)."""

    capture_distance: float = param(
        unit="m", default=0.005, rule=gt(0.0),
        doc="a start with the wrist closer than this to the path follows it at once (no approach)",
    )
    max_wrist_speed: float = param(
        unit="m/s", default=0.15, rule=between(0.001, 1.0), doc="bound on the wrist point's speed during the approach"
    )
    max_joint_velocity: tuple[float, ...] = param(
        unit="rad/s", shape=(4,), default=(0.5, 0.5, 0.5, 0.5), rule=each(between(0.01, 1.0)),
        doc="per joint, well under the estimator's plausibility bounds",
    )
    max_joint_acceleration: tuple[float, ...] = param(
        unit="rad/s^2", shape=(4,), default=(1.0, 1.0, 1.0, 1.0), rule=each(between(0.01, 20.0))
    )
    handover_distance: float = param(
        unit="m", default=0.002, rule=gt(0.0),
        doc="hand over to path following once the move is done and the wrist is this close to the path",
    )
    settle_timeout: float = param(
        unit="s", default=1.0, rule=gt(0.0),
        doc="this long after the move's reference ended, hand over if within capture_distance, else APPROACH_TIMEOUT",
    )

    def _check(self, err: Err) -> None:
        if not self.handover_distance < self.capture_distance:
            err("handover_distance", f"must be below capture_distance ({self.capture_distance:g} m), or a hand-over "
                f"would leave the law a start it does not capture; got {self.handover_distance:g}")


@dataclass(frozen=True)
class TransportConfig:
    """The link to the firmware: serial (COBS frames) or CAN (any python-can interface)."""

    kind: str = param(default="serial", choices=("serial", "can"))
    port: str = param(default="/dev/ttyUSB0", rule=nonempty, doc="serial device or pyserial URL")
    baudrate: int = param(default=2_000_000, rule=gt(0))
    can_interface: str = param(default="socketcan", rule=nonempty, doc="python-can interface name")
    can_channel: str = param(default="can0", rule=nonempty)
    can_bitrate: int = param(default=1_000_000, rule=gt(0))
    handshake_timeout: float = param(unit="s", default=2.0, rule=gt(0.0), doc="version answer / first frame")
    watchdog_timeout: float = param(
        unit="s", default=0.05, rule=between(0.002, 1.0), doc="firmware watchdog, set at start-up"
    )


@dataclass(frozen=True)
class SocketConfig:
    """The control socket (a Unix domain socket, mode 0660; no network port) and its bounds.

    The bounds keep the operator's path to ``stop`` / ``estop`` open against any client; the value
    of each and why: docs/control-socket.md. Defaults are those of :class:`cpmctl.ipc_guard.Limits`.
    """

    path: str = param(default="/run/cpmctl/control.sock", rule=_socket_path)
    max_clients: int = param(
        default=Limits.max_clients, rule=between(2, 512),
        doc="open connections; a new one sheds the oldest idle one (<= 512: well inside the default "
            "descriptor limit of 1024)",
    )
    max_line: int = param(unit="B", default=Limits.max_line, rule=between(256, 65536),
                          doc="bytes in one request line (a real request is < 200)")
    max_brackets: int = param(default=Limits.max_brackets, rule=between(1, 64),
                              doc="'[' + '{' outside strings in one line: the nesting bound")
    max_digits: int = param(default=Limits.max_digits, rule=between(17, 100),
                            doc="longest digit run in a line (17 = every double's significant digits)")
    max_output: int = param(unit="B", default=Limits.max_output, rule=between(16384, 4 * 1024 * 1024),
                            doc="replies queued for a client that does not read; beyond this it is dropped")
    client_rate: float = param(unit="1/s", default=Limits.client_rate, rule=between(1.0, 10000.0),
                               doc="requests per second per connection (a faster client is read later)")
    client_burst: float = param(default=Limits.client_burst, rule=between(1.0, 10000.0))
    cpu_share: float = param(
        default=Limits.cpu_share, rule=between(0.005, 0.5),
        doc="fraction of one core the socket thread may use (its GIL share next to the loop); in debt it "
            "answers only exact stop / estop lines",
    )
    cpu_burst: float = param(unit="s", default=Limits.cpu_burst, rule=between(0.001, 1.0),
                             doc="CPU seconds it may spend ahead of cpu_share")
    reply_timeout: float = param(
        unit="s", default=0.5, rule=between(0.01, 5.0),
        doc="a command the loop has not taken by then is not carried out, and the reply says so",
    )
    heartbeat_timeout: float = param(
        unit="s", default=1.0, rule=between(0.2, 30.0),
        doc="the socket thread must turn this often; else WATCHDOG=1 stops and the daemon makes a "
            "controlled stop and exits 1",
    )

    def limits(self) -> Limits:
        return Limits(**{k: getattr(self, k) for k in Limits.__dataclass_fields__})

    def _check(self, err: Err) -> None:
        # the thread waits up to reply_timeout (+ 0.1 s for a command the loop took) in one turn
        if self.heartbeat_timeout < self.reply_timeout + 0.2:
            err("heartbeat_timeout", f"must be at least reply_timeout + 0.2 s ({self.reply_timeout + 0.2:g} s): a "
                "command waiting for the loop holds the socket thread that long; got "
                f"{self.heartbeat_timeout:g}")


@dataclass(frozen=True)
class TelemetryConfig:
    """Per-cycle records written off the hot path (bounded queue, drop counter)."""

    enabled: bool = param(default=False)
    directory: str = param(default="", doc="'' = <state_dir>/telemetry")
    formats: str = param(default="csv", rule=nonempty, doc="comma-separated: csv, mcap")
    decimation: int = param(default=1, rule=ge(1), doc="write every n-th cycle")
    queue_size: int = param(default=4096, rule=ge(16))
    max_file_bytes: int = param(
        unit="B", default=1 << 30, rule=between(1 << 20, 1 << 36),
        doc="a telemetry file is rotated at this size (one older file kept): at most ~2x this per format "
            "(CSV at 1 kHz, decimation 1: ~1.4 GB an hour)",
    )


@dataclass(frozen=True)
class RecorderConfig:
    """Flight recorder: a ring of the last seconds of cycles, dumped to the state directory on a fault."""

    enabled: bool = param(default=True)
    seconds: float = param(unit="s", default=5.0, rule=between(0.1, 120.0))


@dataclass(frozen=True)
class RuntimeSections:
    """The daemon's sections, as one object (also usable without the law's sections, in tests)."""

    loop: LoopConfig = param(default=LoopConfig())
    estimator: EstimatorConfig = param(default=EstimatorConfig())
    safety: SafetyConfig = param(default=SafetyConfig())
    hold: HoldConfig = param(default=HoldConfig())
    jog: JogConfig = param(default=JogConfig())
    stop: StopConfig = param(default=StopConfig())
    approach: ApproachConfig = param(default=ApproachConfig())
    transport: TransportConfig = param(default=TransportConfig())
    socket: SocketConfig = param(default=SocketConfig())
    state_dir: str = param(default="/var/lib/cpmctl", rule=nonempty, doc="flight-recorder dumps and telemetry")
    telemetry: TelemetryConfig = param(default=TelemetryConfig())
    recorder: RecorderConfig = param(default=RecorderConfig())


    def _check(self, err: Err) -> None:
        """Bounds across sections (docs/fault-policy.md)."""
        period = self.loop.period
        wd = self.transport.watchdog_timeout
        st = self.safety.stale_timeout
        if not st < wd:
            err("safety.stale_timeout", f"must be below transport.watchdog_timeout ({wd:g} s): a dead encoder "
                f"link must stop the arm no later than the firmware stops a dead host, got {st:g}")
        sm = self.safety.stale_timeout_max
        if sm and not st <= sm < wd:
            err("safety.stale_timeout_max", f"must be 0 (off) or in [safety.stale_timeout, transport.watchdog_timeout) "
                f"= [{st:g}, {wd:g}) s: the stretched bound still stops a blind arm before the firmware would stop "
                f"a dead host, got {sm:g}")
        if st < 2.0 * period:
            err("safety.stale_timeout", f"must be at least two loop periods ({2.0 * period:g} s): the answer to a "
                f"command arrives in the next cycle, got {st:g}")
        tau = 1.0 / min(self.hold.natural_frequency)
        if self.safety.controlled_stop_time > 10.0 * tau:
            err("safety.controlled_stop_time",
                f"must be <= {10.0 * tau:g} s, 10 time constants of the hold servo (1 / min(hold.natural_frequency)"
                f" = {tau:g} s): the arm is stopped long before, and the actuators self-lock at 0 V; got "
                f"{self.safety.controlled_stop_time:g}")


RUNTIME_KEYS = tuple(RuntimeSections.__dataclass_fields__)


def runtime_sections(cfg: object) -> RuntimeSections:
    """The runtime sections of a loaded controller config (attributes of the same names)."""
    if type(cfg) is RuntimeSections:
        return cfg
    defaults = RuntimeSections()
    return RuntimeSections(**{k: getattr(cfg, k, getattr(defaults, k)) for k in RUNTIME_KEYS})
