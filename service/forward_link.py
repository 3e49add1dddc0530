"""The hop between processes (``--workers N``): a REST request forwarded to its warehouse's owner.

The owner proxy (``service/ownership.py``) of a process that does not own a warehouse sends
the request, as HTTP/1.1, over a kept-alive loopback connection (:class:`Upstream`) to the
owner's :class:`LinkServer`, which hands it to the owner's app and writes the answer back.
Only the processes of one service talk over it, so both ends are lean: the owner reads the
request head and a body of the stated length and calls the app (the one every request
reaches: key check, limits, errors), with no general HTTP server's parsing, keep-alive timers
or flow control in between. With a second uvicorn server there the hop cost 1.2 ms of CPU per
request, with the link 0.1 ms (BENCHMARKS.md, "Warehouse affinity").

A request the link cannot read (not the proxy's) closes its connection; the proxy then serves
the request where it arrived, which is always safe (``service/ownership.py``).
"""

from __future__ import annotations

import asyncio
import http
import logging
import socket
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any
from urllib.parse import unquote

log = logging.getLogger("olsf.service")

#: the ASGI types, for the link here and the owner proxy (service/ownership.py)
Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

#: what the link writes itself
_FRAMING = frozenset({b"content-length", b"transfer-encoding", b"connection"})


def parse_head(head: bytes) -> tuple[bytes, list[tuple[bytes, bytes]]]:
    """An HTTP/1.1 head as read up to its blank line: its first line (the request's or the
    status line) and its headers, names lower-cased, in order (both ends of the link read one)."""
    lines = head.removesuffix(b"\r\n\r\n").split(b"\r\n")
    headers = []
    for line in lines[1:]:
        name, _, value = line.partition(b":")
        headers.append((name.strip().lower(), value.strip()))
    return lines[0], headers


