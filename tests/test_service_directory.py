"""The warehouse directory (service/directory.py) under a store that is slow, down, or holds
a log that cannot be replayed: a broken warehouse is refused from its mark (never replayed
per request) until it is registered again, here or in another process; one warehouse's slow
rebuild holds up no other's, nor a registration; recovery waits for a store that is down and
ends ready; a registration says whether it replaced a stored warehouse, rebuilt or not.

"Another process" here is a second service over the same in-process store."""

from __future__ import annotations

import threading

from fastapi.testclient import TestClient
from service_helpers import client, register
from waiting import wait_until

from olsf.policies.registry import make_policy
from olsf.service.errors import Unavailable
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore

SETTINGS = Settings(policy="csgh", deadline_ms=30_000)


class Gated(MemoryStore):
    """An in-process store whose loads of a warehouse can be held at a gate (a slow store),
    and which can be down (every read refused, as a Redis away is)."""

    def __init__(self) -> None:
        super().__init__()
        self.gates: dict[str, threading.Event] = {}  # warehouse -> its loads wait for this
        self.waiting: set[str] = set()  # the warehouses whose load waits at its gate now
        self.loads: dict[str, int] = {}
        self.down = threading.Event()
        self.refused = 0

    def _answer(self) -> None:
        if self.down.is_set():
            self.refused += 1
            raise Unavailable("the store cannot be reached (down in this test)")

    def ping(self) -> None:
        self._answer()

    def ids(self):
        self._answer()
        return super().ids()

    def load(self, warehouse_id, *, snapshot=True):
        self._answer()
        self.loads[warehouse_id] = self.loads.get(warehouse_id, 0) + 1
        gate = self.gates.get(warehouse_id)
        if gate is not None:
            self.waiting.add(warehouse_id)
            gate.wait()
            self.waiting.discard(warehouse_id)
        return super().load(warehouse_id, snapshot=snapshot)


def _counting(built: list[str]):
    """C-SGH, counting the policies built (one per warehouse built: registered, rebuilt or replayed)."""

    def factory(instance):
        built.append(instance.name)
        return make_policy("csgh")

    return factory


def _spawn(target) -> threading.Thread:
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread


def _corrupt(store: MemoryStore, wid: str) -> None:
    store.load(wid).log[0]["decision"]["robot_plans"] = "garbage"  # (the in-process store's own entry)


def test_a_log_another_process_wrote_that_cannot_be_replayed_is_refused_from_its_mark():
    store = MemoryStore()
    built: list[str] = []
    service = build_service(SETTINGS, store=store, policy_factory=_counting(built))  # nothing stored yet
    here = TestClient(create_app(service))
    elsewhere = client(store=store)
    register(elsewhere, "bad")
    assert elsewhere.post("/v1/warehouses/bad:assign", json={"request_id": "a1"}).status_code == 200
    _corrupt(store, "bad")

    first = here.post("/v1/warehouses/bad:assign", json={"request_id": "a2"})
    assert first.status_code == 503 and first.json()["error"]["code"] == "unavailable"
    assert "'bad'" in first.json()["error"]["message"] and "log entry 0" in first.json()["error"]["message"]
    assert first.json()["error"]["field"] == "warehouse_id"
    replays = len(built)
    for _ in range(3):
        again = here.get("/v1/warehouses/bad")
        assert again.status_code == 503 and again.json()["error"]["code"] == "unavailable"
    assert len(built) == replays  # refused from the mark: the log is not replayed per request

    # registered again by the other process: this one serves that registration
    register(elsewhere, "bad", rid="r-2")
    assert here.get("/v1/warehouses/bad").json()["decisions"] == 0
    assert here.post("/v1/warehouses/bad:assign", json={"request_id": "a3"}).json()["epoch"] == 1


def test_a_broken_warehouse_registered_again_here_is_served_again():
    store = MemoryStore()
    service = build_service(SETTINGS, store=store)
    here = TestClient(create_app(service))
    elsewhere = client(store=store)
    register(elsewhere, "bad")
    elsewhere.post("/v1/warehouses/bad:assign", json={"request_id": "a1"})
    _corrupt(store, "bad")
    assert here.get("/v1/warehouses/bad").status_code == 503
    again = register(here, "bad", rid="r-2")
    assert again.status_code == 200 and again.json()["replaced"] is True
    assert here.post("/v1/warehouses/bad:assign", json={"request_id": "a2"}).json()["epoch"] == 1


