"""The controller daemon: start-up in a safe order, the real-time loop, and a controlled shutdown.

Start-up, each step failing with one clear error line (ConfigError -> exit 2, anything about the
device or the socket -> exit 1), and READY=1 only at the end:

  1. config valid (controller.yaml with every section, and the model it names); the state
     directory writable (the flight recorder's dumps; else one line, exit 1);
  2. every numba kernel compiled or loaded from the cache (:mod:`.warmup`);
  3. transport open; version handshake; firmware watchdog configured; first fresh encoder frame;
  4. control socket listening (mode 0660), flight recorder and telemetry ready;
  5. optional SCHED_FIFO / affinity / mlockall (warnings, never fatal);
  6. READY=1, then the fixed-rate loop. WATCHDOG=1 is sent (at half the WATCHDOG_USEC interval)
     only while the loop keeps its deadlines AND the control socket's thread turns (its heartbeat,
     ``socket.heartbeat_timeout``); STATUS= tells the mode. A dead command path (nobody could send
     stop or estop) ends in a controlled stop, 0 V + DISABLE, exit 1.

SIGTERM / SIGINT: a controlled stop (path speed ramps to 0 -> HOLD), then 0 V and firmware
DISABLE, then exit 0. An exception inside a cycle sends 0 V + DISABLE and exits 1.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import sys
import threading
import time

from cpmctl.config.control import load_control
from cpmctl.config.runtime import RuntimeSections, runtime_sections
from cpmctl.runtime import rtsched, sdnotify
from cpmctl.runtime.commands import Command
from cpmctl.runtime.control_server import ControlServer
from cpmctl.runtime.controller import Controller
from cpmctl.runtime.loop import FixedRateLoop
from cpmctl.runtime.modes import Mode
from cpmctl.runtime.spin import gil_free_spin
from cpmctl.runtime.warmup import warm_up
from cpmctl.transport.factory import make_link
from firmware_protocol import CommandCode

log = logging.getLogger("cpmctl.daemon")

SWITCH_INTERVAL = 5e-5  # s: a busy socket thread gives the GIL back to the loop this soon
EXIT_CYCLES = 3  # cycles of 0 V after DISABLE before the loop ends (the frames get out)


@dataclasses.dataclass
class Overrides:
    """Command-line overrides of the config (None = keep the config's value)."""

    transport: str | None = None
    port: str | None = None
    can_interface: str | None = None
    can_channel: str | None = None
    socket: str | None = None
    state_dir: str | None = None
    can_log: str | None = None  # --can-log FILE: every frame of the link, python-can's writers


def load_config(path: str, ov: Overrides | None = None) -> tuple[object, RuntimeSections]:
    """(ControlConfig, RuntimeSections) from controller.yaml with the overrides applied."""
    control = load_control(path)  # controller.yaml parsed once
    rt = runtime_sections(control.file)
    ov = ov or Overrides()
    t = rt.transport
    t = dataclasses.replace(
        t,
        kind=ov.transport or t.kind,
        port=ov.port or t.port,
        can_interface=ov.can_interface or t.can_interface,
        can_channel=ov.can_channel or t.can_channel,
    )
    sock = dataclasses.replace(rt.socket, path=ov.socket) if ov.socket else rt.socket
    rt = dataclasses.replace(rt, transport=t, socket=sock, state_dir=ov.state_dir or rt.state_dir)
    return control, rt


def describe_transport(t) -> str:
    if t.kind == "serial":
        return f"serial {t.port} @ {t.baudrate} baud"
    return f"CAN {t.can_interface}:{t.can_channel}"


class Daemon:
    def __init__(self, config_path: str, overrides: Overrides | None = None):
        self.config_path = config_path
        self.overrides = overrides or Overrides()
        self.notifier = sdnotify.Notifier()
        self.link = None
        self.ctl: Controller | None = None
        self.server: ControlServer | None = None
        self.recorder = None
        self.telemetry = None
        self.can_log = None
        self.loop: FixedRateLoop | None = None
        self.rt_report = None
        self.stop_signal = 0
        self.stop_why = ""  # what began the controlled stop: a signal's name, or the dead command path
        self._phase = 0  # 0 running, 1 controlled stop, 2 disabled, leaving
        self._phase_until = 0.0
        self._last_mode_count = -1
        self.exit_code = 0
        # set by the loop after each cycle, cleared loop.quiet_us before the next deadline: the socket
        # thread waits for it instead of contending for the GIL when the cycle needs it
        self.cycle_gate = threading.Event()
        self.cycle_gate.set()

    # --- start-up ----------------------------------------------------------------------------------
    def start(self) -> None:
        control, rt = load_config(self.config_path, self.overrides)  # 1
        self.rt = rt
        if rt.recorder.enabled:  # before anything slow: a dump that fails at the first fault is the one that mattered
            from cpmctl.runtime.recorder import check_writable

            check_writable(rt.state_dir)  # RecorderError: one line, exit 1
        self.notifier.status("compiling control kernels")
        log.info("numba kernels ready in %.2f s", warm_up(control))  # 2
        self._open_recorder(rt)
        self.link = make_link(rt.transport, source=self.config_path)  # 3
        self._open_can_log()
        self.link.open()
        self.ctl = Controller(control, rt, self.link, recorder=self.recorder, telemetry=None)
        self.ctl.fw.send_clock = time.monotonic  # each reply's sample time: when its command was written
        self.notifier.status(f"handshake on {describe_transport(rt.transport)}")
        self.ctl.handshake()
        v = self.ctl.fw.version
        log.info("firmware protocol %d.%d (build %d) on %s", v.protocol_major, v.protocol_minor, v.firmware_build,
                 describe_transport(rt.transport))
        spin = gil_free_spin() if rt.loop.gil_free_spin else None
        self.loop = FixedRateLoop(rt.loop.rate_hz, rt.loop.spin_us, spin=spin, gate=self.cycle_gate,
                                  gate_guard_us=rt.loop.quiet_us)
        self._idle_spin_ns = int(rt.loop.idle_spin_us * 1e3)  # while nothing drives the motors
        self.ctl.timing = self.loop.timing
        self.server = ControlServer.from_config(self.ctl, rt.socket, self.loop.stats,  # 4
                                                extra=self._extra_status, gate=self.cycle_gate).start()
        log.info("control socket %s", rt.socket.path)
        self._open_telemetry(rt)
        r = rt.loop.realtime  # 5
        if r.sched_fifo or r.cpus or r.mlockall or r.nice:
            self.rt_report = rtsched.apply(r.sched_fifo, r.priority, r.cpus, r.mlockall, r.nice,
                                           others=rtsched.other_threads(),
                                           busy_fraction=rt.loop.spin_us * 1e-6 / rt.loop.period,
                                           source=self.config_path)

    def _open_recorder(self, rt: RuntimeSections) -> None:
        if not rt.recorder.enabled:
            return
        from cpmctl.runtime.recorder import FlightRecorder

        self.recorder = FlightRecorder(rt.recorder.seconds, rt.loop.rate_hz, state_dir=rt.state_dir)

    def _open_can_log(self) -> None:
        if not self.overrides.can_log:
            return
        from cpmctl.transport.can_log import CanLogWriter

        self.can_log = CanLogWriter(self.overrides.can_log, channel=self.link.name).start()
        self.link.tap = self.can_log.offer
        log.info("bus log: %s", self.can_log.path)

    def _open_telemetry(self, rt: RuntimeSections) -> None:
        tc = rt.telemetry
        if not tc.enabled:
            return
        from cpmctl.runtime.telemetry import TelemetryWriter, session_paths

        paths = session_paths(tc.directory or os.path.join(rt.state_dir, "telemetry"), tc.formats)
        self.telemetry = TelemetryWriter(csv_path=paths.get("csv"), mcap_path=paths.get("mcap"),
                                         queue_size=tc.queue_size, decimation=tc.decimation,
                                         max_file_bytes=tc.max_file_bytes,
                                         epoch_offset_s=time.time() - time.monotonic(),
                                         config_path=self.config_path).start()
        self.ctl.telemetry = self.telemetry
        log.info("telemetry: %s", ", ".join(str(p) for p in paths.values()))

    # --- run ------------------------------------------------------------------------------------------
    def run(self) -> int:
        try:
            self.start()
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, self._on_signal)
            sys.setswitchinterval(SWITCH_INTERVAL)
            rtsched.freeze_heap()  # start-up objects never need scanning again
            wd = sdnotify.watchdog_interval()
            self.pinger = sdnotify.WatchdogPinger(self.notifier, wd)
            self.notifier.ready(self._status_line())
            log.info("ready: %.0f Hz loop%s", self.rt.loop.rate_hz,
                     f", watchdog pings every {wd / 2:.3f} s" if wd else "")
            self.loop.run(self._body)
            return self.exit_code
        finally:
            self.shutdown()

    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        if self.stop_signal:
            log.warning("second %s: stopping now", signal.Signals(signum).name)
            self._phase_until = 0.0  # cut the controlled stop short
        self.stop_signal = signum

    def _body(self, tm) -> bool:  # the loop clears self.cycle_gate before it and sets it after
        ctl = self.ctl
        now = tm.deadline_ns * 1e-9
        try:
            command_path = self.server.alive(now)
            if self._phase == 0 and (self.stop_signal or not command_path):
                if not self.stop_signal:  # nobody can send stop or estop any more: stop the arm ourselves
                    log.error("the control socket thread has not turned for %g s: controlled stop, then exit 1",
                              self.server.heartbeat_timeout)
                    self.exit_code = 1
                self._begin_stop(now, signal.Signals(self.stop_signal).name if self.stop_signal
                                 else "control socket dead")
            ctl.cycle(now)
            tm.spin_ns = self.loop.spin_ns if ctl.drives_motors else self._idle_spin_ns  # next wait
            if self._phase == 1 and (ctl.modes.mode in (Mode.HOLD, Mode.DISABLED, Mode.FAULT, Mode.ESTOP)
                                     or now >= self._phase_until):
                ctl.shutdown_output(f"{self.stop_why}: shutting down", now)
                self._phase = 2
                self._phase_until = now + EXIT_CYCLES * self.loop.period
            elif self._phase == 2 and now >= self._phase_until:
                log.info("stopped: 0 V, firmware disabled")
                return False
        except Exception:  # noqa: BLE001 - a bug in the cycle: 0 V, disable, exit 1
            log.exception("control cycle failed; sending 0 V and DISABLE")
            self._emergency()
            self.exit_code = 1
            return False
        # WATCHDOG=1 only while both the loop keeps its deadlines (late cycles, as LOOP_OVERRUN counts
        # them) and the command path turns
        healthy = tm.late_cycles < max(1, self.rt.loop.max_consecutive_misses // 2) and command_path
        self.pinger.maybe_ping(now, healthy)
        if ctl.modes.count != self._last_mode_count:
            self._last_mode_count = ctl.modes.count
            self.notifier.status(self._status_line())
        return True

    def _begin_stop(self, now: float, name: str) -> None:
        self.stop_why = name
        log.info("%s: controlled stop", name)
        self.notifier.stopping(f"{name}: controlled stop")
        ctl = self.ctl
        ctl.apply(Command("stop"), now)
        stop = self.rt.stop
        ramp = abs(ctl.speed_ref) / stop.deceleration if ctl.modes.mode == Mode.STOPPING else 0.0
        self._phase = 1
        self._phase_until = now + ramp + stop.timeout

    def _emergency(self) -> None:
        fw = self.ctl.fw if self.ctl else None
        if fw is None:
            return
        try:
            fw.command(CommandCode.DISABLE)
            fw.send_cycle((0.0, 0.0, 0.0, 0.0))
        except Exception:  # noqa: BLE001
            log.exception("could not send DISABLE")

    def _status_line(self) -> str:
        ctl = self.ctl
        mode = ctl.modes.mode.name
        if ctl.faults:
            return f"{mode}: {ctl.faults[0].code.name}: {ctl.faults[0].reason}"
        run = ctl.run
        return f"{mode}" + (f" ({run.controller} on {run.path})" if run else "")

    def _extra_status(self) -> dict:
        wd = getattr(self, "pinger", None)
        return {"daemon": {
            "pid": os.getpid(),
            "config": self.config_path,
            "transport": describe_transport(self.rt.transport),
            "socket": self.rt.socket.path,
            "state_dir": self.rt.state_dir,
            "recorder": None if self.recorder is None else self.recorder.status(),
            "telemetry": None if self.telemetry is None else self.telemetry.status(),
            "can_log": None if self.can_log is None else self.can_log.status(),
            "realtime": None if self.rt_report is None else self.rt_report.as_dict(),
            "watchdog": None if wd is None or wd.period is None else
            {"interval_s": wd.period * 2, "pings": wd.pings, "withheld": wd.withheld},
        }}

    # --- shutdown -----------------------------------------------------------------------------------
    def shutdown(self) -> None:
        if self.server is not None:
            self.server.close()
        if self.telemetry is not None:
            try:
                self.telemetry.close()
            except Exception as err:  # noqa: BLE001
                log.warning("telemetry close: %s", err)
        if self.recorder is not None:
            self.recorder.flush(timeout=5.0)
        if self.link is not None:
            self.link.close()
        if self.can_log is not None:
            self.can_log.close()
        self.notifier.close()
