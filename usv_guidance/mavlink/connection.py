"""The asyncio transports behind MAVLink connection strings (parsed in
:mod:`usv_guidance.mavlink.endpoint`, pymavlink's forms).

Transports (``await open_transport(endpoint)``) all have the same small surface:

* ``await t.recv() -> bytes`` — the next chunk of bytes (a datagram, a TCP read, a serial
  read, one tlog packet). Raises :class:`LinkError` once the transport is closed, or at the end
  of a tlog. A TCP client that loses its server reconnects inside ``recv`` with capped,
  jittered exponential back-off.
* ``t.send(data: bytes) -> None`` — never blocks or awaits. Bytes that cannot go out now (no
  peer yet, a full socket buffer past ``max_buffer`` bytes, a reconnecting TCP link) are
  dropped and counted in ``t.dropped_sends``: MAVLink is a lossy stream and a stale setpoint is
  worse than none.
* ``t.close() -> None`` — idempotent; wakes a pending ``recv``. Transports are also async
  context managers.
* ``t.endpoint``, ``t.peers`` (addresses heard from / connected), ``t.local_address``.

Serial uses termios on a raw, non-blocking file descriptor watched by ``loop.add_reader`` (no
pyserial), so it works on Linux and macOS ttys and pseudo-terminals. A serial link that hangs
up (end of file, a read error) is reopened with the TCP client's back-off, as a re-enumerated
USB adapter needs; ``recv`` waits meanwhile.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import random
from collections import deque
from pathlib import Path
from typing import Protocol

from ..errors import LinkError
from .codec import packet_length
from .endpoint import Endpoint, parse_endpoint

__all__ = ["Transport", "open_transport"]

log = logging.getLogger(__name__)

# ====================================================================== transports
class Transport(Protocol):
    """What the service and the mock need from a byte link."""

    endpoint: Endpoint
    dropped_sends: int

    async def recv(self) -> bytes: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...

    @property
    def peers(self) -> list[object]: ...

    @property
    def local_address(self) -> tuple[str, int] | None: ...


async def open_transport(endpoint: Endpoint | str, *, connect_timeout_s: float = 5.0) -> Transport:
    """Open the transport for ``endpoint``; failures are :class:`LinkError` naming it."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    opener = _OPENERS[ep.kind]
    try:
        return await asyncio.wait_for(opener(ep), connect_timeout_s)
    except TimeoutError:
        raise LinkError(f"{ep}: no connection within {connect_timeout_s} s") from None
    except OSError as exc:
        raise LinkError(f"{ep}: cannot open: {exc.strerror or exc}") from None


_CLOSED = object()  # queue sentinel that wakes a pending recv() on close()


class _QueueTransport:
    """Shared plumbing: received chunks go through a bounded deque plus an event."""

    max_queue = 4096  # chunks buffered before the oldest is dropped (receiver too slow)
    max_buffer = 64 * 1024  # bytes a stream socket may hold unsent before sends are dropped
    # reconnect back-off of the links that reconnect (TCP client, serial): capped, jittered
    backoff_first_s = 0.2
    backoff_max_s = 5.0

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.dropped_sends = 0
        self.dropped_receives = 0
        self._chunks: deque[object] = deque()
        self._ready = asyncio.Event()
        self._closed = False

    def _push(self, chunk: object) -> None:
        if len(self._chunks) >= self.max_queue:
            self._chunks.popleft()
            self.dropped_receives += 1
        self._chunks.append(chunk)
        self._ready.set()

    async def recv(self) -> bytes:
        while True:
            if self._chunks:
                chunk = self._chunks.popleft()
                if chunk is _CLOSED:
                    self._chunks.appendleft(_CLOSED)
                    raise LinkError(f"{self.endpoint}: closed")
                return chunk  # type: ignore[return-value]
            if self._closed:
                raise LinkError(f"{self.endpoint}: closed")
            self._ready.clear()
            await self._ready.wait()

    def _mark_closed(self) -> bool:
        if self._closed:
            return False
        self._closed = True
        self._push(_CLOSED)
        return True

    async def _sleep_or_close(self, seconds: float) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._ready.wait(), seconds)

    def _next_backoff(self, delay: float) -> tuple[float, float]:
        """(seconds to wait now, the next delay): jittered, doubling up to backoff_max_s."""
        return delay * random.uniform(0.5, 1.5), min(delay * 2, self.backoff_max_s)

    async def __aenter__(self) -> _QueueTransport:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()  # type: ignore[attr-defined]


