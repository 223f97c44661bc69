"""Peer test: SDU ur_rtde's RTDEReceiveInterface against `peghole emulate`.

Usage: ur_rtde_receive.py HOST
Connects with the library defaults (RTDE port 30004, the controller's maximum rate, the full
default variable list), reads a few state packages and prints one JSON object on stdout:
the actual_TCP_pose, the timestamp, robot and safety mode, runtime state and how many distinct
timestamps were seen. The Rust test (tests/peers_ur.rs) compares them to what the emulator
serves. Exits non-zero with a message on any failure.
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
    timestamps = set()
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        timestamps.add(r.getTimestamp())
        time.sleep(0.01)
    out = {
        "pose": list(r.getActualTCPPose()),
        "timestamp": r.getTimestamp(),
        "robot_mode": r.getRobotMode(),
        "safety_mode": r.getSafetyMode(),
        "runtime_state": r.getRuntimeState(),
        "distinct_timestamps": len(timestamps),
    }
    r.disconnect()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
