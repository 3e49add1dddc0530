"""Where the live state is kept: in the process (default, not durable) or in Redis.

A store keeps what rebuilds every warehouse: its registration (instance and order-book
flag) and the ordered log of what changed it (event batches and applied decisions), plus
the idempotency records (request_id -> body digest and first response). Each mutating
request writes its log entry and its record in one transaction, so a retry after a crash
finds either both or neither.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Protocol

from olsf.service.errors import Unavailable


@dataclass
class StoredWarehouse:
    warehouse_id: str
    registration: dict[str, Any]  # {"instance": <olsf-instance/1 JSON>, "order_book_closed": bool}
    log: list[dict[str, Any]] = field(default_factory=list)


class Store(Protocol):
    durable: bool

    def ping(self) -> None: ...

    def load_all(self) -> list[StoredWarehouse]: ...

    def request(self, warehouse_id: str, request_id: str) -> dict[str, Any] | None: ...

    def register(
        self, warehouse_id: str, registration: dict[str, Any], request_id: str, record: dict[str, Any]
    ) -> None: ...

    def append(self, warehouse_id: str, entry: dict[str, Any], request_id: str, record: dict[str, Any]) -> None: ...


class MemoryStore:
    """In this process only: a restart forgets every warehouse."""

    durable = False

    def __init__(self, ttl_s: float = 86_400, max_requests: int = 1_000_000):
        self._warehouses: dict[str, StoredWarehouse] = {}
        self._requests: OrderedDict[tuple[str, str], tuple[float, dict[str, Any]]] = OrderedDict()
        self._ttl_s = ttl_s
        self._max = max_requests

    def ping(self) -> None:
        pass

    def load_all(self) -> list[StoredWarehouse]:
        return list(self._warehouses.values())

    def request(self, warehouse_id: str, request_id: str) -> dict[str, Any] | None:
        hit = self._requests.get((warehouse_id, request_id))
        if hit is None or hit[0] < time.monotonic():
            return None
        return hit[1]

    def _remember(self, warehouse_id: str, request_id: str, record: dict[str, Any]) -> None:
        self._requests[(warehouse_id, request_id)] = (time.monotonic() + self._ttl_s, record)
        now = time.monotonic()
        while self._requests and (len(self._requests) > self._max or next(iter(self._requests.values()))[0] < now):
            self._requests.popitem(last=False)

    def register(self, warehouse_id, registration, request_id, record) -> None:
        self._warehouses[warehouse_id] = StoredWarehouse(warehouse_id, registration)
        self._remember(warehouse_id, request_id, record)

    def append(self, warehouse_id, entry, request_id, record) -> None:
        self._warehouses[warehouse_id].log.append(entry)
        self._remember(warehouse_id, request_id, record)


class RedisStore:
    """Redis (run it with AOF persistence): ``{prefix}warehouses`` (a set of ids),
    ``{prefix}wh:{id}:registration``, ``{prefix}wh:{id}:log`` (a list of JSON entries) and
    ``{prefix}req:{id}:{request_id}`` (expiring records)."""

    durable = True

    def __init__(self, url: str, *, prefix: str = "olsf:", ttl_s: int = 86_400):
        import redis

        self._redis_errors = (redis.RedisError, OSError)
        self._r = redis.Redis.from_url(url, socket_timeout=5, socket_connect_timeout=5)
        self._p = prefix
        self._ttl_s = ttl_s

    def _call(self, fn):
        try:
            return fn()
        except self._redis_errors as exc:
            raise Unavailable(f"the Redis store cannot be reached: {exc}") from None

    def ping(self) -> None:
        self._call(self._r.ping)

    def load_all(self) -> list[StoredWarehouse]:
        def load():
            out = []
            for raw_id in sorted(self._r.smembers(self._p + "warehouses")):
                wid = raw_id.decode()
                registration = self._r.get(f"{self._p}wh:{wid}:registration")
                if registration is None:
                    continue
                log = [json.loads(x) for x in self._r.lrange(f"{self._p}wh:{wid}:log", 0, -1)]
                out.append(StoredWarehouse(wid, json.loads(registration), log))
            return out

        return self._call(load)

    def request(self, warehouse_id: str, request_id: str) -> dict[str, Any] | None:
        raw = self._call(lambda: self._r.get(f"{self._p}req:{warehouse_id}:{request_id}"))
        return None if raw is None else json.loads(raw)

    def register(self, warehouse_id, registration, request_id, record) -> None:
        def write():
            pipe = self._r.pipeline(transaction=True)
            pipe.sadd(self._p + "warehouses", warehouse_id)
            pipe.delete(f"{self._p}wh:{warehouse_id}:log")
            pipe.set(f"{self._p}wh:{warehouse_id}:registration", json.dumps(registration, separators=(",", ":")))
            pipe.set(
                f"{self._p}req:{warehouse_id}:{request_id}", json.dumps(record, separators=(",", ":")), ex=self._ttl_s
            )
            pipe.execute()

        self._call(write)

    def append(self, warehouse_id, entry, request_id, record) -> None:
        def write():
            pipe = self._r.pipeline(transaction=True)
            pipe.rpush(f"{self._p}wh:{warehouse_id}:log", json.dumps(entry, separators=(",", ":")))
            pipe.set(
                f"{self._p}req:{warehouse_id}:{request_id}", json.dumps(record, separators=(",", ":")), ex=self._ttl_s
            )
            pipe.execute()

        self._call(write)
