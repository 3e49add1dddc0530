"""Warehouse affinity for ``--workers N``: each warehouse has one owner process.

Several processes over one Redis could each serve any warehouse (the per-request store lease
and the checked append keep that safe, ``service/state_store.py``), but a process that serves
a warehouse after another did must first replay the log's tail the other wrote, its policies
remembering each decision there; a policy that cannot replay (not ``Replayable``) decides
again to do so. With an owner per warehouse that catch-up is never needed:

- the **owner lease** ``{prefix}wh:{id}:owner`` holds ``"<token> <host> <address> <grpc>"``:
  the owner process's token, its host's name and the loopback addresses where it takes
  forwarded REST and gRPC requests (good on that host only: a process elsewhere serves by the
  safe path). It is taken by
  the first process that serves the warehouse while no live process owns it, and expires
  ``lease_s`` after its last renewal; a heartbeat thread renews every lease the process owns
  three times per lease, so an owner alive keeps its warehouses, and one killed (kill -9)
  loses them within ``lease_s``. It is handed over only then, or on drain (:func:`handover`:
  a snapshot at the log's end, then the leases deleted, so the next owner starts at once and
  replays nothing it can restore);
- the kernel hands a REST connection to any worker, so a request for a warehouse another
  live process owns is **forwarded** to the owner as it came (:class:`OwnerProxy`, an ASGI
  middleware outside the app): the owner's answer, status and body, goes back unchanged. A
  WMS sees one service. When the owner cannot be reached (killed, its lease not expired yet)
  the request is served here by the safe path (store lease, catch-up, checked append); a
  forward whose outcome is unknown (the owner took it and did not answer) is settled the same
  way, since every mutating request carries a request_id: if the owner applied it, the
  idempotency record answers its first response. A gRPC call is forwarded the same way, by
  the servicer (``service/grpc_forward.py``);
- a process that starts (or restarts) rebuilds only the stored warehouses no live process
  owns (``DecisionService.recover`` told :meth:`OwnerLeases.held_elsewhere`), taking each; one
  another process owns is rebuilt here only if it comes to be served here (its owner's lease
  ran out, or its owner cannot be reached): its owner goes on deciding for it, and rebuilding
  it here would replay its log for nothing.

The owner lease is about affinity, never about safety: two processes that both believe they
own a warehouse (an owner frozen past its lease) still cannot hand out a decision twice,
because every request also takes the store lease and every append is checked.
"""

from __future__ import annotations

import asyncio
import logging
import re
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

from olsf.service.errors import Unavailable
from olsf.service.forward_link import ASGIApp, Message, Receive, Scope, Send, Upstream

if TYPE_CHECKING:
    import redis

    from olsf.service.decision_service import DecisionService

log = logging.getLogger("olsf.service")

#: a request forwarded by another process carries it (with the owner's token it was sent to),
#: and is served where it arrives: never forwarded twice
FORWARDED = "x-olsf-forwarded"

#: how long a request forwarded to its warehouse's owner may take before it is served here instead
#: (a decision may queue behind others for a decision slot: far more than one deadline)
FORWARD_TIMEOUT_S = 60.0

#: take the owner lease if it is free or already ours (renewing it): KEYS owner; ARGV value, ms, token.
#: Returns the value held after the call.
CLAIM_SCRIPT = """
local held = redis.call('GET', KEYS[1])
if held and string.sub(held, 1, string.len(ARGV[3]) + 1) ~= ARGV[3] .. ' ' then return held end
redis.call('SET', KEYS[1], ARGV[1], 'PX', tonumber(ARGV[2]))
return ARGV[1]
"""

#: renew the leases still ours (by token: the value is set anew, with the addresses known now):
#: KEYS owners; ARGV value, ms, token. Returns 1 per key renewed, 0 per key lost.
RENEW_SCRIPT = """
local out = {}
for i, key in ipairs(KEYS) do
  local held = redis.call('GET', key)
  if held and string.sub(held, 1, string.len(ARGV[3]) + 1) == ARGV[3] .. ' ' then
    redis.call('SET', key, ARGV[1], 'PX', tonumber(ARGV[2]))
    out[i] = 1
  else
    out[i] = 0
  end
end
return out
"""

