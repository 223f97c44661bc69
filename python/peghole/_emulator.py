"""The UR controller and wrist sensor emulator, in-process."""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

from . import _peghole

#: The standard ports ``peghole emulate`` serves (the ones ur_rtde, urx and the Net F/T use).
DEFAULT_PORTS: Dict[str, int] = {
    "rtde": 30004,
    "primary": 30001,
    "secondary": 30002,
    "realtime": 30003,
    "dashboard": 29999,
    "netft_rdt": 49152,
    "netft_http": 80,
    "netft_tcp": 49151,
    "robotiq_stream": 63351,
    "robotiq_command": 63350,
}


class Emulator:
    """``peghole emulate`` in-process: RTDE (30004), URScript (30001–30003), the dashboard
    (29999) and the wrist sensor (``"ati"``: Net F/T UDP 49152, HTTP 80, TCP 49151; ``"ur"``:
    RTDE ``ft_raw_wrench``; ``"robotiq"``: 63351/63350) on a loopback ``host``, backed by the
    rapier simulator of ``scenario`` (``None``: the built-in scenario) or, with
    ``kinematic=True``, a kinematic arm.

    The servers run on Rust threads that never hold the GIL, so a ur_rtde or urx script in the
    same process talks to them as to a real controller. Use it as a context manager (or call
    :meth:`close`)::

        with peghole.Emulator(host="127.0.0.2", sensor="ati") as emu:
            rtde_c = rtde_control.RTDEControlInterface(emu.host)

    ``ports`` overrides ports by service name (``{"rtde": 0}``: any free port; read the bound
    ones from :attr:`addresses`). Fault injection, as the ``peghole emulate`` flags of the same
    names: ``ft_drop_prob``, ``ft_corrupt_prob`` (0..1 per sample), ``ft_delay_ms``,
    ``ft_stall_after_s``, ``ft_saturate_after_s``, ``rtde_stall_after_s``, ``rtde_stall_ms``
    (2..10000), ``rtde_stall_every_s``, ``rtde_close_after_s``, ``protective_stop_after_s``
    (times from the start of the first control program: peghole's, or the ``rtde_control``
    script ur_rtde's ``RTDEControlInterface`` uploads). ``cb3=True`` impersonates a CB3 (125 Hz);
    ``controller_version="5.8.0"`` sets the reported version.

    A port already in use raises ``OSError`` naming the service and the address; a bad setting
    raises ``ValueError`` naming it.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        sensor: str = "ati",
        scenario: Optional[Any] = None,
        *,
        seed: int = 0,
        kinematic: bool = False,
        cb3: bool = False,
        controller_version: Optional[str] = None,
        ports: Optional[Dict[str, int]] = None,
        netft_rate_hz: int = 500,
        ft_drop_prob: float = 0.0,
        ft_corrupt_prob: float = 0.0,
        ft_delay_ms: float = 0.0,
        ft_stall_after_s: Optional[float] = None,
        ft_saturate_after_s: Optional[float] = None,
        rtde_stall_after_s: Optional[float] = None,
        rtde_stall_ms: Optional[float] = None,
        rtde_stall_every_s: Optional[float] = None,
        rtde_close_after_s: Optional[float] = None,
        protective_stop_after_s: Optional[float] = None,
    ) -> None:
        chosen = dict(DEFAULT_PORTS)
        for name, port in (ports or {}).items():
            if name not in DEFAULT_PORTS:
                raise ValueError(f"ports: unknown service {name!r}; known: {sorted(DEFAULT_PORTS)}")
            if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
                raise ValueError(f"ports[{name!r}] must be an integer in 0..=65535, got {port!r}")
            chosen[name] = port
        core_scenario = None
        if scenario is not None:
            core_scenario = getattr(scenario, "_core", None)
            if core_scenario is None:
                raise ValueError(f"scenario must be a peghole.Scenario or None, got {type(scenario).__name__}")
        self.host = host
        self.sensor = sensor
        self._core = _peghole.EmulatorCore(
            host,
            sensor,
            core_scenario,
            seed,
            cb3,
            controller_version,
            kinematic,
            [chosen[k] for k in DEFAULT_PORTS],
            netft_rate_hz,
            ft_drop_prob,
            ft_corrupt_prob,
            ft_delay_ms,
            ft_stall_after_s,
            ft_saturate_after_s,
            rtde_stall_after_s,
            rtde_stall_ms,
            rtde_stall_every_s,
            rtde_close_after_s,
            protective_stop_after_s,
        )

    @property
    def addresses(self) -> Dict[str, Tuple[str, int]]:
        """The bound addresses, service name → ``(host, port)``."""
        return self._core.addresses()

    def state(self) -> Dict[str, Any]:
        """The controller's newest state: ``tcp_pose`` (``[x, y, z, rx, ry, rz]`` of the TCP in
        {B}, m and rad), ``ft_raw_wrench`` (N, N·m), ``robot_mode``, ``safety_mode``,
        ``runtime_state`` and ``timestamp_s``."""
        return self._core.state()

    @property
    def running(self) -> bool:
        """Whether the servers are up."""
        return self._core.is_running()

    def close(self) -> None:
        """Stops every server and joins its threads (idempotent)."""
        self._core.close()

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        core = getattr(self, "_core", None)
        if core is not None:
            core.close()