# ---------------------------------------------------------------------- UDP
class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, owner: _UdpTransport) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.owner._heard(addr)
        self.owner._push(data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the peer is not up yet: expected, not fatal.
        log.debug("%s: %s", self.owner.endpoint, exc)


class _UdpTransport(_QueueTransport):
    max_peers = 16  # udpin remembers this many recent peers (a GCS, a router, a companion)

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._sock: asyncio.DatagramTransport | None = None
        self._peers: list[tuple[str, int]] = []
        if endpoint.kind == "udpout":
            self._peers.append((endpoint.host, endpoint.port))

    def _heard(self, addr: tuple[str, int]) -> None:
        if self.endpoint.kind != "udpin":
            return
        addr = (addr[0], addr[1])
        if addr in self._peers:
            return
        self._peers.append(addr)
        if len(self._peers) > self.max_peers:
            self._peers.pop(0)

    @property
    def peers(self) -> list[object]:
        return list(self._peers)

    @property
    def local_address(self) -> tuple[str, int] | None:
        return _sockname(self._sock)

    def send(self, data: bytes) -> None:
        if self._closed or self._sock is None or not self._peers:
            self.dropped_sends += 1
            return
        for addr in self._peers:
            try:
                self._sock.sendto(data, addr)
            except OSError:
                self.dropped_sends += 1

    def close(self) -> None:
        if self._mark_closed() and self._sock is not None:
            self._sock.close()


def _sockname(handle: asyncio.BaseTransport | asyncio.StreamWriter | None
              ) -> tuple[str, int] | None:
    """The (host, port) a transport or stream is bound to, None before it is open."""
    name = handle.get_extra_info("sockname") if handle is not None else None
    return (name[0], name[1]) if name else None


async def _open_udp(ep: Endpoint) -> Transport:
    loop = asyncio.get_running_loop()
    t = _UdpTransport(ep)
    if ep.kind == "udpin":
        sock, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(t), local_addr=(ep.host, ep.port)
        )
    else:
        # Unconnected socket on an ephemeral port so replies from any address are received.
        sock, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(t), local_addr=("0.0.0.0", 0)
        )
    t._sock = sock
    return t


# ---------------------------------------------------------------------- TCP
class _TcpClient(_QueueTransport):
    """A TCP client that reconnects (capped, jittered exponential back-off) inside recv()."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None
        self.reconnects = 0

    async def _connect(self) -> None:
        self._reader, self._writer = await asyncio.open_connection(
            self.endpoint.host, self.endpoint.port
        )

    @property
    def peers(self) -> list[object]:
        return [(self.endpoint.host, self.endpoint.port)] if self._writer else []

    @property
    def local_address(self) -> tuple[str, int] | None:
        return _sockname(self._writer)

    async def recv(self) -> bytes:
        delay = self.backoff_first_s
        while not self._closed:
            if self._reader is not None:
                data = await self._read_or_close()
                if data:
                    return data
                self._drop_connection()
            if self._closed:
                break
            try:
                await self._connect()
                self.reconnects += 1
                delay = self.backoff_first_s
            except OSError:
                wait, delay = self._next_backoff(delay)
                await self._sleep_or_close(wait)
        raise LinkError(f"{self.endpoint}: closed")

    async def _read_or_close(self) -> bytes:
        assert self._reader is not None
        read = asyncio.ensure_future(self._reader.read(65536))
        closed = asyncio.ensure_future(self._ready.wait())
        try:
            done, _ = await asyncio.wait({read, closed}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            closed.cancel()
            if not read.done():
                read.cancel()
        if read not in done or self._closed:
            return b""
        try:
            return read.result()
        except OSError:
            return b""

    def _drop_connection(self) -> None:
        if self._writer is not None:
            self._writer.close()
        self._reader = self._writer = None

    def send(self, data: bytes) -> None:
        w = self._writer
        if self._closed or w is None or w.is_closing():
            self.dropped_sends += 1
            return
        if w.transport.get_write_buffer_size() > self.max_buffer:
            self.dropped_sends += 1
            return
        w.write(data)

    def close(self) -> None:
        if self._mark_closed():
            self._drop_connection()


async def _open_tcp(ep: Endpoint) -> Transport:
    t = _TcpClient(ep)
    await t._connect()
    return t


class _TcpServer(_QueueTransport):
    """A TCP server: every connected client's bytes are received; sends go to all of them."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._server: asyncio.Server | None = None
        self._clients: list[asyncio.StreamWriter] = []

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._clients.append(writer)
        try:
            while not self._closed:
                data = await reader.read(65536)
                if not data:
                    break
                self._push(data)
        except OSError:
            pass
        finally:
            if writer in self._clients:
                self._clients.remove(writer)
            writer.close()

    @property
    def peers(self) -> list[object]:
        return [w.get_extra_info("peername") for w in self._clients]

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._server is None or not self._server.sockets:
            return None
        name = self._server.sockets[0].getsockname()
        return (name[0], name[1])

    def send(self, data: bytes) -> None:
        if self._closed or not self._clients:
            self.dropped_sends += 1
            return
        for w in list(self._clients):
            if w.is_closing() or w.transport.get_write_buffer_size() > self.max_buffer:
                self.dropped_sends += 1
                continue
            w.write(data)

    def close(self) -> None:
        if self._mark_closed():
            for w in self._clients:
                w.close()
            self._clients.clear()
            if self._server is not None:
                self._server.close()


async def _open_tcpin(ep: Endpoint) -> Transport:
    t = _TcpServer(ep)
    t._server = await asyncio.start_server(t._client, ep.host, ep.port)
    return t


