"""Issue 10: an estop latches like a fault. 0 V and DISABLE in the cycle it arrives, mode ESTOP
(modes.py's one table), every command but estop and reset refused naming the estop, and only an
explicit reset leaves it. Also: status reads what the cycles recorded (it never runs a law), and
the firmware session's fault bits are only what the firmware said."""

from __future__ import annotations

import pytest
from test_runtime_controller import make, run

from cpmctl.control import layout as CL
from cpmctl.runtime.modes import ALLOWED, LATCHED, Mode
from firmware_protocol import CommandCode, DeviceState, Fault, Status, encode


@pytest.fixture(scope="module")
def control(repo):
    from cpmctl.config.control import load_control

    return load_control(str(repo / "config" / "controller.yaml"))


def test_estop_is_reachable_from_every_mode_but_fault_and_left_only_by_reset():
    for mode in Mode:
        if mode not in LATCHED:
            assert Mode.ESTOP in ALLOWED[mode], mode
    assert ALLOWED[Mode.ESTOP] == {Mode.DISABLED, Mode.FAULT}  # reset, or a fault found meanwhile
    assert Mode.ESTOP not in ALLOWED[Mode.FAULT]  # an estop in FAULT keeps the fault latched


@pytest.mark.parametrize("before", ["hold", None], ids=["from-hold", "from-disabled"])
def test_estop_latches_at_zero_volts_until_reset(control, before):
    ctl, fw = make(control)
    if before:
        assert ctl.request({"cmd": before})["ok"]
        run(ctl, fw, 10)
        assert any(abs(x) > 0.1 for x in fw.voltages(fw.cycle)[0])  # holding against gravity
    assert ctl.request({"cmd": "estop"})["ok"]
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.ESTOP and fw.commands(fw.cycle) == [CommandCode.DISABLE]
    for cmd in ({"cmd": "hold"}, {"cmd": "start", "path": "paper-fig4"}, {"cmd": "disable"}, {"cmd": "stop"},
                {"cmd": "jog", "joint": 1, "velocity": 0.1}):
        r = ctl.request(cmd)
        assert not r["ok"] and r["kind"] == "refused", (cmd, r)
        assert "in ESTOP (estop command at" in r["error"] and "reset first" in r["error"], r
    run(ctl, fw, 50)
    assert ctl.modes.mode == Mode.ESTOP
    assert all(fw.voltages(c) == [(0.0, 0.0, 0.0, 0.0)] for c in range(fw.cycle - 50, fw.cycle + 1))
    assert CommandCode.ENABLE not in fw.commands(fw.cycle - 50) and ctl.status()["mode"] == "ESTOP"
    assert ctl.status()["faults"] == []  # an estop is not a fault
    assert ctl.request({"cmd": "estop"})["ok"] and ctl.modes.mode == Mode.ESTOP  # a second one: still latched
    assert ctl.request({"cmd": "reset"})["ok"]
    r = ctl.request({"cmd": "hold"})  # the same cycle: the reset estimator has no sample yet (q unknown)
    assert not r["ok"] and "no encoder sample since the reset" in r["error"]
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.DISABLED and CommandCode.CLEAR_FAULT in fw.commands(fw.cycle)
    assert (ctl.modes.last.old, ctl.modes.last.reason) == (Mode.ESTOP, "reset command")
    r = ctl.request({"cmd": "reset"})
    assert not r["ok"] and "nothing to reset (mode DISABLED)" in r["error"]
    run(ctl, fw, 5)
    assert ctl.request({"cmd": "hold"})["ok"]
    run(ctl, fw, 10)
    assert ctl.modes.mode == Mode.HOLD and any(abs(x) > 0.1 for x in fw.voltages(fw.cycle)[0])


