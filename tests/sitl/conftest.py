"""Fixtures for the emulator tests."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from sitl_gcs import Gcs

from sitl import Emulator, EmulatorConfig, free_udp_ports


@pytest.fixture
def emu_factory() -> Iterator[Callable[..., tuple[Emulator, list[Gcs]]]]:
    """Start emulators and ground stations; everything is stopped after the test."""
    started: list[Emulator] = []
    clients: list[Gcs] = []

    def make(
        n: int = 1, flavor: str = "px4", gcs: int = 1, **kw: Any
    ) -> tuple[Emulator, list[Gcs]]:
        if "shared_port" in kw and kw["shared_port"] is None:
            kw.pop("shared_port")
        if "shared_port" not in kw and "tcp_base_port" not in kw:
            kw.setdefault("base_port", free_udp_ports(n)[0])
        cfg = EmulatorConfig(n_vehicles=n, flavor=flavor, **kw)
        emu = Emulator(cfg)
        gs = [Gcs(p) for p in emu.ports[:gcs]]
        clients.extend(gs)
        emu.start()
        started.append(emu)
        for g in gs:  # a udpin client answers the address it last heard from
            g.recv(0.0)
            g.wait("HEARTBEAT", timeout=3.0)
        return emu, gs

    yield make
    for c in clients:
        c.close()
    for e in started:
        e.stop()
