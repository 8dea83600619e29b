"""The in-process emulator is driven, never pumped: the controller receives through the robot's own
CanLink, only the lock-step driver's ``service()`` steps the plant, and the experiments' missed
cycles count the cycles whose encoder reply did not arrive."""

from __future__ import annotations

import dataclasses
import types

import pytest

from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.config.emulator import FaultSpec, load_emulator
from cpmctl.config.runtime import runtime_sections
from cpmctl.emulator.inprocess import InProcessEmulator
from cpmctl.experiments.runner import run_once
from cpmctl.experiments.scenarios import EXPERIMENTS
from cpmctl.runtime.controller import Controller
from cpmctl.transport import CanLink


@pytest.fixture(scope="module")
def configs(repo):
    path = str(repo / "config" / "controller.yaml")
    return (load_control(path), runtime_sections(load_controller(path)),
            load_emulator(str(repo / "config" / "emulator.yaml")))


@pytest.mark.parametrize("transport", ["memory", "virtual"])
def test_receiving_never_steps_the_plant_only_the_driver_does(configs, transport):
    control, rt, emu_cfg = configs
    with InProcessEmulator(emu_cfg, transport=transport) as emu:
        assert type(emu.host_link) is CanLink  # the daemon's own receive path
        ctl = Controller(control, rt, emu.host_link)
        ctl.handshake(sleep=emu.sleep)
        assert emu.device.cycle == 1  # the handshake's one 0 V command, answered
        k0 = emu.device.cycle
        t = ctl.now
        for _ in range(5):  # the controller alone: it sends, receives nothing, the plant stands
            t += ctl.period
            ctl.cycle(t)
        assert emu.device.cycle == k0
        assert ctl.fw.receive(t) is None and emu.device.cycle == k0
        assert emu.service() == 5  # the device's turn: the five commands, one period each
        assert emu.device.cycle == k0 + 5
        assert emu.service() == 0 and emu.device.cycle == k0 + 5  # nothing new: time stands
        fresh = ctl.fw.receive(t)
        assert fresh is not None and fresh.seq == ctl.fw.last_sent_seq  # the newest command's reply


@pytest.mark.parametrize("transport", ["memory", "virtual"])
def test_missed_cycles_count_the_replies_that_did_not_arrive(configs, transport):
    """Four frames dropped on the way out at plant cycle 200 are the two replies (ENCODER_A and
    B) of two cycles: two cycles without a fresh sample, each one period: far under the stale
    bound, so no fault. Without the drop, none is missed."""
    control, rt, emu_cfg = configs
    exp = dataclasses.replace(EXPERIMENTS["robust-vs-state-feedback"], settle_s=0.1)  # a 0.4 s run
    spec = exp.runs[0]
    clean, _ = run_once(control, rt, emu_cfg, exp, spec, 0.4, transport)
    assert clean["missed_cycles"] == 0 and clean["faults"] == 0 and clean["cycles"] == 400
    drop = types.MappingProxyType({"glitch": FaultSpec(kind="drop", at_cycle=200, count=4)})
    lossy, _ = run_once(control, rt, dataclasses.replace(emu_cfg, faults=drop), exp, spec, 0.4, transport)
    assert lossy["missed_cycles"] == 2 and lossy["faults"] == 0
