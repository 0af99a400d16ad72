"""Shared by the transport tests: a link test against an echo peer the test itself starts."""

from __future__ import annotations

from bench.transports import open_transport
from bench.faults.injector import FaultyTransport
from bench.transports.linktest import EchoPeer, run_link_test


def echo_link_test(transport: str, peer_options: dict, n: int, *, send: dict | None = None,
                   recv: dict | None = None, seed: int = 0, **run_options) -> dict:
    """``run_link_test`` of ``n`` frames against an echo peer over ``transport`` (started for the
    call and stopped after it); with ``send``/``recv`` faults the bench end is a FaultyTransport."""
    with EchoPeer(transport, peer_options) as peer:
        t = open_transport(transport, role="bench", options=peer.bench)
        if send or recv:
            t = FaultyTransport(t, send=send, recv=recv, seed=seed)
        try:
            return run_link_test(t, n, **run_options)
        finally:
            t.close()
