"""THE operating modes of the controller and the one table of allowed transitions.

    DISABLED    0 V, firmware DISABLED. Power-up mode, and where disable and reset lead.
    HOLD        joint position hold (joint servo on a fixed reference).
    JOG         joint or Cartesian jog under a lease; lapses to HOLD.
    PATH        path following: robust TFL (27) or plain state feedback, chosen per start.
    TRAJECTORY  the baseline: independent-joint PID trajectory tracking.
    STOPPING    controlled stop: the path speed reference ramps to 0, then HOLD.
    FAULT       latched until ``reset``; 0 V and DISABLE (after a short controlled hold for the
                faults whose sensors and actuators are still trustworthy, see supervisor.py).
    ESTOP       the operator's emergency stop: 0 V and DISABLE in the cycle it arrives, latched
                until ``reset`` like a fault (it is not one: no fault code, no flight-recorder dump).

Every transition goes through :meth:`ModeMachine.transition`, which checks the table, logs the
reason and keeps a short history for ``status``.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from enum import IntEnum

from cpmctl.errors import CommandError

log = logging.getLogger("cpmctl.modes")


class Mode(IntEnum):
    DISABLED = 0
    HOLD = 1
    JOG = 2
    PATH = 3
    TRAJECTORY = 4
    STOPPING = 5
    FAULT = 6
    ESTOP = 7


# from -> the modes it may go to. FAULT is reachable from everywhere except itself (it latches;
# a second fault is added to the list, not a transition); ESTOP from everywhere except FAULT and
# itself (an estop in FAULT zeroes the output and FAULT stays latched). Only reset leaves FAULT
# and ESTOP; a fault found while estopped (the firmware's fault bits) latches FAULT on top.
ALLOWED: dict[Mode, frozenset[Mode]] = {
    Mode.DISABLED: frozenset({Mode.HOLD, Mode.JOG, Mode.PATH, Mode.TRAJECTORY, Mode.FAULT, Mode.ESTOP}),
    Mode.HOLD: frozenset({Mode.DISABLED, Mode.JOG, Mode.PATH, Mode.TRAJECTORY, Mode.FAULT, Mode.ESTOP}),
    Mode.JOG: frozenset({Mode.DISABLED, Mode.HOLD, Mode.FAULT, Mode.ESTOP}),
    Mode.PATH: frozenset({Mode.DISABLED, Mode.HOLD, Mode.STOPPING, Mode.FAULT, Mode.ESTOP}),
    Mode.TRAJECTORY: frozenset({Mode.DISABLED, Mode.HOLD, Mode.STOPPING, Mode.FAULT, Mode.ESTOP}),
    Mode.STOPPING: frozenset({Mode.DISABLED, Mode.HOLD, Mode.FAULT, Mode.ESTOP}),
    Mode.FAULT: frozenset({Mode.DISABLED}),
    Mode.ESTOP: frozenset({Mode.DISABLED, Mode.FAULT}),
}

# Modes in which the firmware is enabled and voltages are applied.
ACTIVE = frozenset({Mode.HOLD, Mode.JOG, Mode.PATH, Mode.TRAJECTORY, Mode.STOPPING})
# Modes that follow a path (the path-deviation and singularity checks apply).
ON_PATH = frozenset({Mode.PATH, Mode.TRAJECTORY, Mode.STOPPING})
# Modes that latch: every command but estop and reset is refused until ``reset``.
LATCHED = frozenset({Mode.FAULT, Mode.ESTOP})


@dataclass(frozen=True, slots=True)
class Transition:
    time: float  # s, the controller's clock
    old: Mode
    new: Mode
    reason: str

    def as_dict(self) -> dict:
        return {"time": round(self.time, 6), "from": self.old.name, "to": self.new.name, "reason": self.reason}


class ModeMachine:
    """The current mode, changed only through the transition table."""

    def __init__(self, history: int = 32):
        self.mode = Mode.DISABLED
        self.since = 0.0  # s, time of the last transition
        self.history: deque[Transition] = deque(maxlen=history)
        self.count = 0

    def can(self, new: Mode) -> bool:
        return new in ALLOWED[self.mode]

    def transition(self, new: Mode, reason: str, now: float, fault: str | None = None) -> Transition:
        """Go to ``new``; raises CommandError naming both modes when the table forbids it.
        ``fault``: the fault code's name when ``new`` is FAULT (the journal's FAULT= field)."""
        if new not in ALLOWED[self.mode]:
            raise CommandError(f"cannot go from {self.mode.name} to {new.name} ({reason})")
        tr = Transition(now, self.mode, new, reason)
        self.mode = new
        self.since = now
        self.history.append(tr)
        self.count += 1
        if new == Mode.FAULT:
            level = logging.ERROR  # journald priority 3
        elif new == Mode.ESTOP or (new == Mode.DISABLED and tr.old in ACTIVE):
            level = logging.WARNING
        else:
            level = logging.INFO
        log.log(level, "mode %s -> %s: %s", tr.old.name, new.name, reason,
                extra={"cpm_mode": new.name, "cpm_fault": fault})
        return tr

    @property
    def last(self) -> Transition | None:
        return self.history[-1] if self.history else None
