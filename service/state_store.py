"""Where the live state is kept: in the process (default, not durable) or in Redis.

A store keeps what rebuilds every warehouse: its registration (instance, order-book flag
and ``generation``, a random token drawn when it was registered, never the same twice) and
the ordered log of what changed it (event batches and applied decisions), plus the
idempotency records (a :class:`RequestKey` -> body digest and first response). Each
mutating request writes its log entry and its record in one transaction, so a retry after
a crash finds either both or neither.

An append is *checked*: it lands only if the store still holds the registration the
process decided on (same generation) and a log of the length the process holds. A store
that lost the warehouse (a Redis restarted without persistence, a flush) answers
:class:`Lost`; one whose log moved on (another process) :class:`Stale`. Either way the
process does not go on from its memory (``docs/service.md``, "Persistence").

A store also keeps each warehouse's newest snapshot (``service/snapshot.py``): loading a
warehouse gives the snapshot and the log after it, so recovery replays the tail only. A
snapshot is saved only under the registration it was taken in and never past the log.
"""

from __future__ import annotations

import json
import os
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, cast

from olsf.service.errors import Unavailable

if TYPE_CHECKING:
    from olsf.service.ownership import OwnerLeases


def new_generation() -> str:
    """A registration's generation: random, so that a registration id used again (after its
    record expired) starts a registration whose request ids no earlier record answers."""
    return secrets.token_hex(16)


@dataclass(frozen=True, slots=True)
class RequestKey:
    """Where a request's idempotency record is kept: a registration's own record has no
    generation (it is looked up before one exists); every other call's is scoped to the
    registration it was made under. Kept as parts, never joined by a character a request id
    may hold, so two different (generation, request id) pairs never share a record."""

    generation: str | None
    request_id: str

    def redis_suffix(self) -> str:
        """The key's tail in Redis; the generation's length first makes it unambiguous."""
        if self.generation is None:
            return f"reg:{self.request_id}"
        return f"gen:{len(self.generation)}:{self.generation}:{self.request_id}"


class Lost(Exception):
    """The store no longer holds this registration of the warehouse."""


class Stale(Exception):
    """The store's log of the warehouse is not the one this process holds."""


@dataclass(frozen=True, slots=True)
class Lease:
    """A warehouse held against the other processes: the store's token, and the warehouse's
    version (``Store.version``) read as the lease was taken, which no other process can move
    while it is held: the request levels its copy with it without asking again."""

    token: str | None
    version: tuple[str, int] | None


@dataclass
class StoredWarehouse:
    warehouse_id: str
    registration: dict[str, Any]  # {"instance": <olsf-instance/1 JSON>, "order_book_closed": bool, "generation": str}
    log: list[dict[str, Any]] = field(default_factory=list)  # the entries from ``log_start`` on
    snapshot: bytes | None = None  # of the first ``log_start`` entries
    log_start: int = 0

    @property
    def generation(self) -> str:
        return self.registration.get("generation", "")


class Store(Protocol):
    durable: bool

    @property
    def owners(self) -> OwnerLeases | None:
        """Which process serves each warehouse (None: this one, always)."""

    def ping(self) -> None: ...

    def ids(self) -> list[str]: ...

    def load_all(self) -> list[StoredWarehouse]: ...

    def load(self, warehouse_id: str, *, snapshot: bool = True) -> StoredWarehouse | None:
        """The registration, the newest snapshot and the log after it (the whole log if ``snapshot`` is False)."""

    def save_snapshot(self, warehouse_id: str, data: bytes, *, generation: str, length: int) -> bool:
        """Keep ``data`` as the snapshot of the first ``length`` entries if the registration is
        ``generation`` and the log is at least that long; False: it was not kept."""

    def request(self, warehouse_id: str, key: RequestKey) -> dict[str, Any] | None: ...

    def version(self, warehouse_id: str) -> tuple[str, int] | None:
        """(generation, log length) as the store holds them; None: no such warehouse."""

    def tail(self, warehouse_id: str, start: int) -> list[dict[str, Any]]:
        """The log entries from ``start`` on."""

    def lease(self, warehouse_id: str) -> Lease:
        """Hold the warehouse against other processes until ``release``, an ``append`` that
        releases it, or the lease's expiry."""

    def release(self, warehouse_id: str, lease: Lease) -> None: ...

    def register(
        self, warehouse_id: str, registration: dict[str, Any], request_id: str, record: dict[str, Any]
    ) -> None:
        """Replace the warehouse; the record is kept under ``RequestKey(None, request_id)``."""

    def append(
        self,
        warehouse_id: str,
        entry: dict[str, Any],
        key: RequestKey,
        record: dict[str, Any],
        *,
        generation: str,
        length: int,
        release: Lease | None = None,
    ) -> None:
        """Append if the registration is ``generation`` and the log ``length`` long; else Lost / Stale.
        Appended, ``release`` is released with it (kept where the append was refused)."""


