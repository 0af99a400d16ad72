"""Transport faults as the link wrapper's parameters: what one end applies in one direction.

``transport_faults()`` turns parsed faults into the five parameters (the transport kinds' names);
``LinkFaults`` holds them, checked by the schema's own rules; ``link_faults()`` gives an end its
(send, receive) pair from its role, through the schema's one role-to-direction table.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Union

from bench.faults.schema import (BYTE_KINDS, LINK, ROLE_DIRECTIONS, TRANSPORT_KINDS,
                                 TRANSPORT_VALUE_FIELD, TRANSPORTS, Fault, FaultSpecError,
                                 probability_problem, seconds_problem)


@dataclass(frozen=True)
class LinkFaults:
    """One direction's parameters, SI units, 0 = off (names = the transport fault kinds)."""

    drop_messages: float = 0.0  # probability per frame
    corrupt_bytes: float = 0.0  # probability per wire byte
    drop_bytes: float = 0.0  # probability per wire byte
    latency: float = 0.0  # s
    jitter: float = 0.0  # s, standard deviation

    def __post_init__(self) -> None:
        for name in PARAMETERS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                raise FaultSpecError(f"fault {name}: must be a number, got {v!r}")
            check = probability_problem if TRANSPORT_VALUE_FIELD[name] == "probability" \
                else seconds_problem
            if msg := check(v):
                raise FaultSpecError(f"fault {name}: {msg}")

    @classmethod
    def of(cls, spec: Union["LinkFaults", Mapping[str, Any], None]) -> "LinkFaults":
        if spec is None:
            return cls()
        if isinstance(spec, LinkFaults):
            return spec
        unknown = set(spec) - set(PARAMETERS)
        if unknown:
            raise FaultSpecError(f"unknown transport fault(s) {', '.join(sorted(unknown))}; "
                                 f"kinds: {', '.join(PARAMETERS)}")
        return cls(**{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                      for k, v in spec.items()})

    @property
    def bytes(self) -> bool:
        return any(getattr(self, k) > 0 for k in BYTE_KINDS)

    def __bool__(self) -> bool:
        return any(getattr(self, k) > 0 for k in PARAMETERS)


PARAMETERS = tuple(f.name for f in dataclasses.fields(LinkFaults))
assert set(PARAMETERS) == set(TRANSPORT_KINDS)  # one parameter per transport fault kind


def transport_faults(faults, transport: Optional[str] = None, t: Optional[float] = None,
                     direction: Optional[str] = None) -> dict[str, float]:
    """The transport-level faults as wrapper parameters (a dict of PARAMETERS; 0 where absent).

    `transport` keeps the faults aimed at it (or at "link"); `t` keeps those active at bench
    time t; `direction` ("sensors" | "actuators") keeps those for that direction (or "both").
    Several faults of one kind combine: probabilities as independent events, latencies add,
    jitters add in quadrature.
    """
    out = dict.fromkeys(PARAMETERS, 0.0)
    if transport is not None and transport not in TRANSPORTS:
        raise ValueError(f"unknown transport {transport!r}; expected one of "
                         f"{', '.join(TRANSPORTS)}")
    if direction is not None and direction not in ROLE_DIRECTIONS["bench"]:
        raise ValueError(f"direction must be one of {', '.join(ROLE_DIRECTIONS['bench'])}, "
                         f"got {direction!r}")
    for f in faults:
        if f.layer != "transport":
            continue
        if transport is not None and f.target not in (transport, LINK):
            continue
        if t is not None and not f.active(t):
            continue
        if direction is not None and f["direction"] not in (direction, "both"):
            continue
        value = f[TRANSPORT_VALUE_FIELD[f.kind]]
        if f.kind == "latency":
            out["latency"] += value
        elif f.kind == "jitter":
            out["jitter"] = math.hypot(out["jitter"], value)
        else:
            q = out[f.kind]  # independent events; exact for a single fault
            out[f.kind] = value if q == 0 else 1.0 - (1.0 - q) * (1.0 - value)
    return out


def link_faults(faults, transport: str, role: str, t: Optional[float] = None
                ) -> tuple[LinkFaults, LinkFaults]:
    """(send, receive) parameters for the end playing ``role`` on ``transport``."""
    sends, receives = ROLE_DIRECTIONS[role]
    return (LinkFaults.of(transport_faults(faults, transport, t, sends)),
            LinkFaults.of(transport_faults(faults, transport, t, receives)))


def check_byte_faults(faults: list[Fault], transport: str,
                      label: Optional[Callable[[Fault], str]] = None) -> None:
    """Byte faults need a transport whose frames travel as bytes (FaultSpecError naming the
    fault as ``label(fault)``, by default ``faults[i]``)."""
    from bench.transports.options import BYTE_TRANSPORTS

    if transport in BYTE_TRANSPORTS:
        return
    for f in faults:
        if f.kind in BYTE_KINDS and f.target in (transport, LINK):
            where = label(f) if label else f"faults[{f.index}]"
            raise FaultSpecError(
                f"{where}: a {f.kind} fault needs a byte transport "
                f"({', '.join(BYTE_TRANSPORTS)}); {transport} cannot take it (a CAN controller "
                "drops a damaged frame itself: use drop_messages)")


def always_on(faults: list[Fault]) -> bool:
    """Every fault acts for the whole run (start 0, no end): parameters fixed once."""
    return all(f.start == 0 and math.isinf(f.duration) for f in faults)
