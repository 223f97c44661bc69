"""Peer test: urx (SintefManufacturing/python-urx) against `peghole emulate`.

Usage: urx_secondary.py HOST
urx reads the robot state the secondary port (30002) pushes at 10 Hz and sends its scripts
there. This connects with `urx.URRobot` (the class without math3d transforms), reads the TCP
pose, runs urx's `speedl` (its CB2 spelling, `t_min=`) for 0.5 s, then `stopl`, and prints one
JSON object: whether urx called the robot running, the pose, whether a program ran during the
move, how far the arm rose, how far it drifted after stopl, and whether a program still ran.
The Rust test (tests/peers_ur.rs) judges them. Exits non-zero with a message on any failure.
"""

import json
import logging
import sys
import time

import urx


def main() -> int:
    # urx warns about skipping the version message (docs/protocols.md §5); that is expected.
    logging.basicConfig(level=logging.ERROR)
    host = sys.argv[1]
    r = urx.URRobot(host)
    try:
        running = r.is_running()
        p0 = r.getl()
        r.speedx("speedl", (0.0, 0.0, 0.02, 0.0, 0.0, 0.0), 0.5, 0.5)
        time.sleep(0.25)
        during = r.is_program_running()
        time.sleep(0.6)
        p1 = r.getl()
        r.stopl(0.5)
        time.sleep(0.3)
        p2 = r.getl()
        time.sleep(0.3)
        p3 = r.getl()
        out = {
            "running": running,
            "pose": list(p0),
            "program_running_during": during,
            "rise_m": p1[2] - p0[2],
            "drift_after_stop_m": p3[2] - p2[2],
            "program_running_after": r.is_program_running(),
        }
    finally:
        r.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
