"""The codec against hand-written byte vectors (bit positions worked out by hand from SPEC.md),
saturation and the typed errors for bad input."""

from __future__ import annotations

import math

import pytest

import firmware_protocol as fp
from firmware_protocol import (
    CommandCode,
    CommandResult,
    DeviceState,
    Fault,
    Frame,
    MsgId,
)

# (message, CAN id, data) — every message type; data written out by hand.
VECTORS = [
    # VOLTAGE_CMD: seq 5; u = 1 V (250 LSB), -2 V (-500 -> 0x3E0C in 14 bit), 4 mV (1 LSB),
    # -32.768 V (-8192 -> 0x2000): bytes 05 | FA | 00 | 83 | 1F | 00 | 00 | 80
    (fp.VoltageCommand(5, (1.0, -2.0, 0.004, -32.768)), 0x100, "05 fa 00 83 1f 00 00 80"),
    (fp.VoltageCommand(0, (0.0, 0.0, 0.0, 0.0)), 0x100, "00 00 00 00 00 00 00 00"),
    # +32.764 V on every axis = 8191 = 0x1FFF: 13 ones and a 0 sign bit (bits 21, 35, 49, 63)
    (fp.VoltageCommand(255, (32.764,) * 4), 0x100, "ff ff df ff f7 ff fd 7f"),
    # ENCODER_A: seq 7, ENABLED (bits 8-9 = 01), shoulder encoder fault (bit 11), waist
    # voltage limited (bit 12) -> 0x19; waist pi rad = 32768 LSB; d_2 = 0.1 m = 400000 LSB
    (fp.EncoderA(7, DeviceState.ENABLED, math.pi, 0.1, False, True, True, False),
     0x110, "07 19 00 80 00 80 1a 06"),
    # waist -pi = -32768 -> 0xFF8000
    (fp.EncoderA(0, DeviceState.DISABLED, -math.pi, 0.0), 0x110, "00 00 00 80 ff 00 00 00"),
    # ENCODER_B: seq 255, FAULT (10), elbow encoder fault (bit 10) -> 0x06;
    # d_3 = -1 mm = -4000 -> 0xFFF060; d_4 = 0.25 um = 1 LSB; wrist voltage limited = bit 13
    (fp.EncoderB(255, DeviceState.FAULT, -0.001, 0.25e-6, True, False, False, True),
     0x111, "ff 26 60 f0 ff 01 00 00"),
    # STATUS: FAULT + version_ok -> 0x06; faults WATCHDOG|ESTOP = 0x0081; last seq 200;
    # cmd_result 1 | cmd_counter 3 << 4 = 0x31; stale 1, rx errors 2, heartbeat 9
    (fp.Status(DeviceState.FAULT, Fault.WATCHDOG | Fault.ESTOP, True, 200,
               CommandResult.REFUSED_FAULT_LATCHED, 3, 1, 2, 9), 0x020, "06 81 00 c8 31 01 02 09"),
    (fp.Status(DeviceState.ENABLED, Fault.NONE), 0x020, "01 00 00 00 00 00 00 00"),
    # all ten fault bits: 0x03FF
    (fp.Status(DeviceState.FAULT, Fault(0x3FF), False, 0, CommandResult.REFUSED_UNKNOWN, 15,
               255, 255, 255), 0x020, "02 ff 03 00 f6 ff ff ff"),
    (fp.DeviceCommand(CommandCode.ENABLE), 0x010, "01"),
    (fp.DeviceCommand(CommandCode.DISABLE), 0x010, "02"),
    (fp.DeviceCommand(CommandCode.CLEAR_FAULT), 0x010, "03"),
    (fp.DeviceCommand(CommandCode.ESTOP), 0x010, "04"),
    (fp.WatchdogConfig(0.050), 0x200, "32 00"),  # 50 ms
    (fp.WatchdogConfig(1.0), 0x200, "e8 03"),  # 1000 ms
    (fp.WatchdogConfig(0.002), 0x200, "02 00"),
    (fp.StatusRequest(), 0x300, ""),
    (fp.Heartbeat(42), 0x310, "2a"),
    (fp.VersionRequest(), 0x400, "01 00"),  # this code speaks 1.0
    (fp.VersionRequest(2, 7), 0x400, "02 07"),
    (fp.VersionAnswer(1, 3, 0x1234), 0x401, "01 03 34 12"),
]


