"""Peer test: SDU ur_rtde's RTDEReceiveInterface reads the payload `peghole emulate` serves.

Usage: ur_rtde_payload.py HOST
Connects with the library defaults, reads `payload` (kg) and `payload_cog` (m, flange frame)
through getPayload() and getPayloadCog() and prints one JSON object on stdout:
{"mass_kg": ..., "cog_m": [x, y, z]}. The Rust test (tests/peers_ur.rs) compares them to what
`peghole calibrate --robot` reported it sent. Exits non-zero with a message on any failure.
"""

import json
import sys
import time

import rtde_receive


def main() -> int:
    host = sys.argv[1]
    r = rtde_receive.RTDEReceiveInterface(host)
    if not r.isConnected():
        print("RTDEReceiveInterface did not connect", file=sys.stderr)
        return 1
    # Wait, to a deadline, for a first state package (its timestamp is past the emulator's
    # 40 s boot time, never 0) so that the values read are the controller's, not defaults.
    deadline = time.monotonic() + 5.0
    while r.getTimestamp() <= 0.0:
        if time.monotonic() > deadline:
            print("no state package within 5 s", file=sys.stderr)
            return 1
        time.sleep(0.01)
    out = {"mass_kg": r.getPayload(), "cog_m": list(r.getPayloadCog())}
    r.disconnect()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