def _compact(data) -> str:
    return json.dumps(data, separators=(",", ":"))


class MemoryStore:
    """In this process only: a restart forgets every warehouse. Idempotency records are
    bounded by age and by their total size (``max_record_bytes``), oldest first."""

    durable = False
    owners = None  # one process owns every warehouse

    def __init__(
        self,
        ttl_s: float = 86_400,
        max_record_bytes: int = 256 * 2**20,
        *,
        clock: Callable[[], float] = time.monotonic,
    ):
        self._warehouses: dict[str, StoredWarehouse] = {}  # the whole log each; the snapshot beside it
        self._snapshots: dict[str, tuple[int, bytes]] = {}
        self._requests: OrderedDict[tuple[str, RequestKey], tuple[float, str]] = OrderedDict()
        self._clock = clock
        self._ttl_s = ttl_s
        self._max_bytes = max_record_bytes
        self.record_bytes = 0

    def ping(self) -> None:
        pass

    def ids(self) -> list[str]:
        return list(self._warehouses)

    def load_all(self) -> list[StoredWarehouse]:
        return [w for w in map(self.load, self._warehouses) if w is not None]  # none is None: all are there

    def load(self, warehouse_id: str, *, snapshot: bool = True) -> StoredWarehouse | None:
        stored = self._warehouses.get(warehouse_id)
        if stored is None or not snapshot or warehouse_id not in self._snapshots:
            return stored
        length, data = self._snapshots[warehouse_id]
        return StoredWarehouse(warehouse_id, stored.registration, stored.log[length:], data, length)

    def save_snapshot(self, warehouse_id, data, *, generation, length) -> bool:
        stored = self._warehouses.get(warehouse_id)
        if stored is None or stored.generation != generation or len(stored.log) < length:
            return False
        if self._snapshots.get(warehouse_id, (-1, b""))[0] < length:
            self._snapshots[warehouse_id] = (length, data)
        return True

    def request(self, warehouse_id: str, key: RequestKey) -> dict[str, Any] | None:
        hit = self._requests.get((warehouse_id, key))
        if hit is None or hit[0] < self._clock():
            return None
        return json.loads(hit[1])

    def _remember(self, warehouse_id: str, request_key: RequestKey, record: dict[str, Any]) -> None:
        key, raw = (warehouse_id, request_key), _compact(record)
        if key in self._requests:
            self.record_bytes -= len(self._requests.pop(key)[1])
        now = self._clock()
        self._requests[key] = (now + self._ttl_s, raw)
        self.record_bytes += len(raw)
        while self._requests and (self.record_bytes > self._max_bytes or next(iter(self._requests.values()))[0] < now):
            self.record_bytes -= len(self._requests.popitem(last=False)[1][1])

    def version(self, warehouse_id: str) -> tuple[str, int] | None:
        stored = self._warehouses.get(warehouse_id)
        return None if stored is None else (stored.generation, len(stored.log))

    def tail(self, warehouse_id: str, start: int) -> list[dict[str, Any]]:
        return self._warehouses[warehouse_id].log[start:]

    def lease(self, warehouse_id: str) -> Lease:
        return Lease(None, self.version(warehouse_id))  # one process: its own per-warehouse lock is the whole story

    def release(self, warehouse_id: str, lease: Lease) -> None:
        pass

    def register(self, warehouse_id, registration, request_id, record) -> None:
        self._warehouses[warehouse_id] = StoredWarehouse(warehouse_id, registration)
        self._snapshots.pop(warehouse_id, None)
        self._remember(warehouse_id, RequestKey(None, request_id), record)

    def append(self, warehouse_id, entry, key, record, *, generation, length, release=None) -> None:
        stored = self._warehouses.get(warehouse_id)
        if stored is None or stored.generation != generation:
            raise Lost(warehouse_id)
        if len(stored.log) != length:
            raise Stale(warehouse_id)
        stored.log.append(entry)
        self._remember(warehouse_id, key, record)


#: the checked append, atomic in Redis, releasing the request's lease once appended (a
#: token of '' releases nothing): KEYS generation, log, record, lease; ARGV generation,
#: length, entry, record, ttl, token
APPEND_SCRIPT = """
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return -1 end
if redis.call('LLEN', KEYS[2]) ~= tonumber(ARGV[2]) then return -2 end
redis.call('RPUSH', KEYS[2], ARGV[3])
redis.call('SET', KEYS[3], ARGV[4], 'EX', tonumber(ARGV[5]))
if ARGV[6] ~= '' and redis.call('GET', KEYS[4]) == ARGV[6] then redis.call('DEL', KEYS[4]) end
return 1
"""


