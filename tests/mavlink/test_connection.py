"""Connection strings (pure) and the asyncio transports over loopback, a pty and a file."""

from __future__ import annotations

import asyncio
import os
import struct

import pytest

from usv_guidance.errors import ConfigError, LinkError
from usv_guidance.mavlink.connection import open_transport
from usv_guidance.mavlink.endpoint import Endpoint, parse_endpoint


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("udpin:0.0.0.0:14551", Endpoint("udpin", "0.0.0.0", 14551)),
        ("udp:127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550)),
        ("udpin::14550", Endpoint("udpin", "0.0.0.0", 14550)),
        ("udpout:127.0.0.1:14550", Endpoint("udpout", "127.0.0.1", 14550)),
        ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", Endpoint("tcpin", "0.0.0.0", 5760)),
        ("tcp:localhost:5762", Endpoint("tcp", "localhost", 5762)),
        ("/dev/ttyUSB0,57600", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
        ("/dev/ttyACM0", Endpoint("serial", device="/dev/ttyACM0", baud=115200)),
        ("logs/run.tlog", Endpoint("tlog", device="logs/run.tlog")),
    ],
)
def test_parse_accepted_forms(text: str, expected: Endpoint) -> None:
    got = parse_endpoint(text)
    assert (got.kind, got.host, got.port, got.device, got.baud) == (
        expected.kind, expected.host, expected.port, expected.device, expected.baud
    )
    assert got.text == text


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("udpbcast:1.2.3.4:5", "accepted: udpin:HOST:PORT"),
        ("ws://127.0.0.1:5760", "accepted"),
        ("127.0.0.1:14550", "accepted"),
        ("", "empty"),
        ("udpout::14550", "bad host"),
        ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
        ("udpout:127.0.0.1:0", "1..65535"),
        ("udpin:0.0.0.0:99999", "0..65535"),
        ("udpin:0.0.0.0:abc", "port must be an integer"),
        ("/dev/ttyUSB0,fast", "baud must be an integer"),
        ("/dev/ttyUSB0,12345", "unsupported baud"),
    ],
)
def test_parse_rejects_with_one_line(text: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_endpoint(text)
    assert fragment in str(info.value) and "\n" not in str(info.value)
    assert (info.value.source, info.value.key) == ("<connection>", "url")
    # a caller names its own parameter
    with pytest.raises(ConfigError) as info:
        parse_endpoint(text, source="<api>", key="connect")
    assert (info.value.source, info.value.key) == ("<api>", "connect")


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 10))


def test_udpin_replies_to_every_peer_heard_from() -> None:
    async def go() -> None:
        server = await open_transport("udpin:127.0.0.1:0")
        port = server.local_address[1]
        a = await open_transport(f"udpout:127.0.0.1:{port}")
        b = await open_transport(f"udpout:127.0.0.1:{port}")
        server.send(b"nobody yet")  # no peer: dropped, not raised
        assert server.dropped_sends == 1
        a.send(b"from a")
        b.send(b"from b")
        assert {await server.recv(), await server.recv()} == {b"from a", b"from b"}
        assert len(server.peers) == 2
        server.send(b"to all")
        assert await a.recv() == b"to all" and await b.recv() == b"to all"
        for t in (a, b, server):
            t.close()

    run(go())


def test_close_wakes_a_pending_recv_with_link_error() -> None:
    async def go() -> None:
        t = await open_transport("udpin:127.0.0.1:0")
        pending = asyncio.ensure_future(t.recv())
        await asyncio.sleep(0)
        t.close()
        t.close()  # idempotent
        with pytest.raises(LinkError, match="closed"):
            await pending

    run(go())


def test_tcpin_server_and_tcp_client_exchange_both_ways() -> None:
    async def go() -> None:
        server = await open_transport("tcpin:127.0.0.1:0")
        port = server.local_address[1]
        client = await open_transport(f"tcp:127.0.0.1:{port}")
        client.send(b"hello")
        assert await server.recv() == b"hello"
        server.send(b"world")
        assert await client.recv() == b"world"
        client.close()
        server.close()

    run(go())


def test_tcp_client_reconnects_after_the_server_restarts() -> None:
    async def go() -> None:
        server = await open_transport("tcpin:127.0.0.1:0")
        port = server.local_address[1]
        client = await open_transport(f"tcp:127.0.0.1:{port}")
        client.send(b"one")
        assert await server.recv() == b"one"
        server.close()
        pending = asyncio.ensure_future(client.recv())
        await asyncio.sleep(0.1)
        server2 = await open_transport(f"tcpin:127.0.0.1:{port}")
        for _ in range(200):  # the client's back-off reconnect; bounded
            if server2.peers:
                break
            await asyncio.sleep(0.05)  # noqa: ASYNC110 - polling a plain attribute
        server2.send(b"two")
        assert await pending == b"two"
        client.close()
        server2.close()

    run(go())


