"""pytest fixtures for testing robot scripts against :class:`peghole.Emulator`.

Installed with the package as a pytest plugin (entry point ``pytest11``), so any test can ask
for them with no import::

    def test_my_script_moves_the_arm(peghole_emulator):
        import rtde_control, rtde_receive
        c = rtde_control.RTDEControlInterface(peghole_emulator.host)
        r = rtde_receive.RTDEReceiveInterface(peghole_emulator.host)
        ...

``peghole_emulator`` is a fresh emulator (simulated cell, ATI sensor) on the standard UR ports
of its own loopback address (127.0.0.2 … 127.0.0.254, the first whose ports are free), so tests
run side by side; the Net F/T HTTP page gets a free port instead of 80 (which needs root). It
is closed after the test. For other settings, call :func:`start_emulator` with the
:class:`peghole.Emulator` keyword arguments.
"""

from __future__ import annotations

import random
from typing import Any, Iterator

import pytest

from ._emulator import Emulator


def start_emulator(**kwargs: Any) -> Emulator:
    """An emulator on the first loopback address 127.0.0.2–254 (tried in a random order) whose
    standard ports are free. ``kwargs`` go to :class:`peghole.Emulator` (``host`` excluded);
    ``ports`` defaults to ``{"netft_http": 0}``. Raises ``OSError`` when no address is free."""
    if "host" in kwargs:
        raise ValueError("start_emulator picks the host itself; pass Emulator(host=...) directly instead")
    kwargs.setdefault("ports", {"netft_http": 0})
    hosts = [f"127.0.0.{i}" for i in range(2, 255)]
    random.shuffle(hosts)
    last: OSError = OSError("no loopback address tried")
    for host in hosts[:40]:
        try:
            return Emulator(host=host, **kwargs)
        except OSError as e:
            last = e
    raise OSError(f"no free loopback address for the emulator's ports among 40 tried: {last}")


@pytest.fixture
def peghole_emulator() -> Iterator[Emulator]:
    """A running :class:`peghole.Emulator` (simulated cell, ATI sensor) on its own loopback
    address; closed after the test."""
    emulator = start_emulator()
    try:
        yield emulator
    finally:
        emulator.close()


@pytest.fixture
def peghole_kinematic_emulator() -> Iterator[Emulator]:
    """As ``peghole_emulator`` with the kinematic arm (no contact physics): the lightest
    emulator for wire-level tests of a client."""
    emulator = start_emulator(kinematic=True)
    try:
        yield emulator
    finally:
        emulator.close()
