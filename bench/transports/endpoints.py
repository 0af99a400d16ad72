"""Zenoh's endpoints and keys: the loopback rule (no endpoint on all interfaces), what a key
chunk may hold, the defaults and a free loopback port, known without the option tables
(bench.transports.options builds a dataclass per transport: a fifth of the `zenoh` rung's host
start, which needs none of them)."""

from __future__ import annotations

from typing import Optional

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ZENOH_KEY_ROOT = "brachiator"  # first chunk of every zenoh key (docs/transports.md)


def endpoint_host(v: str) -> Optional[str]:
    """The host of a Zenoh endpoint `proto/host:port[#...]` (brackets stripped), or None."""
    _, sep, rest = v.partition("/")
    if not sep:
        return None
    rest = rest.split("#", 1)[0].split("?", 1)[0]
    if rest.startswith("["):
        host, _, _ = rest[1:].partition("]")
        return host
    host, _, _ = rest.rpartition(":")
    return host if host or ":" in rest else rest


def is_all_interfaces(host: str) -> bool:
    """True for every spelling of "any address": 0.0.0.0, 0, ::, ::0, ::ffff:0.0.0.0, ..."""
    import ipaddress
    import socket
    if host == "":
        return True
    try:
        ip = ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        try:   # the legacy IPv4 forms the resolver also takes ("0", "0.0", "127.1")
            ip = ipaddress.IPv4Address(socket.inet_aton(host))
        except OSError:
            return False   # a host name: resolved by Zenoh, never "any"
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_unspecified or bool(mapped and mapped.is_unspecified)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 free now (for an endpoint the bench chooses)."""
    import socket   # (not at import: a run that opens no socket never loads it)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def key_chunk_error(v: str) -> Optional[str]:
    """Why `v` cannot be one chunk of a key (a bench id), or None."""
    if not v or any(c in v for c in "/*$#? "):
        return "must be one key chunk (no / * $ # ? or spaces)"
    return None


def loopback_endpoint_error(v: str) -> Optional[str]:
    """Why `v` is not an endpoint the bench may use (None: it is)."""
    host = endpoint_host(v)
    if host is None:
        return f"expected PROTOCOL/HOST:PORT such as {DEFAULT_ENDPOINT}"
    if is_all_interfaces(host):
        return "refusing an endpoint on all interfaces; give an explicit address such as " \
               f"{DEFAULT_ENDPOINT}"
    return None