def test_tcp_client_to_a_closed_port_is_a_link_error() -> None:
    async def go() -> None:
        probe = await open_transport("tcpin:127.0.0.1:0")
        port = probe.local_address[1]
        probe.close()
        await asyncio.sleep(0.05)
        with pytest.raises(LinkError, match="cannot open"):
            await open_transport(f"tcp:127.0.0.1:{port}")

    run(go())


def test_serial_over_a_pseudo_terminal() -> None:
    async def go() -> None:
        master, slave = os.openpty()
        t = await open_transport(f"{os.ttyname(slave)},57600")
        os.write(master, b"\xfd\x01\x02")
        assert await t.recv() == b"\xfd\x01\x02"
        t.send(b"out")
        await asyncio.sleep(0.05)
        assert os.read(master, 100) == b"out"
        t.close()
        os.close(master)
        os.close(slave)

    run(go())


def test_serial_hang_up_is_noticed_once_and_the_device_reopened(tmp_path) -> None:
    """The far end of the tty hangs up (a pty's master closes: reads give end of file forever,
    and the fd stays readable), then the device comes back under the same name (a USB adapter
    re-enumerated; here a symlink, as /dev/serial/by-id/ is): the transport stops reading the
    dead fd instead of spinning on it, keeps recv() waiting, and reopens the path."""
    from usv_guidance.mavlink.connection import _SerialTransport

    async def go() -> None:
        master, slave = os.openpty()
        dev = tmp_path / "ttyUSB-by-id"
        dev.symlink_to(os.ttyname(slave))
        t = await open_transport(f"{dev},57600")
        assert isinstance(t, _SerialTransport)
        t.backoff_first_s = t.backoff_max_s = 0.05
        pending = asyncio.ensure_future(t.recv())
        os.write(master, b"one")
        assert await asyncio.wait_for(pending, 2) == b"one"
        pending = asyncio.ensure_future(t.recv())
        os.close(master)
        os.close(slave)
        dev.unlink()
        await asyncio.sleep(0.4)  # unplugged: nothing at the path; recv() keeps waiting
        assert t.hangups == 1 and t.peers == [] and not pending.done()
        assert 2 <= t.reopen_attempts <= 20  # back-off, not a busy loop
        t.send(b"lost")  # nowhere to go: dropped and counted, never raised
        assert t.dropped_sends == 1
        master2, slave2 = os.openpty()  # plugged in again
        dev.symlink_to(os.ttyname(slave2))
        for _ in range(100):
            if t.reconnects:
                break
            await asyncio.sleep(0.02)
        assert t.reconnects == 1 and t.peers == [str(dev)]
        os.write(master2, b"two")
        assert await asyncio.wait_for(pending, 2) == b"two"
        t.send(b"out")
        await asyncio.sleep(0.05)
        assert os.read(master2, 100) == b"out"
        t.close()
        os.close(master2)
        os.close(slave2)

    run(go())


def test_serial_closed_while_reopening_ends_recv() -> None:
    async def go() -> None:
        master, slave = os.openpty()
        t = await open_transport(os.ttyname(slave))
        pending = asyncio.ensure_future(t.recv())
        os.close(master)
        await asyncio.sleep(0.05)
        assert t.hangups == 1
        t.close()
        with pytest.raises(LinkError, match="closed"):
            await asyncio.wait_for(pending, 1)
        os.close(slave)

    run(go())


def test_tlog_is_read_back_packet_by_packet(tmp_path) -> None:
    from usv_guidance.mavlink.codec import MavlinkCodec

    ap = MavlinkCodec(1, 1)
    pkts = [
        ap.encode(ap.mav.heartbeat_encode(11, 3, 137, mode, 4)) for mode in (4, 15, 10)
    ]
    path = tmp_path / "x.tlog"
    path.write_bytes(b"".join(struct.pack(">Q", 1000 * i) + p for i, p in enumerate(pkts)))

    async def go() -> list[int]:
        t = await open_transport(str(path))
        reader = MavlinkCodec(255, 190)
        modes = []
        with pytest.raises(LinkError, match="end of log"):
            while True:
                modes += [m.custom_mode for m in reader.receive_data(await t.recv())]
        return modes

    assert run(go()) == [4, 15, 10]