def test_a_slow_load_holds_up_neither_another_warehouse_nor_a_registration():
    """A warehouse's rebuild waits for its store load outside the lock every recovery takes:
    another warehouse is rebuilt meanwhile, and a registration of the slow one goes through
    and wins over the copy its rebuild then finishes (dropped, never served)."""
    store = Gated()
    first = client(store=store)
    for wid in ("slow", "fast"):
        register(first, wid)
        assert first.post(f"/v1/warehouses/{wid}:assign", json={"request_id": "a1"}).status_code == 200
    service = build_service(SETTINGS, store=store, recover=False)  # restarted
    here = TestClient(create_app(service))
    assert service.directory.find_stored() == ["fast", "slow"]  # as recovery starts
    gate = store.gates["slow"] = threading.Event()
    got: dict[str, object] = {}
    try:
        slow = _spawn(lambda: got.update(slow=service.summary("slow")))
        wait_until(lambda: "slow" in store.waiting, "the slow load waits at its gate", alive=slow.is_alive)
        fast = _spawn(lambda: got.update(fast=service.summary("fast")))
        wait_until(lambda: "fast" in got, "the other warehouse is rebuilt meanwhile", alive=fast.is_alive)
        registering = _spawn(lambda: got.update(registered=register(here, "slow", rid="r-2")))
        wait_until(lambda: "registered" in got, "a registration goes through meanwhile", alive=registering.is_alive)
        assert "slow" in store.waiting  # (all that while)
    finally:
        gate.set()
    slow.join()
    assert got["registered"].json()["replaced"] is True  # type: ignore[attr-defined]
    assert got["slow"].decisions == 0  # type: ignore[attr-defined]  # the new registration's, not the rebuilt copy
    assert service.summary("slow").decisions == 0 and service.summary("fast").decisions == 1
    assert store.loads["slow"] == 1  # rebuilt once, its copy dropped: not rebuilt again after


def test_recovery_waits_for_a_store_that_is_down_and_ends_ready():
    store = Gated()
    first = client(store=store)
    register(first, "w")
    first.post("/v1/warehouses/w:assign", json={"request_id": "a1"})
    service = build_service(SETTINGS, store=store, recover=False)  # restarted while the store is away
    here = TestClient(create_app(service))
    store.down.set()
    recovery = _spawn(service.recover)  # as ``olsf serve`` runs it
    wait_until(lambda: store.refused >= 1, "recovery finds the store down", alive=recovery.is_alive)
    assert here.get("/readyz").status_code == 503
    assert here.get("/v1/warehouses/w").status_code == 503  # the store is away: not a 404
    store.down.clear()
    wait_until(
        lambda: here.get("/readyz").status_code == 200,
        "ready once the store is back",
        alive=lambda: recovery.is_alive() or service.ready,
    )
    recovery.join()
    assert set(service.warehouses) == {"w"} and here.get("/v1/warehouses/w").json()["decisions"] == 1


def test_a_warehouse_the_store_lost_while_down_is_rebuilt_once_it_is_back():
    """A request for a warehouse not rebuilt yet, while the store is down: 503, and it stays
    to be rebuilt (the next request does it), not forgotten."""
    store = Gated()
    first = client(store=store)
    register(first, "w")
    first.post("/v1/warehouses/w:assign", json={"request_id": "a1"})
    service = build_service(SETTINGS, store=store, recover=False)
    here = TestClient(create_app(service))
    assert service.directory.find_stored() == ["w"]
    store.down.set()
    assert here.get("/v1/warehouses/w").status_code == 503
    store.down.clear()
    assert here.get("/v1/warehouses/w").json()["decisions"] == 1
    assert service.directory.find_stored() == []


def test_a_registration_says_it_replaced_a_stored_warehouse_not_rebuilt_here():
    store = MemoryStore()
    first = client(store=store)
    register(first, "w")
    service = build_service(SETTINGS, store=store, recover=False)  # restarted, its recovery not run yet
    here = TestClient(create_app(service))
    assert service.directory.find_stored() == ["w"]
    assert register(here, "w", rid="r-2").json()["replaced"] is True
    register(first, "other")  # registered by another process after this one's recovery
    assert register(here, "other", rid="r-2").json()["replaced"] is True
    assert register(here, "new", rid="r-1").json()["replaced"] is False
    assert register(here, "new", rid="r-1").json()["replaced"] is False  # its retry: the first answer
