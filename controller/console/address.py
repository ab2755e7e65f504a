"""Where the console listens: ``[HOST:]PORT``, loopback unless asked, and the access token."""

from __future__ import annotations

import ipaddress
import secrets
import socket
from dataclasses import dataclass

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


@dataclass(frozen=True)
class ListenAddress:
    """A host and port to serve the console on (port 0: the system picks a free one)."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT

    @property
    def is_loopback(self) -> bool:
        """Whether only this machine can reach the address."""
        return is_loopback(self.host)


def parse_address(text: str) -> ListenAddress:
    """Parse ``PORT``, ``HOST:PORT`` or ``[IPv6]:PORT``.

    Raises
    ------
    ValueError
        When the port is not a number in 0..65535 or the host is empty.
    """
    text = text.strip()
    host, port_text = DEFAULT_HOST, text
    if text.startswith("["):
        inner, _, rest = text[1:].partition("]")
        host, port_text = inner, rest.removeprefix(":")
    elif ":" in text:
        host, _, port_text = text.rpartition(":")
    if not host:
        raise ValueError(f"no host before the port in {text!r}; give HOST:PORT or PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(
            f"the port in {text!r} is not a number; give [HOST:]PORT, e.g. 8765 or 127.0.0.1:0"
        ) from None
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} is outside 0..65535")
    return ListenAddress(host, port)


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (``localhost``, 127.0.0.0/8, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(
                ipaddress.ip_address(info[4][0]).is_loopback
                for info in socket.getaddrinfo(host, None)
            )
        except (OSError, ValueError):
            return False


def check_exposure(address: ListenAddress, allow_remote: bool) -> str | None:
    """The access token a non-loopback address needs (None on loopback).

    Raises
    ------
    ValueError
        When the address is reachable from other machines and ``allow_remote`` is not set:
        the console can pause and abort the scan, so exposing it must be asked for.
    """
    if address.is_loopback:
        return None
    if not allow_remote:
        raise ValueError(
            f"{address.host} is reachable from other machines, and the console can abort the "
            "scan; add --ui-remote (run) or --remote (ui) to serve it there with an access "
            "token, or listen on 127.0.0.1"
        )
    return secrets.token_urlsafe(18)