@pytest.mark.parametrize("msg,can_id,data", VECTORS, ids=lambda v: type(v).__name__)
def test_encode_matches_hand_written_bytes(msg, can_id, data):
    assert fp.encode(msg) == Frame(can_id, bytes.fromhex(data))


@pytest.mark.parametrize("msg,can_id,data", VECTORS, ids=lambda v: type(v).__name__)
def test_decode_of_hand_written_bytes(msg, can_id, data):
    got = fp.decode(Frame(can_id, bytes.fromhex(data)))
    assert type(got) is type(msg)
    for name in msg.__dataclass_fields__:
        want, have = getattr(msg, name), getattr(got, name)
        if isinstance(want, float):
            assert have == pytest.approx(want, abs=1e-12)
        elif isinstance(want, tuple):
            assert have == pytest.approx(want, abs=1e-12)
        else:
            assert have == want and type(have) is type(want), name


def test_every_message_type_has_a_vector():
    assert {type(m) for m, _, _ in VECTORS} == {spec.cls for spec in fp.TABLE}
    assert {spec.can_id for spec in fp.TABLE} == {int(i) for i in MsgId}


def test_ids_are_the_documented_priorities():
    # Lower id wins arbitration: DEVICE_CMD (ESTOP) beats the cycle, which beats slow traffic.
    assert MsgId.DEVICE_CMD < MsgId.STATUS < MsgId.VOLTAGE_CMD < MsgId.ENCODER_A
    assert MsgId.ENCODER_B < MsgId.WATCHDOG_CONFIG < MsgId.HEARTBEAT < MsgId.VERSION_REQUEST


def test_reserved_bits_are_ignored_on_decode():
    # STATUS bits 3..7 are reserved; ENCODER_A bits 14..15 are reserved.
    got = fp.decode(Frame(0x020, bytes.fromhex("f9 00 00 00 00 00 00 00")))
    assert got.state == DeviceState.ENABLED and got.version_ok is False
    enc = fp.decode(Frame(0x110, bytes.fromhex("07 c1 00 00 00 00 00 00")))
    assert enc.state == DeviceState.ENABLED and not enc.waist_encoder_fault


def test_rounding_to_nearest_lsb():
    # 1.0019 V is 250.475 LSB -> 250; 1.0021 V is 250.525 LSB -> 251 (0xFB)
    assert fp.encode(fp.VoltageCommand(0, (1.0019, 0, 0, 0))).data[1] == 0xFA
    assert fp.encode(fp.VoltageCommand(0, (1.0021, 0, 0, 0))).data[1] == 0xFB


# --- saturation -------------------------------------------------------------------------------
def test_out_of_range_and_non_finite_voltages_saturate_and_are_reported():
    msg = fp.VoltageCommand(1, (40.0, -1e9, math.nan, -math.inf))
    frame, report = fp.encode_checked(msg)
    # 40 V -> +8191 (0x1FFF), -1e9 V -> -8192 (0x2000), NaN -> 0 V, -inf -> -8192
    # bits: u0 0x1FFF at 8, u1 0x2000 at 22, u2 0 at 36, u3 0x2000 at 50
    assert frame == Frame(0x100, bytes.fromhex("01 ff 1f 00 08 00 00 80"))
    assert [s.where for s in report] == ["VoltageCommand.u[0]", "VoltageCommand.u[1]",
                                         "VoltageCommand.u[2]", "VoltageCommand.u[3]"]
    assert [s.sent for s in report] == pytest.approx([32.764, -32.768, 0.0, -32.768])
    assert str(report[0]) == "VoltageCommand.u[0]: 40.0 V saturated to 32.764 V"
    assert fp.encode(msg) == frame
    # within range: nothing reported
    assert fp.encode_checked(fp.VoltageCommand(1, (12.0, -12.0, 0.0, 3.3)))[1] == ()