#: keep a snapshot if it is of this registration, not past the log, and newer than the one kept:
#: KEYS generation, log, snapshot; ARGV generation, length, data
SNAPSHOT_SCRIPT = """
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
if redis.call('LLEN', KEYS[2]) < tonumber(ARGV[2]) then return 0 end
local kept = tonumber(redis.call('HGET', KEYS[3], 'length') or '-1')
if kept < tonumber(ARGV[2]) then
  redis.call('HSET', KEYS[3], 'generation', ARGV[1], 'length', ARGV[2], 'data', ARGV[3])
end
return 1
"""


#: take a lease that is free or already ours (a release that never reached Redis, or a
#: request that gave up while its command was still on its way), and read the version with
#: it: KEYS lease, generation, log, registration; ARGV token, ms. {0}: held by another
#: process; {1, generation, log length, registration exists}
LEASE_SCRIPT = """
local held = redis.call('GET', KEYS[1])
if held and held ~= ARGV[1] then return {0} end
redis.call('SET', KEYS[1], ARGV[1], 'PX', tonumber(ARGV[2]))
return {1, redis.call('GET', KEYS[2]) or '', redis.call('LLEN', KEYS[3]), redis.call('EXISTS', KEYS[4])}
"""


#: release a lease only if it is still ours: KEYS lease; ARGV token
RELEASE_SCRIPT = """
if redis.call('GET', KEYS[1]) == ARGV[1] then return redis.call('DEL', KEYS[1]) end
return 0
"""