class LinkServer:
    """The owner's end: requests forwarded by the other processes, answered by ``app``.

    ``max_body_bytes``: a larger body closes the connection (the proxy forwards none: it
    answers those itself). ``close`` stops taking connections and waits for the requests in
    flight, so that a drained owner answers what it was sent before it hands over."""

    def __init__(self, app: ASGIApp, sock: socket.socket, *, max_body_bytes: int) -> None:
        self.app = app
        self.sock = sock
        self.max_body_bytes = max_body_bytes
        self._server: asyncio.Server | None = None
        self._connections: dict[asyncio.Task[None], asyncio.StreamWriter] = {}
        self._in_flight = 0
        self._idle: asyncio.Event | None = None

    @property
    def address(self) -> str:
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}"

    async def start(self) -> None:
        self._idle = asyncio.Event()
        self._idle.set()
        self._server = await asyncio.start_server(self._connection, sock=self.sock)

    async def close(self) -> None:
        if self._server is None:
            return
        self._server.close()
        assert self._idle is not None
        await self._idle.wait()
        for writer in self._connections.values():
            writer.close()  # (each waits for its next request: it reads the end, and returns)
        await asyncio.gather(*self._connections, return_exceptions=True)

    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._connections[task] = writer
        try:
            while True:
                try:
                    head = await reader.readuntil(b"\r\n\r\n")
                except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, ConnectionError):
                    return  # closed by the other end, or not a head the proxy writes
                assert self._idle is not None
                self._in_flight += 1
                self._idle.clear()
                try:
                    if not await self._request(head, reader, writer):
                        return
                finally:
                    self._in_flight -= 1
                    if self._in_flight == 0:
                        self._idle.set()
        finally:
            del self._connections[task]
            writer.close()

    async def _request(self, head: bytes, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> bool:
        """One request answered; False: the connection is to be closed."""
        first, headers = parse_head(head)
        try:
            method, target, _ = first.split(b" ", 2)
            length = int(dict(headers).get(b"content-length", b"0"))
            if not 0 <= length <= self.max_body_bytes:
                return False
            body = await reader.readexactly(length)
            raw_path, _, query = target.partition(b"?")
            path = unquote(raw_path.decode("ascii"))
        except (ValueError, UnicodeDecodeError, asyncio.IncompleteReadError, ConnectionError):
            return False
        scope = {
            "type": "http",
            "asgi": {"version": "3.0", "spec_version": "2.4"},
            "http_version": "1.1",
            "method": method.decode("ascii"),
            "scheme": "http",
            "path": path,
            "raw_path": raw_path,
            "query_string": query,
            "root_path": "",
            "headers": headers,
            "client": writer.get_extra_info("peername"),
            "server": writer.get_extra_info("sockname"),
            "state": {},
        }
        answer = await _call(self.app, scope, body)
        if answer is None:
            return False
        writer.write(answer)
        await writer.drain()
        return True


async def _call(app: ASGIApp, scope: Scope, body: bytes) -> bytes | None:
    """The app's answer as HTTP/1.1 bytes (``None``: it failed midway, after it began to answer)."""
    start: Message | None = None
    chunks: list[bytes] = []
    done = asyncio.Event()
    given = False

    async def receive() -> Message:
        nonlocal given
        if not given:
            given = True
            return {"type": "http.request", "body": body, "more_body": False}
        await done.wait()  # (what listens for a disconnect hears one once the answer is complete)
        return {"type": "http.disconnect"}

    async def send(message: Message) -> None:
        nonlocal start
        if message["type"] == "http.response.start":
            start = message
        elif message["type"] == "http.response.body":
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                done.set()

    try:
        await app(scope, receive, send)
    except Exception:
        log.exception("a forwarded request failed")
        if start is not None:
            return None
        start, chunks = {"status": 500, "headers": [(b"content-type", b"text/plain")]}, [b"Internal Server Error"]
    finally:
        done.set()
    if start is None:
        return None
    status = int(start["status"])
    content = b"".join(chunks)
    try:
        reason = http.HTTPStatus(status).phrase.encode()
    except ValueError:
        reason = b""
    out = [b"HTTP/1.1 %d %s" % (status, reason)]
    out += [k + b": " + v for k, v in start.get("headers", []) if k.lower() not in _FRAMING]
    out.append(b"content-length: %d" % len(content))
    return b"\r\n".join(out) + b"\r\n\r\n" + content


class Upstream:
    """The other processes' end: kept-alive connections to one owner's :class:`LinkServer`,
    one request at a time each. Plain asyncio streams: a forward costs a write and a read,
    far less than a general HTTP client's machinery (which cost about as much CPU as the
    owner's own handling)."""

    def __init__(self, address: str) -> None:
        host, _, port = address.removeprefix("http://").rpartition(":")
        self.host, self.port = host, int(port)
        self.idle: list[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = []

    async def exchange(self, request: bytes) -> tuple[int, list[tuple[bytes, bytes]], bytes]:
        while self.idle:  # a kept connection the owner may have closed since (it was drained)
            reader, writer = self.idle.pop()
            try:
                return await self._once(reader, writer, request)
            except BaseException as exc:
                writer.close()
                closed = isinstance(exc, ConnectionError) or (
                    isinstance(exc, asyncio.IncompleteReadError) and not exc.partial
                )
                if not closed:
                    raise  # not an idle connection the owner had closed: this request's own failure
        reader, writer = await asyncio.open_connection(self.host, self.port)
        try:
            return await self._once(reader, writer, request)
        except BaseException:
            writer.close()
            raise

    async def _once(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, request: bytes
    ) -> tuple[int, list[tuple[bytes, bytes]], bytes]:
        writer.write(request)
        await writer.drain()
        first, headers = parse_head(await reader.readuntil(b"\r\n\r\n"))
        status = int(first.split(b" ", 2)[1])
        content = await reader.readexactly(int(dict(headers)[b"content-length"]))  # (LinkServer always sends it)
        self.idle.append((reader, writer))
        return status, headers, content