def test_huge_finite_value_saturates_without_overflow():
    frame = fp.encode(fp.EncoderB(0, DeviceState.ENABLED, 1e308, -1e308))
    assert frame.data[2:] == bytes.fromhex("ff ff 7f 00 00 80")


def test_encoder_position_out_of_range_saturates():
    # d_2 = 3 m > 2.097 m -> 0x7FFFFF; waist 1000 rad > 804 rad -> 0x7FFFFF
    frame, report = fp.encode_checked(fp.EncoderA(1, DeviceState.ENABLED, 1000.0, 3.0))
    assert frame.data[2:] == bytes.fromhex("ff ff 7f ff ff 7f")
    assert {s.where for s in report} == {"EncoderA.waist_motor_angle", "EncoderA.shoulder_extension"}


def test_watchdog_timeout_saturates_to_its_allowed_range():
    assert fp.encode(fp.WatchdogConfig(5.0)).data == bytes.fromhex("e8 03")  # 1 s
    assert fp.encode(fp.WatchdogConfig(0.0)).data == bytes.fromhex("02 00")  # 2 ms
    assert fp.encode(fp.WatchdogConfig(math.nan)).data == bytes.fromhex("02 00")  # safest


# --- typed errors naming message, field and value --------------------------------------------
def test_strict_encode_names_message_field_and_value():
    with pytest.raises(fp.SaturationError) as err:
        fp.encode(fp.VoltageCommand(3, (0.0, 0.0, math.nan, 0.0)), strict=True)
    assert str(err.value) == "VoltageCommand.u[2]: not finite (nan)"
    assert err.value.where == "VoltageCommand.u[2]" and math.isnan(err.value.value)
    with pytest.raises(fp.SaturationError, match=r"VoltageCommand\.u\[0\]: out of range "
                                                 r"-32\.768\.\.32\.764 V \(40\.0\)"):
        fp.encode(fp.VoltageCommand(3, (40.0, 0.0, 0.0, 0.0)), strict=True)
    with pytest.raises(fp.SaturationError, match=r"WatchdogConfig\.timeout: out of range "
                                                 r"0\.002\.\.1 s \(2\.0\)"):
        fp.encode(fp.WatchdogConfig(2.0), strict=True)


@pytest.mark.parametrize("msg,text", [
    (fp.VoltageCommand(256, (0, 0, 0, 0)), "VoltageCommand.seq: must be in 0..255 (256)"),
    (fp.VoltageCommand(-1, (0, 0, 0, 0)), "VoltageCommand.seq: must be in 0..255 (-1)"),
    (fp.VoltageCommand(1.5, (0, 0, 0, 0)), "VoltageCommand.seq: must be an integer (1.5)"),
    (fp.VoltageCommand(1, (0, 0, 0)), "VoltageCommand.u: must have 4 elements, got 3 ((0, 0, 0))"),
    (fp.VoltageCommand(1, (0, 0, "x", 0)), "VoltageCommand.u[2]: must be a real number in V ('x')"),
    (fp.VoltageCommand(1, None), "VoltageCommand.u: must be a sequence (None)"),
    (fp.DeviceCommand(9), "DeviceCommand.command: not a valid CommandCode (9)"),
    (fp.Status(7, Fault.NONE), "Status.state: not a valid DeviceState (7)"),
    (fp.Status(DeviceState.ENABLED, Fault.NONE, cmd_counter=16),
     "Status.cmd_counter: must be in 0..15 (16)"),
    (fp.EncoderA(1, DeviceState.ENABLED, 0.0, 0.0, waist_encoder_fault=2),
     "EncoderA.waist_encoder_fault: must be a bool (2)"),
    (fp.Heartbeat(True), "Heartbeat.counter: must be an integer (True)"),
])
def test_bad_field_values_raise_typed_errors(msg, text):
    with pytest.raises(fp.FieldValueError) as err:
        fp.encode(msg)
    assert str(err.value) == text


