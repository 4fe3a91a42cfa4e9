"""MAVLink connection strings, pymavlink's forms, parsed without opening anything::

    parse_endpoint("udpin:0.0.0.0:14551")   # listen; reply to every peer heard from
    parse_endpoint("udp:0.0.0.0:14551")     # same as udpin (as in pymavlink's mavutil)
    parse_endpoint("udpout:127.0.0.1:14550")# send to HOST:PORT; receive on the ephemeral port
    parse_endpoint("tcp:127.0.0.1:5760")    # TCP client (real SITL's SERIAL0); reconnects
    parse_endpoint("tcpin:0.0.0.0:5760")    # TCP server; sends to every connected client
    parse_endpoint("/dev/ttyUSB0,57600")    # serial device, optional baud (default 115200)
    parse_endpoint("flight.tlog")           # read a pymavlink .tlog back (receive only)

An unknown form is a one-line :class:`ConfigError` listing the accepted ones. The transports
behind them are :mod:`usv_guidance.mavlink.connection`'s.
"""

from __future__ import annotations

import re
import socket
from dataclasses import dataclass
from typing import Literal

from ..errors import ConfigError

__all__ = ["Endpoint", "EndpointKind", "parse_endpoint", "free_udp_port", "ACCEPTED_FORMS",
           "DEFAULT_BAUD"]

EndpointKind = Literal["udpin", "udpout", "tcp", "tcpin", "serial", "tlog"]

ACCEPTED_FORMS = (
    "udpin:HOST:PORT, udp:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, "
    "/dev/DEVICE[,BAUD], FILE.tlog"
)

DEFAULT_BAUD = 115200
_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000)
_HOST = re.compile(r"^[A-Za-z0-9._-]*$")
_PREFIXES: dict[str, EndpointKind] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
}
# Kinds that listen may leave the host empty ("udpin::14550"), meaning every interface, and
# may use port 0 (the OS picks a free port; read it back from Transport.local_address).
_LISTENING = ("udpin", "tcpin")


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string. ``host``/``port`` for network kinds, ``device``/``baud`` for
    serial, ``device`` (the file path) for tlog; ``text`` is the original string."""

    kind: EndpointKind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    text: str = ""

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        if self.kind == "tlog":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(text: str, *, source: str = "<connection>", key: str = "url") -> Endpoint:
    """Parse a pymavlink-style connection string without opening anything; a bad one raises
    ConfigError(source, key, ...), so callers name their own parameter or file key."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(source, key, f"empty connection string (accepted: {ACCEPTED_FORMS})")
    s = text.strip()
    if s.endswith(".tlog"):
        return Endpoint("tlog", device=s, text=text)
    if s.startswith("/") or s.upper().startswith("COM"):
        return _parse_serial(s, text, source, key)
    prefix, sep, rest = s.partition(":")
    if not sep or prefix not in _PREFIXES:
        raise ConfigError(
            source, key, f"unknown connection string {text!r} (accepted: {ACCEPTED_FORMS})"
        )
    kind = _PREFIXES[prefix]
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise ConfigError(source, key, f"{text!r}: expected {prefix}:HOST:PORT")
    if not _HOST.match(host) or (not host and kind not in _LISTENING):
        raise ConfigError(source, key, f"{text!r}: bad host {host!r}, expected {prefix}:HOST:PORT")
    port = _int(port_text, text, source, key, "port")
    lowest = 0 if kind in _LISTENING else 1  # port 0 = any free port, for a listener only
    if not lowest <= port <= 65535:
        raise ConfigError(source, key, f"{text!r}: port must be {lowest}..65535, got {port}")
    return Endpoint(kind, host=host or "0.0.0.0", port=port, text=text)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` right now (the OS picks it; it may be taken again later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _parse_serial(s: str, text: str, source: str, key: str) -> Endpoint:
    device, sep, baud_text = s.partition(",")
    baud = _int(baud_text, text, source, key, "baud") if sep else DEFAULT_BAUD
    if baud not in _BAUDS:
        raise ConfigError(source, key, f"{text!r}: unsupported baud {baud} (supported: {_BAUDS})")
    return Endpoint("serial", device=device, baud=baud, text=text)


def _int(value: str, text: str, source: str, key: str, what: str) -> int:
    if not value.isdigit():
        raise ConfigError(source, key, f"{text!r}: {what} must be an integer, got {value!r}")
    return int(value)
