"""Requests made safe to retry: every mutating call carries a ``request_id``.

The store keeps, per warehouse, each request's digest and first response, under a key
scoped to the registration the call was made in (a new registration starts afresh; a
registration's own key has no scope). A retry with the same body gets the first response
back and changes nothing; the same id with another body is a conflict, naming
``request_id``.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from olsf.service.errors import Conflict
from olsf.service.state_store import RequestKey, Store
from olsf.service.warehouse_log import Warehouse


def scoped(warehouse: Warehouse, request_id: str) -> RequestKey:
    """A call's request_id within its warehouse's registration."""
    return RequestKey(warehouse.generation, request_id)


def registration_key(request_id: str) -> RequestKey:
    """A registration's request_id: no registration scopes it (it makes the next one)."""
    return RequestKey(None, request_id)


def prior(store: Store, warehouse_id: str, key: RequestKey, digest: str) -> dict[str, Any] | None:
    """The first response to this request (None: not seen); Conflict if its body differed."""
    found = store.request(warehouse_id, key)
    if found is None:
        return None
    if found["digest"] != digest:
        raise Conflict(f"request_id {key.request_id!r} was used before with a different body", "request_id")
    return found["response"]


def record(digest: str, response: BaseModel) -> dict[str, Any]:
    """What the store keeps of a request, for :func:`prior` to answer a retry."""
    return {"digest": digest, "response": response.model_dump(mode="json")}