def test_encoding_a_non_message_is_a_typed_error():
    with pytest.raises(fp.ProtocolError, match="not a protocol message"):
        fp.encode(Frame(1, b""))


def test_decode_errors_name_message_field_and_value():
    with pytest.raises(fp.UnknownMessageError, match=r"CAN id 0x7a3: unknown message"):
        fp.decode(Frame(0x7A3, b"\x00"))
    with pytest.raises(fp.LengthError,
                       match=r"VoltageCommand \(CAN id 0x100\): data length must be 8 bytes, got 7"):
        fp.decode(Frame(0x100, bytes(7)))
    with pytest.raises(fp.LengthError, match=r"StatusRequest .* must be 0 bytes, got 1"):
        fp.decode(Frame(0x300, b"\x00"))
    with pytest.raises(fp.FieldValueError, match=r"^Status\.state: not a valid DeviceState \(3\)$"):
        fp.decode(Frame(0x020, bytes.fromhex("03 00 00 00 00 00 00 00")))
    with pytest.raises(fp.FieldValueError, match=r"^DeviceCommand\.command: .*CommandCode \(0\)$"):
        fp.decode(Frame(0x010, b"\x00"))
    with pytest.raises(fp.FieldValueError, match=r"^Status\.cmd_result: .*CommandResult \(15\)$"):
        fp.decode(Frame(0x020, bytes.fromhex("00 00 00 00 0f 00 00 00")))
    # watchdog raw 0 ms and 1001 ms are outside 2..1000
    with pytest.raises(fp.FieldValueError, match=r"^WatchdogConfig\.timeout: raw value outside"):
        fp.decode(Frame(0x200, b"\x00\x00"))
    with pytest.raises(fp.FieldValueError, match=r"\(1001\)$"):
        fp.decode(Frame(0x200, bytes.fromhex("e9 03")))


def test_unknown_fault_bits_are_kept():
    got = fp.decode(Frame(0x020, bytes.fromhex("02 00 80 00 00 00 00 00")))  # bit 15
    assert int(got.faults) == 0x8000


def test_frame_rejects_what_classic_can_cannot_carry():
    with pytest.raises(fp.FrameError, match=r"Frame\.can_id: must be an int in 0\.\.0x7ff \(2048\)"):
        Frame(0x800, b"")
    with pytest.raises(fp.FrameError, match="at most 8 bytes, got 9"):
        Frame(0x100, bytes(9))
    with pytest.raises(fp.FrameError, match="must be bytes"):
        Frame(0x100, "abc")
    assert Frame(0x100, bytearray(b"\x01")).data == b"\x01"


def test_counting_decoder_counts_each_error_kind():
    dec = fp.CountingDecoder()
    assert dec.decode(Frame(0x310, b"\x05")) == fp.Heartbeat(5)
    assert dec.decode(Frame(0x7A3, b"")) is None
    assert dec.decode(Frame(0x7A3, b"\x01")) is None
    assert dec.decode(Frame(0x310, b"")) is None
    assert dec.decode(Frame(0x010, b"\x63")) is None
    assert dec.counters == {"decoded": 1, "unknown_id": 2, "bad_length": 1, "bad_value": 1}
    assert dec.errors == 4
    assert "DeviceCommand.command" in str(dec.last_error)


def test_version_check_refuses_another_major():
    fp.check_compatible(1, 0)
    fp.check_compatible(1, 9)  # a newer minor is compatible
    with pytest.raises(fp.VersionMismatchError,
                       match=r"firmware speaks 2\.0, this side speaks 1\.0"):
        fp.check_compatible(2, 0)
    assert issubclass(fp.VersionMismatchError, ValueError)


def test_firmware_protocol_does_not_import_cpmctl():
    import subprocess
    import sys

    code = ("import sys, firmware_protocol, firmware_protocol.dbc, firmware_protocol.busload; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('cpmctl', 'can', 'serial')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
