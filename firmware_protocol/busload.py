"""Bus load arithmetic for SPEC.md: classic-CAN frame lengths with worst-case bit stuffing, and
the serial byte budget. Pure functions of the message table.
"""

from __future__ import annotations

from .enums import MsgId
from .framing import MAX_RAW
from .messages import SPEC_BY_ID

# One control cycle on the wire: the command, then the two halves of the reply.
CYCLE_IDS = (MsgId.VOLTAGE_CMD, MsgId.ENCODER_A, MsgId.ENCODER_B)
# Slow traffic, per second: STATUS and HEARTBEAT at 10 Hz.
BACKGROUND_PER_SECOND = ((MsgId.STATUS, 10), (MsgId.HEARTBEAT, 10))


def can_frame_bits(data_bytes: int, worst_case_stuffing: bool = True) -> int:
    """Bits on the bus for one standard-id (11-bit) classic data frame, 3-bit interframe space
    included. Fixed part: SOF 1 + id 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 + data 8n + CRC 15 +
    CRC delimiter 1 + ACK slot and delimiter 2 + EOF 7 + IFS 3 = 47 + 8n. Stuffing can insert
    one bit after every 4 bits past the first of the 34 + 8n bits from SOF to the CRC:
    floor((34 + 8n - 1) / 4) bits at worst.
    """
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"data_bytes: must be 0..8 ({data_bytes!r})")
    bits = 47 + 8 * data_bytes
    if worst_case_stuffing:
        bits += (34 + 8 * data_bytes - 1) // 4
    return bits


def can_bits_per_second(cycle_rate_hz: float = 1000.0, worst_case_stuffing: bool = True) -> float:
    """Bits per second of the cycle at ``cycle_rate_hz`` plus the background traffic."""
    cycle = sum(can_frame_bits(SPEC_BY_ID[i].length, worst_case_stuffing) for i in CYCLE_IDS)
    background = sum(can_frame_bits(SPEC_BY_ID[i].length, worst_case_stuffing) * rate
                     for i, rate in BACKGROUND_PER_SECOND)
    return cycle * cycle_rate_hz + background


def can_bus_load(cycle_rate_hz: float = 1000.0, bitrate: float = 1e6,
                 worst_case_stuffing: bool = True) -> float:
    """Fraction of the bus used (0..1)."""
    return can_bits_per_second(cycle_rate_hz, worst_case_stuffing) / bitrate


def serial_frame_bytes(data_bytes: int) -> int:
    """Bytes on the UART for one frame: 2 delimiters + COBS overhead 1 + id 2 + data + CRC 2."""
    if not 0 <= data_bytes <= MAX_RAW - 4:
        raise ValueError(f"data_bytes: must be 0..8 ({data_bytes!r})")
    return 2 + 1 + 2 + data_bytes + 2
