"""A warning when a socket the project binds can be reached from other machines.

The command publisher (``retarget teleop --publish tcp://*:5556``), a ZeroMQ source that
binds, and the viewer's web server (``--host``) listen on the address they are given. A
loopback address (``127.0.0.1``, ``::1``, ``localhost``, the ``lo`` interface) keeps them on
this machine; anything else (``*``, ``0.0.0.0``, a LAN address, an interface name, a host
name) lets any machine that can reach this one connect, read the commands or send frames.
That is allowed, but never silent: :func:`warn_if_exposed` prints one line on stderr naming
the address.
"""

from __future__ import annotations

import ipaddress
import sys
from typing import TextIO

#: host names and ZeroMQ interface names that stay on this machine
LOOPBACK_NAMES = frozenset({"localhost", "lo", "ip6-localhost", "ip6-loopback"})
#: ZeroMQ transports that never leave the machine
LOCAL_TRANSPORTS = frozenset({"ipc", "inproc"})


def address_host(address: str) -> str | None:
    """The host part of a bind address: ``tcp://HOST:PORT`` (also ``ws://``, ``[v6]``
    brackets removed), a bare ``HOST`` or ``HOST:PORT``; None for a transport that stays on
    this machine (``ipc://``, ``inproc://``)."""
    transport, sep, rest = address.partition("://")
    if not sep:
        transport, rest = "", address
    if transport.lower() in LOCAL_TRANSPORTS:
        return None
    rest = rest.split("/", 1)[0]
    if rest.startswith("["):
        return rest[1:].partition("]")[0]
    if rest.count(":") == 1 or (sep and ":" in rest):
        return rest.rpartition(":")[0]
    return rest


def is_loopback(host: str) -> bool:
    """True for a host that only this machine can reach (``127.0.0.0/8``, ``::1``,
    ``localhost``, ``lo``); False for every other address, a wildcard (``*``, ``0.0.0.0``,
    ``::``, empty), an interface or a host name."""
    name = host.strip().lower()
    if name in LOOPBACK_NAMES:
        return True
    try:
        ip = ipaddress.ip_address(name.partition("%")[0])
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped.is_loopback
    return ip.is_loopback


def warn_if_exposed(address: str, what: str, stream: TextIO | None = None) -> bool:
    """Print one warning line on ``stream`` (default: stderr) when ``address`` (a ZeroMQ
    address or a host) is not a loopback address, naming ``what`` binds it and the address;
    returns whether it warned. Call it once, when the socket is bound."""
    host = address_host(address)
    if host is None or is_loopback(host):
        return False
    out = sys.stderr if stream is None else stream
    print(
        f"warning: {what} binds {address}, which is not a loopback address: other machines "
        "can connect to it (bind 127.0.0.1 to keep it on this machine)",
        file=out,
        flush=True,
    )
    return True
