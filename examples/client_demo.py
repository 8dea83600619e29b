"""Drive a running daemon from Python with cpmctl.client.Client (see README, "Scripting").

    python examples/client_demo.py --socket /tmp/cpm.sock

Starts robust path following on paper-fig3 at 100 mm/s, prints the transversal error for a few
seconds, then makes a controlled stop. Any refusal is a typed exception naming the reason.
"""

from __future__ import annotations

import argparse
import itertools

from cpmctl.client import Client, CommandRefused


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--socket", default=None, help="control socket (default $CPMCTL_SOCKET or /run/cpmctl)")
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args()
    with Client(a.socket) as c:
        try:
            c.start(path="paper-fig3", controller="robust", speed=0.1)  # SI: m/s
        except CommandRefused as err:
            print(f"start refused ({err.kind}): {err}")
            return 1
        for st in itertools.islice(c.watch(interval=0.5), int(a.seconds / 0.5)):
            print(f"{st['mode']:10s} transversal error {st.get('transversal_error_mm')} mm")
        print("stop:", c.stop()["mode"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