# ---------------------------------------------------------------------- serial
class _SerialTransport(_QueueTransport):
    """A raw tty: non-blocking fd, reads via loop.add_reader, unsent bytes via add_writer.

    A hang-up (end of file: the other end of a pseudo-terminal closed; or a read error: a USB
    adapter unplugged) closes the fd, so a dead tty that reads as always-ready cannot spin the
    loop, and the device path is reopened with the TCP client's back-off until it is there
    again (a re-enumerated adapter; name it by /dev/serial/by-id/... so it keeps its name).
    """

    def __init__(self, endpoint: Endpoint, fd: int) -> None:
        super().__init__(endpoint)
        self._fd: int | None = fd
        self._out = bytearray()
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(fd, self._readable)
        self._reopening: asyncio.Task[None] | None = None
        self.hangups = 0
        self.reconnects = 0
        self.reopen_attempts = 0

    def _readable(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            self._hang_up(f"read failed: {exc.strerror or exc}")
            return
        if data:
            self._push(data)
        else:
            self._hang_up("end of file (the other end hung up)")

    def _hang_up(self, why: str) -> None:
        self.hangups += 1
        log.warning("%s: %s; reopening it with back-off", self.endpoint, why)
        self._drop_fd()
        self._reopening = self._loop.create_task(self._reopen())

    def _drop_fd(self) -> None:
        if self._fd is None:
            return
        self._loop.remove_reader(self._fd)
        self._loop.remove_writer(self._fd)
        with contextlib.suppress(OSError):
            os.close(self._fd)
        self._fd = None
        self._out.clear()

    async def _reopen(self) -> None:
        delay = self.backoff_first_s
        while not self._closed:
            wait, delay = self._next_backoff(delay)
            await self._sleep_or_close(wait)
            if self._closed:
                return
            self.reopen_attempts += 1
            try:
                fd = _open_tty(self.endpoint)
            except (OSError, LinkError):
                continue
            self._fd = fd
            self._loop.add_reader(fd, self._readable)
            self.reconnects += 1
            log.warning("%s: reopened", self.endpoint)
            return

    def _writable(self) -> None:
        if self._fd is None:
            return
        try:
            n = os.write(self._fd, self._out)
        except BlockingIOError:
            return
        except OSError:
            self.dropped_sends += 1
            self._out.clear()
            n = 0
        del self._out[:n]
        if not self._out:
            self._loop.remove_writer(self._fd)

    @property
    def peers(self) -> list[object]:
        return [self.endpoint.device] if self._fd is not None else []

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None

    def send(self, data: bytes) -> None:
        if self._closed or self._fd is None:
            self.dropped_sends += 1
            return
        if len(self._out) + len(data) > self.max_buffer:
            self.dropped_sends += 1
            return
        had_backlog = bool(self._out)
        self._out += data
        if not had_backlog:
            self._writable()
            if self._out and self._fd is not None:
                self._loop.add_writer(self._fd, self._writable)

    def close(self) -> None:
        if self._mark_closed():
            self._drop_fd()
            if self._reopening is not None:
                self._reopening.cancel()


def _open_tty(ep: Endpoint) -> int:
    """The device opened raw, non-blocking, at ``ep.baud``; LinkError if it is not a tty."""
    import termios  # POSIX only; imported here so parse_endpoint works everywhere
    import tty

    fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        speed = getattr(termios, f"B{ep.baud}", None)
        if speed is not None:
            attrs[4] = attrs[5] = speed
        attrs[2] |= termios.CLOCAL | termios.CREAD
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except termios.error as exc:
        os.close(fd)
        raise LinkError(f"{ep}: not a serial device: {exc}") from None
    except BaseException:
        os.close(fd)
        raise
    return fd


async def _open_serial(ep: Endpoint) -> Transport:
    return _SerialTransport(ep, _open_tty(ep))


# ---------------------------------------------------------------------- tlog (read back)
class _TlogTransport(_QueueTransport):
    """Replays a .tlog's packets (8-byte big-endian usec timestamp + packet), as fast as read."""

    def __init__(self, endpoint: Endpoint, data: bytes) -> None:
        super().__init__(endpoint)
        self._data = data
        self._pos = 0

    async def recv(self) -> bytes:
        if self._closed or self._pos + 8 >= len(self._data):
            raise LinkError(f"{self.endpoint}: end of log")
        start = self._pos + 8
        # One packet by its header's length; a byte that starts none goes over alone, for
        # the codec to count as garbage.
        chunk = self._data[start : start + max(packet_length(self._data, start), 1)]
        self._pos = start + len(chunk)
        await asyncio.sleep(0)  # let other tasks run between packets
        return chunk

    @property
    def peers(self) -> list[object]:
        return []

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None

    def send(self, data: bytes) -> None:
        self.dropped_sends += 1

    def close(self) -> None:
        self._mark_closed()


async def _open_tlog(ep: Endpoint) -> Transport:
    data = await asyncio.to_thread(Path(ep.device).read_bytes)
    return _TlogTransport(ep, data)


_OPENERS = {
    "udpin": _open_udp,
    "udpout": _open_udp,
    "tcp": _open_tcp,
    "tcpin": _open_tcpin,
    "serial": _open_serial,
    "tlog": _open_tlog,
}
