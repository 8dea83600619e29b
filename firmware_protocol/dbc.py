"""Generate ``cpm.dbc`` from the message table, so candump, cantools and SavvyCAN users decode
the bus exactly as the codec does. The committed file must equal this output (a test checks)::

    python -m firmware_protocol.dbc > firmware_protocol/cpm.dbc
"""

from __future__ import annotations

import sys

from .messages import TABLE
from .schema import MessageSpec, Signal
from .version import PROTOCOL_MAJOR, PROTOCOL_MINOR

NODES = ("CPM_HOST", "CPM_FW")

_NEW_SYMBOLS = (
    "NS_DESC_", "CM_", "BA_DEF_", "BA_", "VAL_", "CAT_DEF_", "CAT_", "FILTER", "BA_DEF_DEF_",
    "EV_DATA_", "ENVVAR_DATA_", "SGTYPE_", "SGTYPE_VAL_", "BA_DEF_SGTYPE_", "BA_SGTYPE_",
    "SIG_TYPE_REF_", "VAL_TABLE_", "SIG_GROUP_", "SIG_VALTYPE_", "SIGTYPE_VALTYPE_",
    "BO_TX_BU_", "BA_DEF_REL_", "BA_REL_", "BA_DEF_DEF_REL_", "BU_SG_REL_", "BU_EV_REL_",
    "BU_BO_REL_", "SG_MUL_VAL_",
)


def _num(x: float) -> str:
    """Shortest text that reads back as exactly the same float (or an int as an int)."""
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "/").replace('"', "'") + '"'


def _signal_line(spec: MessageSpec, sig: Signal) -> str:
    sign = "-" if sig.signed else "+"
    return (f" SG_ {sig.name} : {sig.start}|{sig.length}@1{sign} ({_num(sig.scale)},0) "
            f"[{_num(sig.physical_min)}|{_num(sig.physical_max)}] {_quoted(sig.unit)} "
            f"{spec.receiver}")


def _signal_comment(sig: Signal) -> str:
    text = sig.comment
    if sig.kind == "flags":
        bits = ", ".join(f"bit {m.value.bit_length() - 1} {m.name}" for m in sig.enum if m.value)
        text = f"{text}: {bits}" if text else bits
    return text


def generate_dbc() -> str:
    """The DBC text of the whole protocol."""
    out = [f'VERSION "CPM firmware protocol {PROTOCOL_MAJOR}.{PROTOCOL_MINOR}"', "", "", "NS_ :"]
    out += [f"\t{sym}" for sym in _NEW_SYMBOLS]
    out += ["", "BS_:", "", "BU_: " + " ".join(NODES), "", ""]
    for spec in TABLE:
        out.append(f"BO_ {spec.can_id} {spec.name}: {spec.length} {spec.sender}")
        out += [_signal_line(spec, sig) for sig in spec.signals]
        out.append("")
    out.append("")
    out.append(f"CM_ {_quoted(_database_comment())};")
    for spec in TABLE:
        out.append(f"CM_ BO_ {spec.can_id} {_quoted(spec.comment + ' Sent: ' + spec.rate + '.')};")
        for sig in spec.signals:
            text = _signal_comment(sig)
            if text:
                out.append(f"CM_ SG_ {spec.can_id} {sig.name} {_quoted(text)};")
    # attributes: the cycle time of every cyclic message (GenMsgCycleTime, ms; 0 = event-driven),
    # the common convention of CANdb++, cantools (Message.cycle_time), SavvyCAN and bus loggers
    out.append('BA_DEF_ BO_  "GenMsgCycleTime" INT 0 65535;')
    out.append('BA_DEF_DEF_  "GenMsgCycleTime" 0;')
    for spec in TABLE:
        if spec.cycle_time_ms:
            out.append(f'BA_ "GenMsgCycleTime" BO_ {spec.can_id} {spec.cycle_time_ms};')
    # value tables: enums by value; a flag field names each bit's value (one fault) and 0 (none)
    for spec in TABLE:
        for sig in spec.signals:
            if sig.kind in ("enum", "flags"):
                pairs = " ".join(f'{int(m)} "{name}"' for name, m in sig.enum.__members__.items())
                out.append(f"VAL_ {spec.can_id} {sig.name} {pairs} ;")
    out.append("")
    return "\n".join(out)


def _database_comment() -> str:
    return (f"CPM firmware protocol {PROTOCOL_MAJOR}.{PROTOCOL_MINOR}. Generated from "
            "firmware_protocol/messages.py by: python -m firmware_protocol.dbc. Do not edit.")


def main() -> int:
    sys.stdout.write(generate_dbc())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