#: delete the leases still ours: KEYS owners; ARGV token
RELEASE_SCRIPT = """
local n = 0
for _, key in ipairs(KEYS) do
  local held = redis.call('GET', key)
  if held and string.sub(held, 1, string.len(ARGV[1]) + 1) == ARGV[1] .. ' ' then
    n = n + redis.call('DEL', key)
  end
end
return n
"""


@dataclass(frozen=True, slots=True)
class Owner:
    """Who owns a warehouse: a process's token, its host's name, and the loopback addresses
    where it takes forwarded REST requests (``address``) and gRPC calls (``grpc``); ``None``:
    it takes none, so those for it are served where they arrive. A process on another host
    serves them too, since the addresses are only good on the owner's host."""

    token: str
    host: str
    address: str | None
    grpc: str | None = None

    def __str__(self) -> str:
        return f"{self.token} {self.host} {self.address or '-'} {self.grpc or '-'}"

    @staticmethod
    def parse(value: str) -> Owner:
        token, host, address, grpc = (value.split(" ", 3) + ["", "", ""])[:4]
        return Owner(token, host, None if address in ("", "-") else address, None if grpc in ("", "-") else grpc)


class OwnerLeases:
    """This process's owner leases in Redis, renewed by a heartbeat thread while it runs.

    ``address`` (REST) and ``grpc_address`` are set once the process listens for forwarded
    requests, before it serves any; until then (and in a process that never listens) it owns
    warehouses that nobody forwards to (a renewal writes the addresses known by then).
    ``claim`` costs no Redis call for a warehouse owned and renewed within the lease."""

    def __init__(
        self,
        client: redis.Redis,
        *,
        prefix: str,
        token: str,
        lease_s: float,
        errors: tuple[type[BaseException], ...],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._r = client
        self._p = prefix
        self.token = token
        self.lease_s = lease_s
        self.address: str | None = None
        self.grpc_address: str | None = None
        self.host = socket.gethostname()
        self.errors = errors  # what the Redis client raises
        self._clock = clock
        self._claim = client.register_script(CLAIM_SCRIPT)
        self._renew = client.register_script(RENEW_SCRIPT)
        self._release = client.register_script(RELEASE_SCRIPT)
        self._owned: dict[str, float] = {}  # warehouse -> when its lease was last set (clock)
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._heartbeat: threading.Thread | None = None

    def key(self, warehouse_id: str) -> str:
        return f"{self._p}wh:{warehouse_id}:owner"

    @property
    def me(self) -> Owner:
        return Owner(self.token, self.host, self.address, self.grpc_address)

    @property
    def value(self) -> str:
        return str(self.me)

    def mine(self, warehouse_id: str) -> bool:
        """Owned here and renewed within the lease (a process frozen past it asks Redis again)."""
        with self._lock:
            renewed = self._owned.get(warehouse_id)
        return renewed is not None and self._clock() - renewed < self.lease_s

    def owned(self) -> list[str]:
        with self._lock:
            return sorted(self._owned)

    def held_elsewhere(self, warehouse_ids: list[str]) -> set[str]:
        """Those of ``warehouse_ids`` another live process owns (one Redis call; Unavailable
        when Redis is away)."""
        if not warehouse_ids:
            return set()
        try:
            held = cast(list[bytes | None], self._r.mget([self.key(w) for w in warehouse_ids]))  # (bytes: no decoding)
        except self.errors as exc:
            raise Unavailable(f"the Redis store cannot be reached: {exc}") from None
        mine = self.token.encode() + b" "
        return {w for w, v in zip(warehouse_ids, held, strict=True) if v is not None and not v.startswith(mine)}

    def claim(self, warehouse_id: str) -> Owner:
        """The warehouse's owner, this process if none is live (the lease is taken then)."""
        if self.mine(warehouse_id):
            return self.me
        if self._closed.is_set():  # draining: takes no warehouse, serves what reaches it
            return Owner(self.token, self.host, None)
        t = self._clock()
        held = self._claim(keys=[self.key(warehouse_id)], args=[self.value, int(self.lease_s * 1000), self.token])
        owner = Owner.parse(held.decode() if isinstance(held, bytes) else held)
        if owner.token == self.token:
            with self._lock:
                self._owned[warehouse_id] = t
            self._start_heartbeat()
        return owner

    def _start_heartbeat(self) -> None:
        with self._lock:
            if self._heartbeat is not None:
                return
            self._heartbeat = threading.Thread(target=self._beat, name="olsf-owner-leases", daemon=True)
        self._heartbeat.start()

    def _beat(self) -> None:
        while not self._closed.wait(self.lease_s / 3):
            try:
                self.renew()
            except self.errors as exc:  # Redis away: the leases run out, and the store says so to requests
                log.warning("owner leases not renewed: %s", exc)

    def renew(self) -> None:
        """Renew every lease still ours; forget the ones another process took (we were frozen past them)."""
        ids = self.owned()
        if not ids:
            return
        t = self._clock()
        kept = self._renew(keys=[self.key(w) for w in ids], args=[self.value, int(self.lease_s * 1000), self.token])
        with self._lock:
            for wid, ok in zip(ids, kept, strict=True):
                if ok:
                    self._owned[wid] = t
                else:
                    self._owned.pop(wid, None)
                    log.warning("warehouse %s is owned by another process now", wid)

    def release_all(self) -> list[str]:
        """Drain: delete the leases still ours and take no more; returns the warehouses given up."""
        self._closed.set()
        with self._lock:
            ids, self._owned = sorted(self._owned), {}
        if ids:
            try:
                self._release(keys=[self.key(w) for w in ids], args=[self.token])
            except self.errors as exc:
                log.warning("owner leases not released (they expire within %g s): %s", self.lease_s, exc)
        return ids

    def abandon(self) -> None:
        """Stop renewing without releasing: what a killed process leaves behind (tests)."""
        self._closed.set()
        with self._lock:
            self._owned = {}


def handover(service: DecisionService, owners: OwnerLeases) -> list[str]:
    """Drain: save a snapshot of every owned warehouse at its log's end, then release the
    leases, so that the next owner starts from the snapshot with no log after it to replay.
    Called once the process has stopped taking requests."""
    for wid in owners.owned():
        warehouse = service.warehouses.get(wid)
        if warehouse is not None:
            service.snapshots.save(warehouse)  # (a snapshot saves the next owner time; the log stays the truth)
    given = owners.release_all()
    if given:
        log.info("released %d warehouses to the other processes", len(given))
    return given


class OtherOwners:
    """The process a request for a warehouse goes to when another live one owns it.

    Another process's ownership is remembered for a third of the lease (a forward that fails
    forgets it), so most forwards cost no Redis call; ``quick`` answers without Redis when it
    can, ``ask`` asks Redis (taking the warehouse if nobody owns it)."""

    def __init__(self, owners: OwnerLeases) -> None:
        self.owners = owners
        self._known: dict[str, tuple[Owner, float]] = {}  # warehouse -> another process's ownership, until when

    def quick(self, warehouse_id: str) -> tuple[bool, Owner | None]:
        """(answered, the other owner): answered when owned here (None) or another's is remembered."""
        if self.owners.mine(warehouse_id):
            return True, None
        known = self._known.get(warehouse_id)
        if known is not None and known[1] > time.monotonic():
            return True, known[0]
        return False, None

    def ask(self, warehouse_id: str) -> Owner | None:
        """The other owner, or None (owned here now); raises ``owners.errors`` when Redis is away."""
        now = time.monotonic()
        owner = self.owners.claim(warehouse_id)
        if owner.token == self.owners.token:
            return None
        if len(self._known) > 65_536:  # (bounded: a client may name any number of warehouses)
            self._known.clear()
        self._known[warehouse_id] = (owner, now + self.owners.lease_s / 3)
        return owner

    def forget(self, warehouse_id: str) -> None:
        self._known.pop(warehouse_id, None)  # asked again next time: its lease may have run out

    def reachable(self, owner: Owner | None) -> bool:
        """On this host (its loopback addresses are good here only)."""
        return owner is not None and owner.token != self.owners.token and owner.host == self.owners.host


_WAREHOUSE_PATH = re.compile(r"^/v1/warehouses/([^/:]+)(?:$|/|:)")


def warehouse_of(path: str) -> str | None:
    """The warehouse a REST path is about (``None``: not a warehouse's, served here)."""
    match = _WAREHOUSE_PATH.match(path)
    return match.group(1) if match else None


_HOP_BY_HOP = frozenset({b"host", b"connection", b"keep-alive", b"transfer-encoding", b"content-length", b"upgrade"})


#: what the server here adds to every answer itself: the owner's copy would be a second one
_OWN_HEADERS = frozenset({b"date", b"server"})


class OwnerProxy:
    """ASGI middleware: a request for a warehouse another live process owns goes to it.

    ``max_body_bytes``: a body larger than the app takes is not forwarded; the app here
    answers it (413). ``timeout_s``: how long a forwarded request may take; past it, or
    when the owner cannot be reached, the request is served here (see the module's docstring
    for why that is safe)."""

    def __init__(self, app: ASGIApp, owners: OwnerLeases, *, max_body_bytes: int, timeout_s: float) -> None:
        self.app = app
        self.owners = owners
        self.max_body_bytes = max_body_bytes
        self.timeout_s = timeout_s
        self.others = OtherOwners(owners)
        self._upstreams: dict[str, Upstream] = {}  # owner's address -> connections to it
        self._loop: asyncio.AbstractEventLoop | None = None
        self.forwarded = 0  # requests answered by their owner (tests, metrics)
        self.served_for_owner = 0  # requests served here because their owner could not be reached

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        wid = warehouse_of(scope["path"]) if scope["type"] == "http" else None
        if wid is None or any(name == FORWARDED.encode() for name, _ in scope["headers"]):
            return await self.app(scope, receive, send)
        owner = await self._owner(wid)
        if owner is None or owner.address is None or not self.others.reachable(owner):
            return await self.app(scope, receive, send)
        body, complete = await _read_body(receive, self.max_body_bytes)
        if complete:
            if await self._forward(scope, body, owner, send):
                return
            self.others.forget(wid)
            self.served_for_owner += 1
        await self.app(scope, _replay(body, complete, receive), send)

    async def _owner(self, wid: str) -> Owner | None:
        """The warehouse's owner when it is another process (``None``: this one, or the store cannot say)."""
        answered, owner = self.others.quick(wid)
        if answered:
            return owner
        from anyio import to_thread

        try:
            return await to_thread.run_sync(self.others.ask, wid)
        except self.owners.errors:  # the store is away: the app answers that (503) as it does without owners
            return None

    def _upstream(self, address: str) -> Upstream:
        loop = asyncio.get_running_loop()
        if self._loop is not loop:  # (a new event loop: the connections of the old one are no use)
            self._upstreams, self._loop = {}, loop
        upstream = self._upstreams.get(address)
        if upstream is None:
            upstream = self._upstreams[address] = Upstream(address)
        return upstream

    async def _forward(self, scope: Scope, body: bytes, owner: Owner, send: Send) -> bool:
        """Send the request to its owner and its answer back; False: no answer, serve it here."""
        target = scope["raw_path"] + (b"?" + scope["query_string"] if scope.get("query_string") else b"")
        head = [scope["method"].encode() + b" " + target + b" HTTP/1.1", b"host: olsf-owner"]
        head += [k + b": " + v for k, v in scope["headers"] if k.lower() not in _HOP_BY_HOP]
        head += [f"content-length: {len(body)}".encode(), FORWARDED.encode() + b": " + owner.token.encode()]
        request = b"\r\n".join(head) + b"\r\n\r\n" + body
        assert owner.address is not None  # (__call__ forwards only to an owner with one)
        try:
            status, headers, content = await asyncio.wait_for(
                self._upstream(owner.address).exchange(request), self.timeout_s
            )
        except (OSError, EOFError, ValueError, TimeoutError, asyncio.LimitOverrunError) as exc:
            log.warning("the owner of a warehouse (%s) did not answer (%r): served here", owner.address, exc)
            return False
        out = [(k, v) for k, v in headers if k not in _HOP_BY_HOP and k not in _OWN_HEADERS]
        out.append((b"content-length", str(len(content)).encode()))
        self.forwarded += 1  # (before the answer goes out: whoever reads it may read this next)
        await send({"type": "http.response.start", "status": status, "headers": out})
        await send({"type": "http.response.body", "body": content})
        return True


async def _read_body(receive: Receive, limit: int) -> tuple[bytes, bool]:
    """The request's body, and whether it is all there (False: it passed ``limit``, the rest unread)."""
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        if message["type"] != "http.request":  # the client went away
            return b"".join(chunks), False
        chunk = message.get("body", b"")
        chunks.append(chunk)
        size += len(chunk)
        if size > limit:
            return b"".join(chunks), False
        if not message.get("more_body", False):
            return b"".join(chunks), True


def _replay(body: bytes, complete: bool, receive: Receive) -> Receive:
    """A ``receive`` that gives the body read so far again, then goes on with the client's."""
    sent = False

    async def again() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": not complete}

    return again
