"""Large requests handled in pieces, so that no one call holds the GIL (and with it every
other request of the process) for long.

A registration of 60,000 totes is 4 MB of JSON and millions of objects. Built in one go it
held every other request for hundreds of milliseconds: the cyclic collector's full
collections over the new objects, and single calls that dump or hash the whole request.
While a request is parsed and built the collector is paused (what it builds is long-lived
and frozen out of the collector afterwards, ``gc.freeze``), and its long lists are dumped
and hashed an item, or a chunk, at a time, with the same result as in one go.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import json
import threading
from collections.abc import Iterator
from typing import Any

from pydantic import BaseModel

_paused = 0  # requests being built with the cyclic collector paused
_paused_lock = threading.Lock()
_was_enabled = True


@contextlib.contextmanager
def collector_paused():
    """No cyclic collection while a large request is parsed and built (a registration of
    60,000 totes allocates millions of objects, and each full collection they set off held
    the GIL, so every other request, for hundreds of milliseconds). What it builds is long-lived
    and frozen out of the collector afterwards; reference counting still frees the rest."""
    global _paused, _was_enabled
    with _paused_lock:
        if _paused == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _paused += 1
    try:
        yield
    finally:
        with _paused_lock:
            _paused -= 1
            if _paused == 0 and _was_enabled:
                gc.enable()


#: a list longer than this is dumped and hashed an item at a time (``dump_in_pieces``)
LONG_LIST = 1_000


def dump_in_pieces(model: BaseModel, *, exclude_unset: bool = False, exclude: frozenset = frozenset()) -> dict:
    """``model.model_dump(mode="json")``, its long lists of models dumped an item at a time:
    one dump of a registration of 60,000 totes is one call that holds the GIL (and every
    other request) for about 100 ms; these are many short ones."""
    out: dict[str, Any] = {}
    for name in type(model).model_fields:
        if name in exclude or (exclude_unset and name not in model.model_fields_set):
            continue
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            out[name] = dump_in_pieces(value, exclude_unset=exclude_unset)
        elif isinstance(value, dict):  # a JSON object kept as it came (a registration's instance): its own dump
            out[name] = value
        elif isinstance(value, list) and len(value) > LONG_LIST and isinstance(value[0], BaseModel):
            out[name] = [item.model_dump(mode="json", exclude_unset=exclude_unset) for item in value]
        else:
            out[name] = model.model_dump(mode="json", include={name}, exclude_unset=exclude_unset)[name]
    return out


def _canonical(data) -> Iterator[str]:
    """``json.dumps(data, sort_keys=True, separators=(",", ":"))`` in pieces (the same text)."""
    if isinstance(data, dict):
        yield "{"
        for k, key in enumerate(sorted(data)):
            yield ("," if k else "") + json.dumps(key) + ":"
            yield from _canonical(data[key])
        yield "}"
    elif isinstance(data, list) and len(data) > LONG_LIST:
        yield "["
        for start in range(0, len(data), LONG_LIST):  # "[a,b]"[1:-1] is "a,b"
            yield ("," if start else "") + _dumps(data[start : start + LONG_LIST])[1:-1]
        yield "]"
    else:
        yield _dumps(data)


def _dumps(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def digest(request) -> str:
    """The operation and what the client sent (an absent optional field and its default are
    different requests; so are an events call and an assign with the same body), hashed: a
    request without a long list or a JSON object kept as it came (every assign but the
    largest) in one dump, which costs a fifth of dumping it field by field; a larger one in
    pieces (``dump_in_pieces``), with the same result."""
    operation = type(request).__name__
    if not any(_large(getattr(request, name)) for name in type(request).model_fields):
        body = request.model_dump(mode="json", exclude_unset=True, exclude={"request_id"})
        return hashlib.sha256(_dumps({"operation": operation, "body": body}).encode()).hexdigest()
    body = dump_in_pieces(request, exclude_unset=True, exclude=frozenset({"request_id"}))
    digest = hashlib.sha256()
    for piece in _canonical({"operation": operation, "body": body}):
        digest.update(piece.encode())
    return digest.hexdigest()


def _large(value) -> bool:
    return isinstance(value, dict) or (isinstance(value, list) and len(value) > LONG_LIST)
