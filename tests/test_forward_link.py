"""The hop between processes (service/forward_link.py): the owner's LinkServer and the other
processes' Upstream, over a loopback socket, with tiny ASGI apps in place of the service."""

from __future__ import annotations

import asyncio

import pytest

from olsf.service.forward_link import LinkServer, Upstream
from olsf.service.server import bind_socket


def _request(method: str, target: str, body: bytes = b"", *headers: str) -> bytes:
    head = [f"{method} {target} HTTP/1.1", "host: olsf-owner", *headers, f"content-length: {len(body)}"]
    return "\r\n".join(head).encode() + b"\r\n\r\n" + body


async def _echo(scope, receive, send):
    """Answers what it was asked: method, path, query, a header and the body."""
    message = await receive()
    seen = (
        f"{scope['method']} {scope['path']} ?{scope['query_string'].decode()} {dict(scope['headers'])[b'x-a'].decode()}"
    )
    await send({"type": "http.response.start", "status": 201, "headers": [(b"x-seen", seen.encode())]})
    await send({"type": "http.response.body", "body": message["body"][:2], "more_body": True})
    await send({"type": "http.response.body", "body": message["body"][2:]})


def _run(app, client):
    async def main():
        link = LinkServer(app, bind_socket("127.0.0.1", 0), max_body_bytes=1000)
        await link.start()
        try:
            return await client(link)
        finally:
            await link.close()

    return asyncio.run(main())


def test_a_forwarded_request_reaches_the_app_and_its_answer_comes_back_whole():
    async def client(link):
        upstream = Upstream(link.address)
        first = await upstream.exchange(_request("POST", "/v1/warehouses/w%201:assign?x=1", b"hello", "x-a: b"))
        second = await upstream.exchange(_request("POST", "/again", b"kept", "x-a: c"))  # on the kept connection
        return first, second, len(upstream.idle)

    (status, headers, body), second, idle = _run(_echo, client)
    assert status == 201 and body == b"hello"
    assert dict(headers)[b"x-seen"] == b"POST /v1/warehouses/w 1:assign ?x=1 b"
    assert dict(headers)[b"content-length"] == b"5"
    assert second[2] == b"kept" and idle == 1


def test_an_app_that_fails_before_answering_is_a_500():
    async def failing(scope, receive, send):
        raise RuntimeError("boom")

    async def client(link):
        return await Upstream(link.address).exchange(_request("GET", "/x"))

    status, _, body = _run(failing, client)
    assert status == 500 and body == b"Internal Server Error"


@pytest.mark.parametrize("raw", [b"not http\r\n\r\n", _request("POST", "/x", b"a" * 1001)])
def test_what_the_proxy_would_not_send_closes_the_connection_unanswered(raw):
    """A head that is no request line, or a body over the limit: nothing reaches the app."""
    reached = []

    async def app(scope, receive, send):
        reached.append(scope)

    async def client(link):
        reader, writer = await asyncio.open_connection("127.0.0.1", link.sock.getsockname()[1])
        writer.write(raw)
        await writer.drain()
        try:
            answer = await reader.read()  # to the end: the link closed it
        except ConnectionResetError:  # (closed with the body unread)
            answer = b""
        writer.close()
        return answer

    assert _run(app, client) == b"" and reached == []


def test_close_waits_for_the_requests_in_flight():
    """A drained owner answers what it was sent before it hands over."""
    order = []

    async def client(link):
        reached, release = asyncio.Event(), asyncio.Event()

        async def slow(scope, receive, send):
            reached.set()
            await release.wait()
            await send({"type": "http.response.start", "status": 200, "headers": []})
            await send({"type": "http.response.body", "body": b"done"})
            order.append("answered")

        link.app = slow
        forward = asyncio.create_task(Upstream(link.address).exchange(_request("GET", "/x")))
        await reached.wait()
        closing = asyncio.create_task(link.close())
        for _ in range(100):  # (the loop goes round: a close that did not wait would be done by now)
            await asyncio.sleep(0)
        order.append("closing" if not closing.done() else "closed early")
        release.set()
        await closing
        order.append("closed")
        return await forward

    async def unused(scope, receive, send):
        raise AssertionError("replaced")

    status, _, body = _run(unused, client)
    assert status == 200 and body == b"done"
    assert order == ["closing", "answered", "closed"]
