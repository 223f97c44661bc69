"""Peer test: a timed fault of `peghole emulate` seen by SDU ur_rtde.

Usage: ur_rtde_timed_fault.py HOST
Connects RTDEControlInterface (which uploads ur_rtde's own control script: the emulator's fault
clock starts there) and RTDEReceiveInterface, then polls isProtectiveStopped() for up to 20 s.
Prints one JSON object: whether the protective stop was seen, the safety mode then, and how long
after the control interface connected it came. The Rust test (tests/peers_ur.rs) judges them.
Exits non-zero with a message on any failure.
"""

import json
import sys
import time

import rtde_control
import rtde_receive


def main() -> int:
    host = sys.argv[1]
    c = rtde_control.RTDEControlInterface(host)
    connected = time.monotonic()
    r = rtde_receive.RTDEReceiveInterface(host)
    if not (c.isConnected() and r.isConnected()):
        print("RTDEControlInterface or RTDEReceiveInterface did not connect", file=sys.stderr)
        return 1
    seen = False
    deadline = connected + 20.0
    while time.monotonic() < deadline:
        if r.isProtectiveStopped():
            seen = True
            break
        time.sleep(0.01)
    out = {
        "protective_stopped": seen,
        "safety_mode": r.getSafetyMode(),
        "after_connect_s": time.monotonic() - connected,
    }
    c.disconnect()
    r.disconnect()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
