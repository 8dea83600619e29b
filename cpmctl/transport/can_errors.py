"""What a CAN error frame says, in the SocketCAN encoding (linux/can/error.h) that python-can
passes through: the error class is in the frame's id, the controller status in data[1].
Pure classification; the link counts and raises.
"""

from __future__ import annotations

# error classes (bits of the error frame's id)
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004  # controller problem, details in data[1]
CAN_ERR_PROT = 0x008  # protocol violation (form, stuff, bit errors)
CAN_ERR_TRX = 0x010  # transceiver
CAN_ERR_ACK = 0x020  # no ACK on transmission
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
# controller status, data[1]
CAN_ERR_CRTL_RX_OVERFLOW = 0x01
CAN_ERR_CRTL_TX_OVERFLOW = 0x02
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40

_CLASS_NAMES = (
    (CAN_ERR_TX_TIMEOUT, "tx timeout"), (CAN_ERR_LOSTARB, "lost arbitration"),
    (CAN_ERR_CRTL, "controller"), (CAN_ERR_PROT, "protocol violation"),
    (CAN_ERR_TRX, "transceiver"), (CAN_ERR_ACK, "no ack"), (CAN_ERR_BUSOFF, "bus-off"),
    (CAN_ERR_BUSERROR, "bus error"), (CAN_ERR_RESTARTED, "controller restarted"),
)
_CRTL_NAMES = (
    (CAN_ERR_CRTL_RX_OVERFLOW, "rx overflow"), (CAN_ERR_CRTL_TX_OVERFLOW, "tx overflow"),
    (CAN_ERR_CRTL_RX_WARNING, "rx warning"), (CAN_ERR_CRTL_TX_WARNING, "tx warning"),
    (CAN_ERR_CRTL_RX_PASSIVE, "rx error-passive"), (CAN_ERR_CRTL_TX_PASSIVE, "tx error-passive"),
    (CAN_ERR_CRTL_ACTIVE, "back to error-active"),
)


def classify_error_frame(error_class: int, data: bytes) -> tuple[str, str]:
    """(kind, detail): kind is ``bus_off``, ``error_passive`` or ``error_frame``."""
    names = [name for bit, name in _CLASS_NAMES if error_class & bit]
    status = data[1] if (error_class & CAN_ERR_CRTL) and len(data) > 1 else 0
    names += [name for bit, name in _CRTL_NAMES if status & bit]
    detail = ", ".join(names) or f"error class 0x{error_class:x}"
    if error_class & CAN_ERR_BUSOFF:
        return "bus_off", detail
    if status & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
        return "error_passive", detail
    return "error_frame", detail
