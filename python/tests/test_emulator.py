"""peghole.Emulator in-process, driven by SDU's ur_rtde (a real third-party client)."""

from __future__ import annotations

import socket
import time

import pytest

import peghole
from peghole.testing import start_emulator

# ur_rtde is a required test dependency: a missing one fails the import, it does not skip.
import rtde_control  # noqa: E402
import rtde_receive  # noqa: E402


def wait_until(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"not true within {timeout_s} s")


def test_ur_rtde_moves_the_kinematic_arm_and_reads_the_pose_back(peghole_kinematic_emulator):
    emu = peghole_kinematic_emulator
    c = rtde_control.RTDEControlInterface(emu.host)
    r = rtde_receive.RTDEReceiveInterface(emu.host)
    try:
        assert c.isConnected() and r.isConnected()
        start = list(r.getActualTCPPose())
        target = list(start)
        target[0] -= 0.003
        target[2] += 0.005
        assert c.moveL(target, 0.05, 0.5, False)
        after = r.getActualTCPPose()
        assert max(abs(after[i] - target[i]) for i in range(3)) < 1e-4
        # The emulator's own view agrees with what ur_rtde reads.
        assert max(abs(a - b) for a, b in zip(emu.state()["tcp_pose"][:3], after[:3])) < 1e-3
        z0 = r.getActualTCPPose()[2]
        assert c.speedL([0.0, 0.0, 0.02, 0.0, 0.0, 0.0], 1.0, 0.0)
        wait_until(lambda: r.getActualTCPPose()[2] - z0 > 0.002)
        assert c.speedStop(2.0)
        z1 = r.getActualTCPPose()[2]
        time.sleep(0.1)
        assert abs(r.getActualTCPPose()[2] - z1) < 1e-9
        c.stopScript()
    finally:
        c.disconnect()
        r.disconnect()


def test_ur_rtde_against_the_simulated_cell(peghole_emulator):
    emu = peghole_emulator
    c = rtde_control.RTDEControlInterface(emu.host)
    r = rtde_receive.RTDEReceiveInterface(emu.host)
    try:
        start = list(r.getActualTCPPose())
        target = list(start)
        target[2] += 0.004
        assert c.moveL(target, 0.05, 0.5, False)
        wait_until(lambda: abs(r.getActualTCPPose()[2] - target[2]) < 5e-4)
        c.stopScript()
    finally:
        c.disconnect()
        r.disconnect()


def test_a_port_in_use_is_an_os_error_naming_it():
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    holder.bind(("127.0.0.1", 0))
    holder.listen(1)
    port = holder.getsockname()[1]
    try:
        with pytest.raises(OSError, match=f"127.0.0.1:{port}"):
            peghole.Emulator(host="127.0.0.1", kinematic=True, ports={"rtde": port, "netft_http": 0})
    finally:
        holder.close()


def test_bad_settings_name_themselves():
    with pytest.raises(ValueError, match="ft_drop_prob"):
        peghole.Emulator(host="127.0.0.3", ft_drop_prob=2.0)
    with pytest.raises(ValueError, match="sensor"):
        peghole.Emulator(host="127.0.0.3", sensor="jr3")
    with pytest.raises(ValueError, match="rtde_stall_every_s"):
        peghole.Emulator(host="127.0.0.3", rtde_stall_every_s=5.0)
    with pytest.raises(ValueError, match="ports"):
        peghole.Emulator(host="127.0.0.3", ports={"modbus": 502})


def rdt_records(host, port, listen_s):
    """RDT records a Net F/T client receives in ``listen_s`` after asking for a stream."""
    import struct

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.05)
    try:
        sock.sendto(struct.pack(">HHI", 0x1234, 0x0002, 0), (host, port))
        got = 0
        deadline = time.monotonic() + listen_s
        while time.monotonic() < deadline:
            try:
                data, _ = sock.recvfrom(64)
            except socket.timeout:
                continue
            got += len(data) == 36
        return got
    finally:
        sock.close()


def test_fault_injection_drops_the_sensor_stream():
    with start_emulator(kinematic=True) as emu:
        host, port = emu.addresses["netft_rdt"]
        assert rdt_records(host, port, 1.0) > 20
    with start_emulator(kinematic=True, ft_drop_prob=1.0) as emu:
        host, port = emu.addresses["netft_rdt"]
        assert rdt_records(host, port, 1.0) == 0
    assert not emu.running


def test_timed_faults_fire_for_a_ur_rtde_client():
    # The fault clock starts with the first control program: ur_rtde's own script counts, as
    # peghole's does. A protective stop 0.3 s after RTDEControlInterface uploads it. (Not
    # rtde_close_after_s here: ur_rtde 1.6.5 can crash the process when its connection closes
    # while RTDEControlInterface is still being constructed.)
    with start_emulator(kinematic=True, protective_stop_after_s=0.3) as emu:
        c = rtde_control.RTDEControlInterface(emu.host)
        r = rtde_receive.RTDEReceiveInterface(emu.host)
        try:
            wait_until(r.isProtectiveStopped)
            assert r.getSafetyMode() == 3  # PROTECTIVE_STOP
            assert emu.state()["safety_mode"] == 3
        finally:
            c.disconnect()
            r.disconnect()
