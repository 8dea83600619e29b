"""The status's ``path_error_windows``: the worst transversal error of the PATH cycles of each
publication window (~0.1 s), the last PATH_WINDOWS of them, so a client polling at 2 Hz still
sees every cycle's error (the soak judges its approaches from them). Checked in lock-step against
what the test itself reads after every cycle, and against the true wrist from the plant."""

from __future__ import annotations

import numpy as np
import pytest
from test_runtime_closed_loop import FIG3, circle_distance

from cpmctl.config.control import load_control
from cpmctl.config.emulator import load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.control import layout as CL
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.runtime.controller import PATH_WINDOWS, Controller
from cpmctl.runtime.modes import Mode


@pytest.fixture
def rig(repo):
    cfg = str(repo / "config" / "controller.yaml")
    control = load_control(cfg)
    emu = InProcessEmulator(load_emulator(str(repo / "config" / "emulator.yaml")))
    ctl = Controller(control, runtime_sections(control.file), emu.host_link)
    ctl.handshake(sleep=emu.sleep)
    yield ctl, emu
    emu.close()


def test_each_window_is_the_worst_error_of_its_path_cycles_and_none_is_skipped(rig):
    ctl, emu = rig
    assert ctl.request({"cmd": "start", "path": "paper-fig3"})["ok"]
    seen = []  # (now, mode, the law's transversal distance this cycle [m], the true one [m])
    for k in range(int(round(8.0 / ctl.period))):
        now = k * ctl.period
        ctl.cycle(now)
        emu.service()
        d = float(ctl.run.holder.diag[CL.D_DISTANCE])
        seen.append((now, ctl.modes.mode, d, circle_distance(emu.wrist_output()[:3], **FIG3)))
    assert ctl.modes.mode == Mode.PATH and not ctl.faults
    windows = ctl.status()["path_error_windows"]
    assert len(windows) == PATH_WINDOWS  # 8 s of path: the status keeps the last 5 s
    ends = [t for t, _ in windows]
    window_s = ctl.publish_every * ctl.period
    assert np.allclose(np.diff(ends), window_s)  # one per publication, none skipped
    times = np.array([s[0] for s in seen])
    for t_end, worst_mm in windows:
        inside = [(d, true) for now, mode, d, true in seen if t_end - window_s + 1e-7 < now <= t_end + 1e-7
                  and mode == Mode.PATH]
        assert len(inside) == ctl.publish_every
        assert worst_mm == pytest.approx(max(d for d, _ in inside) * 1e3, abs=1e-4)
        # the law's estimate and the plant's true wrist agree to well under a millimetre on the path
        assert abs(worst_mm - max(true for _, true in inside) * 1e3) < 0.5
    assert times[-1] == pytest.approx(ends[-1], abs=ctl.period)


def test_windows_without_path_cycles_are_left_out(rig):
    ctl, emu = rig
    assert ctl.request({"cmd": "hold"})["ok"]
    for k in range(3 * ctl.publish_every):
        ctl.cycle(k * ctl.period)
        emu.service()
    assert ctl.status()["path_error_windows"] == []  # HOLD runs no path law
