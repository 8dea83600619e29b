"""cpm.dbc: the committed file is the generated one, and cantools decodes the codec's frames (and
encodes frames the codec decodes) the same way."""

from __future__ import annotations

import math
import random
from pathlib import Path

import pytest

import firmware_protocol as fp
from firmware_protocol import CommandCode, CommandResult, DeviceState, Fault
from firmware_protocol.dbc import generate_dbc

cantools = pytest.importorskip("cantools")

DBC_PATH = Path(fp.__file__).parent / "cpm.dbc"


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC_PATH))


def test_committed_dbc_is_the_generated_one():
    assert DBC_PATH.read_text() == generate_dbc(), (
        "cpm.dbc is stale: run  python -m firmware_protocol.dbc > firmware_protocol/cpm.dbc")


def test_dbc_lists_every_message_with_id_length_and_sender(db):
    got = {m.frame_id: (m.name, m.length, tuple(m.senders)) for m in db.messages}
    assert got == {
        0x010: ("DEVICE_CMD", 1, ("CPM_HOST",)),
        0x020: ("STATUS", 8, ("CPM_FW",)),
        0x100: ("VOLTAGE_CMD", 8, ("CPM_HOST",)),
        0x110: ("ENCODER_A", 8, ("CPM_FW",)),
        0x111: ("ENCODER_B", 8, ("CPM_FW",)),
        0x200: ("WATCHDOG_CONFIG", 2, ("CPM_HOST",)),
        0x300: ("STATUS_REQUEST", 0, ("CPM_HOST",)),
        0x310: ("HEARTBEAT", 1, ("CPM_HOST",)),
        0x400: ("VERSION_REQUEST", 2, ("CPM_HOST",)),
        0x401: ("VERSION_ANSWER", 4, ("CPM_FW",)),
    }
    volt = db.get_message_by_name("VOLTAGE_CMD").get_signal_by_name("u_2")
    assert (volt.start, volt.length, volt.is_signed, volt.byte_order) == (36, 14, True,
                                                                          "little_endian")
    assert volt.scale == 0.004 and volt.unit == "V"
    assert db.get_message_by_name("STATUS").get_signal_by_name("state").choices[2] == "FAULT"


def _random_messages(rng: random.Random, n: int):
    states = list(DeviceState)
    for _ in range(n):
        yield fp.VoltageCommand(rng.randrange(256), tuple(rng.uniform(-40, 40) for _ in range(4)))
        yield fp.EncoderA(rng.randrange(256), rng.choice(states), rng.uniform(-900, 900),
                          rng.uniform(-2.2, 2.2), *(rng.random() < 0.5 for _ in range(4)))
        yield fp.EncoderB(rng.randrange(256), rng.choice(states), rng.uniform(-2.2, 2.2),
                          rng.uniform(-2.2, 2.2), *(rng.random() < 0.5 for _ in range(4)))
        yield fp.Status(rng.choice(states), Fault(rng.randrange(1 << 10)), rng.random() < 0.5,
                        rng.randrange(256), rng.choice(list(CommandResult)), rng.randrange(16),
                        rng.randrange(256), rng.randrange(256), rng.randrange(256))
        yield fp.DeviceCommand(rng.choice(list(CommandCode)))
        yield fp.WatchdogConfig(rng.uniform(0.0, 1.2))
        yield fp.StatusRequest()
        yield fp.Heartbeat(rng.randrange(256))
        yield fp.VersionRequest(rng.randrange(256), rng.randrange(256))
        yield fp.VersionAnswer(rng.randrange(256), rng.randrange(256), rng.randrange(65536))


def test_cantools_decodes_codec_frames_like_the_codec(db):
    rng = random.Random(4)
    for msg in _random_messages(rng, 300):
        frame = fp.encode(msg)
        ours = fp.decode_signals(frame)
        theirs = db.decode_message(frame.can_id, frame.data, decode_choices=False, scaling=True)
        assert set(theirs) == set(ours), type(msg).__name__
        for name, value in ours.items():
            assert theirs[name] == pytest.approx(value, rel=1e-12, abs=1e-12), (msg, name)


def test_codec_decodes_cantools_frames_like_cantools(db):
    # The other direction: cantools encodes physical values, our decoder reads them back.
    rng = random.Random(5)
    volt = db.get_message_by_name("VOLTAGE_CMD")
    enc_a = db.get_message_by_name("ENCODER_A")
    for _ in range(300):
        u = [round(rng.uniform(-32.7, 32.7) / 0.004) * 0.004 for _ in range(4)]
        data = volt.encode({"seq": 17, "u_0": u[0], "u_1": u[1], "u_2": u[2], "u_3": u[3]})
        msg = fp.decode(fp.Frame(0x100, data))
        assert msg.seq == 17 and msg.u == pytest.approx(u, abs=1e-9)
        angle = round(rng.uniform(-800, 800) / fp.MOTOR_ANGLE_LSB) * fp.MOTOR_ANGLE_LSB
        ext = round(rng.uniform(-2.0, 2.0) / fp.EXTENSION_LSB) * fp.EXTENSION_LSB
        data = enc_a.encode({"seq": 3, "state": 2, "waist_encoder_fault": 1,
                             "shoulder_encoder_fault": 0, "waist_voltage_limited": 0,
                             "shoulder_voltage_limited": 1, "waist_motor_angle": angle,
                             "shoulder_extension": ext})
        got = fp.decode(fp.Frame(0x110, data))
        assert got == fp.EncoderA(3, DeviceState.FAULT, pytest.approx(angle, abs=1e-9),
                                  pytest.approx(ext, abs=1e-12), True, False, False, True)


def test_dbc_scales_are_the_documented_lsbs(db):
    a = db.get_message_by_name("ENCODER_A")
    assert a.get_signal_by_name("waist_motor_angle").scale == 2 * math.pi / 65536
    assert a.get_signal_by_name("shoulder_extension").scale == 0.25e-6
    wd = db.get_message_by_name("WATCHDOG_CONFIG").get_signal_by_name("timeout")
    assert (wd.minimum, wd.maximum, wd.unit) == (0.002, 1.0, "s")


def test_cycle_times_are_dbc_attributes(db):
    cycle = {m.name: m.cycle_time for m in db.messages}
    # 1 kHz control cycle: VOLTAGE_CMD and its two encoder replies; 10 Hz STATUS and HEARTBEAT
    assert cycle == {"VOLTAGE_CMD": 1, "ENCODER_A": 1, "ENCODER_B": 1, "STATUS": 100, "HEARTBEAT": 100,
                     "DEVICE_CMD": None, "WATCHDOG_CONFIG": None, "STATUS_REQUEST": None,
                     "VERSION_REQUEST": None, "VERSION_ANSWER": None}
    assert db.dbc.attribute_definitions["GenMsgCycleTime"].default_value == 0


def test_fault_bits_have_a_value_table(db):
    faults = db.get_message_by_name("STATUS").get_signal_by_name("faults")
    names = {int(v): str(n) for v, n in faults.choices.items()}
    assert names == {0: "NONE", **{int(f): f.name for f in Fault if f}}
    assert names[1 << 5] == "ENCODER" and names[1 << 7] == "ESTOP"
    frame = fp.encode(fp.Status(DeviceState.FAULT, Fault.ESTOP, True, 0, CommandResult(0), 0, 0, 0, 0))
    assert str(db.decode_message(frame.can_id, frame.data)["faults"]) == "ESTOP"