def test_estop_during_a_controlled_stop_fault_ends_the_hold_at_once(control):
    """Before, the estop zeroed one cycle and the fault's servo hold drove the next ones again."""
    ctl, fw = make(control)
    ctl.request({"cmd": "hold"})
    run(ctl, fw, 10)
    ctl._fault(ctl.sup.approach_failed("injected: a controlled-stop fault", ctl.now))  # a category 1 finding
    run(ctl, fw, 5)
    assert ctl.modes.mode == Mode.FAULT and any(abs(x) > 0.1 for x in fw.voltages(fw.cycle)[0])  # holding
    assert ctl.request({"cmd": "estop"})["ok"]
    run(ctl, fw, 20)
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "APPROACH_TIMEOUT"
    assert all(fw.voltages(c) == [(0.0, 0.0, 0.0, 0.0)] for c in range(fw.cycle - 19, fw.cycle + 1))
    assert ctl.request({"cmd": "reset"})["ok"]
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.DISABLED


def test_a_firmware_fault_while_estopped_latches_fault_and_one_reset_clears_it(control):
    ctl, fw = make(control)
    ctl.request({"cmd": "estop"})
    run(ctl, fw, 2)
    fw.faults = Fault.OVERCURRENT
    fw.state = DeviceState.FAULT
    fw.inbox.append(encode(Status(DeviceState.FAULT, fw.faults)))
    run(ctl, fw, 1)
    assert ctl.modes.mode == Mode.FAULT and ctl.faults[0].code.name == "FIRMWARE_FAULT"
    assert [t.new for t in ctl.modes.history][-2:] == [Mode.ESTOP, Mode.FAULT]
    assert ctl.request({"cmd": "reset"})["ok"]
    # the session's fault bits are the firmware's: they clear with its answer to CLEAR_FAULT
    assert ctl.fw.fw_faults == int(Fault.OVERCURRENT)
    run(ctl, fw, 2)
    assert ctl.fw.fw_faults == 0 and ctl.modes.mode == Mode.DISABLED
    run(ctl, fw, 600)  # past the grace period: nothing latches again
    assert ctl.modes.mode == Mode.DISABLED and not ctl.faults


def test_status_runs_no_law_it_shows_the_last_step_of_the_run(control):
    ctl, fw = make(control)
    assert ctl.request({"cmd": "start", "path": "paper-fig4"})["ok"]
    run(ctl, fw, 20)
    holder = ctl.run.holder
    ctl.request({"cmd": "estop"})
    run(ctl, fw, 1)
    t_estop = ctl.now
    assert ctl.run is None and ctl.last_run.holder is holder

    def no_step(*a):
        raise AssertionError("status ran the law")

    holder.step = no_step
    s = ctl.status()
    assert s["path"] == "paper-fig4" and s["path_figures"] == "end of run"
    assert s["transversal_error_mm"] == float(holder.diag[CL.D_DISTANCE]) * 1e3
    assert s["speed_ref_mm_s"] == holder.speed_ref * 1e3 == pytest.approx(100.0)  # the start's speed
    run(ctl, fw, 2 * ctl.publish_every)  # the loop's own publications run no law either (no_step would raise)
    assert ctl.snapshot["path_figures"] == "end of run" and ctl.snapshot["time"] > t_estop


def test_the_speed_reference_is_held_once_in_the_gains_the_kernel_reads(control):
    ctl, fw = make(control)
    assert ctl.request({"cmd": "start", "path": "paper-fig4", "speed": 0.05})["ok"]
    holder = ctl.run.holder
    assert holder.speed_ref == holder.gains[CL.G_SPEED_REF] == 0.05 == ctl.speed_ref
    holder.speed_ref = 0.02
    assert holder.gains[CL.G_SPEED_REF] == 0.02 and ctl.status()["speed_ref_mm_s"] == pytest.approx(20.0)


def test_cpmctl_status_says_estop_and_that_the_path_figures_are_the_run_s_end(control):
    from cpmctl.cli.client_cmd import format_status
    from cpmctl.runtime.stats import LoopStats

    ctl, fw = make(control)
    assert ctl.request({"cmd": "start", "path": "paper-fig4"})["ok"]
    run(ctl, fw, 5)
    ctl.request({"cmd": "estop"})
    run(ctl, fw, 1)
    text = format_status({**ctl.status(), "loop": LoopStats(1000.0).status()})
    assert "mode               ESTOP (robust on paper-fig4)" in text
    assert "ESTOP              latched at 0 V" in text and "reset to leave" in text
    assert "at the end of the run" in text
