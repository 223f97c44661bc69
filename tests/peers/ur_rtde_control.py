"""Peer test: SDU ur_rtde's RTDEControlInterface against `peghole emulate`.

Usage: ur_rtde_control.py HOST
Uploads ur_rtde's own control script (the library does it on connect), then drives the arm with
speedL for 0.5 s, stops it with speedStop, moves it with a blocking moveL, arms the script's
watchdog, stops with stopL and ends the script with stopScript, reading the arm back through
RTDEReceiveInterface. Prints one JSON object: what each call returned, how far the arm rose,
how far it drifted once stopped, how far from its target moveL ended, the runtime state before
and after stopScript. The Rust test (tests/peers_ur.rs) judges them.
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
    r = rtde_receive.RTDEReceiveInterface(host)
    if not (c.isConnected() and r.isConnected()):
        print("RTDEControlInterface or RTDEReceiveInterface did not connect", file=sys.stderr)
        return 1
    running_before = r.getRuntimeState()
    z0 = r.getActualTCPPose()[2]
    speedl_ok = c.speedL([0.0, 0.0, 0.02, 0.0, 0.0, 0.0], 1.0, 0.0)
    time.sleep(0.5)
    speed_z = r.getActualTCPSpeed()[2]
    speed_stop_ok = c.speedStop(2.0)
    z1 = r.getActualTCPPose()[2]
    time.sleep(0.2)
    z2 = r.getActualTCPPose()[2]
    target = list(r.getActualTCPPose())
    target[0] -= 0.003
    target[2] += 0.005
    movel_ok = c.moveL(target, 0.05, 0.5, False)
    after = r.getActualTCPPose()
    movel_error_m = max(abs(after[i] - target[i]) for i in range(3))
    watchdog_ok = c.setWatchdog(5.0)
    c.stopL(1.0)
    c.stopScript()
    time.sleep(0.3)
    out = {
        "runtime_state_before": running_before,
        "speedl_ok": speedl_ok,
        "speed_z_while_moving": speed_z,
        "speed_stop_ok": speed_stop_ok,
        "watchdog_ok": watchdog_ok,
        "rise_m": z1 - z0,
        "drift_after_stop_m": z2 - z1,
        "movel_ok": movel_ok,
        "movel_error_m": movel_error_m,
        "runtime_state_after": r.getRuntimeState(),
    }
    r.disconnect()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