class RedisStore:
    """Redis, with AOF persistence: ``{prefix}warehouses`` (a set of ids),
    ``{prefix}wh:{id}:registration``, ``{prefix}wh:{id}:generation``, ``{prefix}wh:{id}:log``
    (a list of JSON entries), ``{prefix}wh:{id}:snapshot`` (a hash: generation, length,
    data) and the expiring records, ``{prefix}req:{id}:reg:{request_id}`` for a registration,
    ``{prefix}req:{id}:gen:{len(generation)}:{generation}:{request_id}`` for the calls under it.
    Beside them the leases: ``{prefix}wh:{id}:lease`` (one request's, against the other
    processes) and ``{prefix}wh:{id}:owner`` (the process that serves the warehouse,
    ``service/ownership.py``).

    ``durable`` is what Redis says of itself (``INFO persistence``: AOF on), read at every
    ``ping``; without AOF a restart loses the warehouses, and the checked append finds out.
    """

    def __init__(
        self,
        url: str,
        *,
        prefix: str = "olsf:",
        ttl_s: int = 86_400,
        socket_timeout_s: float = 5.0,
        lease_ms: int = 10_000,
        lease_wait_s: float = 10.0,
        owner_lease_s: float = 5.0,
    ):
        import redis

        from olsf.service.ownership import OwnerLeases

        self._redis_errors = (redis.RedisError, OSError)
        self._r = redis.Redis.from_url(url, socket_timeout=socket_timeout_s, socket_connect_timeout=5)
        self._p = prefix
        self._ttl_s = ttl_s
        self._append = self._r.register_script(APPEND_SCRIPT)
        self._release = self._r.register_script(RELEASE_SCRIPT)
        self._lease = self._r.register_script(LEASE_SCRIPT)
        # One token per process (per store): a request holds its warehouse's lock in the process
        # before it takes the lease, so a lease with this token is never another request's that
        # is still running; one left behind (its release lost with the connection, or its
        # command run by a Redis that resumed after the request gave up) is taken over at once,
        # instead of holding the warehouse until it expires.
        self._token = os.urandom(8).hex()
        self._snapshot = self._r.register_script(SNAPSHOT_SCRIPT)
        self.durable = False
        self.lease_ms = lease_ms  # a process that dies holding a lease holds it this long at most
        self.lease_wait_s = lease_wait_s
        # which process serves each warehouse (service/ownership.py): taken with the first lease
        self.owners = OwnerLeases(
            self._r, prefix=prefix, token=self._token, lease_s=owner_lease_s, errors=self._redis_errors
        )

    def _call(self, fn):
        try:
            return fn()
        except self._redis_errors as exc:
            raise Unavailable(f"the Redis store cannot be reached: {exc}") from None

    def _key(self, warehouse_id: str, what: str) -> str:
        return f"{self._p}wh:{warehouse_id}:{what}"

    def ping(self) -> None:
        info = self._call(lambda: self._r.info("persistence"))
        self.durable = bool(info.get("aof_enabled"))

    def ids(self) -> list[str]:
        # the client decodes nothing (no decode_responses): its replies are bytes
        return self._call(
            lambda: sorted(x.decode() for x in cast(set[bytes], self._r.smembers(self._p + "warehouses")))
        )

    def load_all(self) -> list[StoredWarehouse]:
        return [w for w in map(self.load, self.ids()) if w is not None]

    def load(self, warehouse_id: str, *, snapshot: bool = True) -> StoredWarehouse | None:
        def read(start: int):
            pipe = self._r.pipeline(transaction=True)
            pipe.get(self._key(warehouse_id, "registration"))
            pipe.lrange(self._key(warehouse_id, "log"), start, -1)
            return pipe.execute()

        def load():
            kept = cast(
                list[bytes | None], self._r.hmget(self._key(warehouse_id, "snapshot"), "generation", "length", "data")
            )
            start = int(kept[1]) if snapshot and kept[1] is not None else 0
            registration, raw_log = read(start)
            if registration is None:
                return None
            registration = json.loads(registration)
            if start:
                generation = kept[0]
                assert generation is not None  # written with the snapshot's length
                if generation.decode() != registration.get("generation", ""):  # of an earlier registration
                    start, (_, raw_log) = 0, read(0)
            log = [json.loads(x) for x in raw_log]
            stored = StoredWarehouse(warehouse_id, registration, log, kept[2] if start else None, start)
            # written before generations existed: its generation is ""
            self._r.set(self._key(warehouse_id, "generation"), stored.generation, nx=True)
            return stored

        return self._call(load)

    def save_snapshot(self, warehouse_id, data, *, generation, length) -> bool:
        keys = [self._key(warehouse_id, what) for what in ("generation", "log", "snapshot")]
        return bool(self._call(lambda: self._snapshot(keys=keys, args=[generation, length, data])))

    def _request_key(self, warehouse_id: str, key: RequestKey) -> str:
        return f"{self._p}req:{warehouse_id}:{key.redis_suffix()}"

    def request(self, warehouse_id: str, key: RequestKey) -> dict[str, Any] | None:
        raw = self._call(lambda: self._r.get(self._request_key(warehouse_id, key)))
        return None if raw is None else json.loads(raw)

    def version(self, warehouse_id: str) -> tuple[str, int] | None:
        def read():
            pipe = self._r.pipeline(transaction=True)
            pipe.get(self._key(warehouse_id, "generation"))
            pipe.llen(self._key(warehouse_id, "log"))
            pipe.exists(self._key(warehouse_id, "registration"))
            return pipe.execute()

        generation, length, exists = self._call(read)
        return None if not exists else ((generation or b"").decode(), int(length))

    def tail(self, warehouse_id: str, start: int) -> list[dict[str, Any]]:
        raw = self._call(lambda: self._r.lrange(self._key(warehouse_id, "log"), start, -1))
        return [json.loads(x) for x in raw]

    def lease(self, warehouse_id: str) -> Lease:
        self._call(lambda: self.owners.claim(warehouse_id))  # the owner's own: no Redis call
        token = self._token
        keys = [self._key(warehouse_id, what) for what in ("lease", "generation", "log", "registration")]
        waited, pause = 0.0, 0.0005
        while True:
            taken = self._call(lambda: self._lease(keys=keys, args=[token, self.lease_ms]))
            if taken[0]:
                _, generation, length, exists = taken
                return Lease(token, (generation.decode(), int(length)) if exists else None)
            if waited > self.lease_wait_s:
                raise Unavailable(f"warehouse {warehouse_id!r} is held by another service process; retry")
            time.sleep(pause)
            waited += pause
            pause = min(pause * 2, 0.01)

    def release(self, warehouse_id: str, lease: Lease) -> None:
        token = cast(str, lease.token)  # this store's leases carry its token
        self._call(lambda: self._release(keys=[self._key(warehouse_id, "lease")], args=[token]))

    def register(self, warehouse_id, registration, request_id, record) -> None:
        def write():
            pipe = self._r.pipeline(transaction=True)
            pipe.sadd(self._p + "warehouses", warehouse_id)
            pipe.delete(self._key(warehouse_id, "log"), self._key(warehouse_id, "snapshot"))
            pipe.set(self._key(warehouse_id, "registration"), _compact(registration))
            pipe.set(self._key(warehouse_id, "generation"), registration.get("generation", ""))
            pipe.set(self._request_key(warehouse_id, RequestKey(None, request_id)), _compact(record), ex=self._ttl_s)
            pipe.execute()

        self._call(write)

    def append(self, warehouse_id, entry, key, record, *, generation, length, release=None) -> None:
        keys = [
            self._key(warehouse_id, "generation"),
            self._key(warehouse_id, "log"),
            self._request_key(warehouse_id, key),
            self._key(warehouse_id, "lease"),
        ]
        token = "" if release is None else cast(str, release.token)
        args = [generation, length, _compact(entry), _compact(record), self._ttl_s, token]
        result = self._call(lambda: self._append(keys=keys, args=args))
        if result == -1:
            raise Lost(warehouse_id)
        if result == -2:
            raise Stale(warehouse_id)
