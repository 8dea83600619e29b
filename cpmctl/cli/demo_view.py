"""The live status view of ``cpmctl demo``: the daemon's status dict -> text (no I/O here), and
a small writer that redraws it in place on a terminal or prints one line a second otherwise.

Display units: mm and mm/s (the status carries them so: ``transversal_error_mm``, ``speed_mm_s``).
"""

from __future__ import annotations

import time
from typing import TextIO


def _num(v, fmt: str) -> str:
    return "-" if v is None else fmt.format(v)


def approach_phase(s: dict) -> str | None:
    """The approach phase, if the status has one: the daemon's own ``phase`` (``approach`` /
    ``follow``, with the approach move's ``progress`` while it runs) when it reports one, else
    from ``path_check_armed`` while on the path (the path-deviation check arms once the error
    first falls below its bound: before that the arm is still approaching)."""
    phase, move = s.get("phase"), s.get("approach")
    if isinstance(phase, str):
        if isinstance(move, dict) and isinstance(move.get("progress"), (int, float)):
            return f"{phase} {100.0 * move['progress']:.0f}%"
        return phase
    if s.get("path") is None or s.get("mode") not in ("PATH", "TRAJECTORY", "STOPPING"):
        return None
    armed = s.get("path_check_armed")
    if armed is None:
        return None
    return "on the path" if armed else "approaching"


def fault_text(s: dict) -> str:
    faults = s.get("faults") or []
    return "; ".join(f"{f.get('code')}: {f.get('reason')}" for f in faults if isinstance(f, dict)) or "none"


def block(s: dict, header: str) -> list[str]:
    """The multi-line view (for a terminal)."""
    lp = s.get("loop") or {}
    run = f" ({s['controller']} on {s['path']})" if s.get("path") else ""
    phase = approach_phase(s)
    lines = [
        header,
        f"  mode               {s.get('mode')}{run}" + (f", {phase}" if phase else ""),
        f"  transversal error  {_num(s.get('transversal_error_mm'), '{:.3f}')} mm",
        f"  path speed         {_num(s.get('speed_mm_s'), '{:.1f}')} mm/s "
        f"(ref {_num(s.get('speed_ref_mm_s'), '{:.0f}')} mm/s)",
        f"  loop               {_num(lp.get('rate_hz'), '{:g}')} Hz, period error p99 "
        f"{_num(lp.get('period_error_us_p99'), '{:.0f}')} us, exec p99 {_num(lp.get('exec_us_p99'), '{:.0f}')} us, "
        f"missed {_num(lp.get('missed_cycles'), '{}')}",
        f"  faults             {fault_text(s)}",
    ]
    return lines


def line(s: dict, elapsed: float) -> str:
    """The one-line view (for a log or a pipe)."""
    lp = s.get("loop") or {}
    phase = approach_phase(s)
    return (f"t={elapsed:.0f}s mode={s.get('mode')} err={_num(s.get('transversal_error_mm'), '{:.3f}')}mm "
            f"speed={_num(s.get('speed_mm_s'), '{:.1f}')}mm/s p99={_num(lp.get('period_error_us_p99'), '{:.0f}')}us "
            f"exec_p99={_num(lp.get('exec_us_p99'), '{:.0f}')}us missed={_num(lp.get('missed_cycles'), '{}')}"
            + (f" phase={phase.replace(' ', '-')}" if phase else "")
            + (f" faults={fault_text(s)}" if s.get("faults") else ""))


class StatusView:
    """Writes the view to ``out``: redrawn in place on a TTY, else one line per ``every`` s."""

    def __init__(self, out: TextIO, tty: bool, every: float = 1.0):
        self.out = out
        self.tty = tty
        self.every = every
        self._drawn = 0  # lines of the block on screen now
        self._last = -1e9

    def show(self, s: dict, elapsed: float, header: str) -> None:
        if self.tty:
            lines = block(s, header)
            up = f"\x1b[{self._drawn}F" if self._drawn else ""
            self.out.write(up + "".join(f"\x1b[2K{ln}\n" for ln in lines))
            self._drawn = len(lines)
        else:
            now = time.monotonic()
            if now - self._last < self.every:
                return
            self._last = now
            self.out.write(line(s, elapsed) + "\n")
        self.out.flush()

    def final(self, s: dict, elapsed: float) -> None:
        """The last state, once, as a line (kept in a terminal's scroll-back or a log)."""
        self._drawn = 0
        self.out.write(line(s, elapsed) + "\n")
        self.out.flush()

    def release(self) -> None:
        """Leave the block on screen as it is: what is printed next goes below it."""
        self._drawn = 0
