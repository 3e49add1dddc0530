"""Deadline and fallbacks: a slow, failing or missing policy is answered by C-SGH, marked
``csgh-fallback`` with the reason, in the response and in the metrics; a runaway
onnxruntime run is stopped with ``RunOptions.terminate``."""

import threading
import time

import numpy as np
import pytest
from service_helpers import client, instance_json, register

from olsf.service.settings import Settings


def test_model_missing_falls_back(tmp_path):
    c = client(Settings(policy="bq", model_store=str(tmp_path / "empty")))
    register(c)
    body = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()
    assert body["fallback_reason"] == "model-missing"
    assert body["policy"] == dict.fromkeys(("order", "tote", "hold", "robot"), "csgh-fallback")
    assert body["decision"]["robot_plans"]
    metrics = c.get("/metrics").text
    assert 'olsf_fallbacks_total{reason="model-missing"} 1.0' in metrics


class SlowPolicy:
    """Takes 5 s unless it is cancelled first, as ``bq``'s heads are (``terminated`` counts the stops)."""

    name = "slow"

    def __init__(self):
        self.cancelled = threading.Event()
        self.terminated = 0

    def reset(self, instance, seed):
        pass

    def decide(self, state, deadline=None):
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            if self.cancelled.is_set():
                self.cancelled.clear()
                self.terminated += 1
                raise TimeoutError("run terminated")
            time.sleep(0.001)
        raise AssertionError("the watchdog should have cancelled this run")

    def cancel(self):
        self.cancelled.set()


def test_deadline_falls_back_and_cancels_the_run():
    slow = SlowPolicy()
    c = client(Settings(policy="slow", deadline_ms=50), policy_factory=lambda inst: slow)
    register(c)
    body = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1", "deadline_ms": 20}).json()
    assert body["fallback_reason"] == "deadline" and body["policy"]["robot"] == "csgh-fallback"
    assert body["decision"]["robot_plans"]
    assert slow.terminated == 1  # the watchdog stopped the run; it was not waited for (a time-free check)
    text = c.get("/metrics").text
    assert 'olsf_fallbacks_total{reason="deadline"} 1.0' in text
    assert 'olsf_assign_duration_seconds_count{policy="csgh-fallback",transport="rest"} 1.0' in text


def test_failing_policy_falls_back():
    class Broken:
        name = "broken"

        def reset(self, instance, seed):
            pass

        def decide(self, state, deadline=None):
            raise RuntimeError("boom")

    c = client(Settings(policy="broken"), policy_factory=lambda inst: Broken())
    register(c)
    body = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()
    assert body["fallback_reason"] == "model-error" and body["decision"]["robot_plans"]


def _endless_model() -> bytes:
    """A tiny ONNX graph whose Loop runs 10^10 times: a model that never finishes on its own."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    body = helper.make_graph(
        [helper.make_node("Identity", ["cond_in"], ["cond_out"]), helper.make_node("Add", ["x_in", "one"], ["x_out"])],
        "body",
        [
            helper.make_tensor_value_info("i", TensorProto.INT64, []),
            helper.make_tensor_value_info("cond_in", TensorProto.BOOL, []),
            helper.make_tensor_value_info("x_in", TensorProto.FLOAT, [16]),
        ],
        [
            helper.make_tensor_value_info("cond_out", TensorProto.BOOL, []),
            helper.make_tensor_value_info("x_out", TensorProto.FLOAT, [16]),
        ],
        [helper.make_tensor("one", TensorProto.FLOAT, [1], [1.0])],
    )
    graph = helper.make_graph(
        [helper.make_node("Loop", ["trips", "cond", "x"], ["y"], body=body)],
        "endless",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [16])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [16])],
        [
            helper.make_tensor("trips", TensorProto.INT64, [], [10**10]),
            helper.make_tensor("cond", TensorProto.BOOL, [], [True]),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 9
    onnx.checker.check_model(model)
    return model.SerializeToString()


class EndlessOnnxPolicy:
    """Runs the endless model like the learned heads run theirs: one session, cancel() sets RunOptions.terminate."""

    name = "endless"

    def __init__(self):
        import onnxruntime as ort

        self._ort = ort
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        options.log_severity_level = 4  # the terminated run logs an error otherwise
        self.session = ort.InferenceSession(_endless_model(), options, providers=["CPUExecutionProvider"])
        self._run = None
        self.terminated = 0

    def reset(self, instance, seed):
        pass

    def decide(self, state, deadline=None):
        self._run = self._ort.RunOptions()
        try:
            self.session.run(None, {"x": np.zeros(16, np.float32)}, self._run)
        except Exception:
            if self._run.terminate:
                self.terminated += 1
                raise TimeoutError("model run terminated") from None
            raise
        raise AssertionError("the endless model finished")

    def cancel(self):
        if self._run is not None:
            self._run.terminate = True


def test_runaway_onnx_run_is_terminated():
    policy = EndlessOnnxPolicy()
    c = client(Settings(policy="endless", deadline_ms=30), policy_factory=lambda inst: policy)
    register(c)
    body = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()  # endless: returns only if stopped
    assert body["fallback_reason"] == "deadline" and body["policy"]["order"] == "csgh-fallback"
    assert policy.terminated == 1 and body["decision"]["robot_plans"]
    assert 'olsf_fallbacks_total{reason="deadline"} 1.0' in c.get("/metrics").text


def test_runaway_run_of_a_stage_model_is_terminated():
    """The same through the heads' own runtime (``olsf.policies.learned.onnx_head.OnnxHead``): its ``cancel`` stops
    the run and it raises ``DeadlineExceeded``, which the service maps to the deadline fallback."""
    runtime = pytest.importorskip("olsf.policies.learned.onnx_head")
    model = runtime.OnnxHead(_endless_model(), {"k": 1})

    class Heads:
        name = "heads"

        def reset(self, instance, seed):
            pass

        def decide(self, state, deadline=None):
            model.run({"x": np.zeros(16, np.float32)}, deadline)
            raise AssertionError("the endless model finished")

        def cancel(self):
            model.cancel()

    c = client(Settings(policy="heads", deadline_ms=30), policy_factory=lambda inst: Heads())
    register(c)
    body = c.post("/v1/warehouses/w1:assign", json={"request_id": "a1"}).json()  # endless: returns only if stopped
    assert body["fallback_reason"] == "deadline" and body["policy"]["tote"] == "csgh-fallback"


class Gated:
    """C-SGH that, on its first call, waits for ``gate`` (holding the decision slot) and
    records, at every call, how long it was given (deadline less now, seconds)."""

    name = "gated-csgh"

    def __init__(self, gate: threading.Event, entered: threading.Event, given: list):
        from olsf.policies.registry import make_policy

        self.inner, self.gate, self.entered, self.given = make_policy("csgh"), gate, entered, given

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.given.append(None if deadline is None else deadline.left())
        if len(self.given) == 1:
            self.entered.set()
            self.gate.wait(30)
        return self.inner.decide(state)


def test_the_queue_for_a_decision_slot_does_not_spend_the_deadline():
    """One rule (docs/service.md, "the deadline contract"): the budget is the decision's own,
    counted once the request holds its warehouse and a decision slot; the waits before are
    reported (``lock_wait``, ``queue``) and spend none of it. Five simultaneous decisions
    queued for one slot: the last one's budget was gone before it ran, and C-SGH answered
    past the deadline."""
    gate, entered, given = threading.Event(), threading.Event(), []
    c = client(
        Settings(policy="csgh", deadline_ms=1000, concurrent_decisions=1),
        policy_factory=lambda instance: Gated(gate, entered, given),
    )
    register(c, "first")
    register(c, "second")
    answers = {}
    first = threading.Thread(
        target=lambda: answers.update(first=c.post("/v1/warehouses/first:assign", json={"request_id": "a"}))
    )
    first.start()
    assert entered.wait(30)  # the first decision holds the slot
    second = threading.Thread(
        target=lambda: answers.update(second=c.post("/v1/warehouses/second:assign", json={"request_id": "a"}))
    )
    second.start()
    time.sleep(1.5)  # the second queues for longer than its whole budget (1 s)
    gate.set()
    first.join(30)
    second.join(30)
    body = answers["second"].json()
    assert answers["second"].status_code == 200 and body["fallback_reason"] is None
    assert body["timing_ms"]["queue"] >= 1000  # the wait is reported,
    assert given[1] > 0.25  # and the policy got its share of the budget (half: a first decision) after it


def _bq_service(**kw):
    from olsf.service.server import build_service
    from olsf.service.state_store import MemoryStore

    return build_service(Settings(policy="bq-order", **kw), store=MemoryStore())


def _register_direct(service, wid="w1", closed=True, **kw):
    from olsf.service import schemas

    body = {"request_id": "r", "instance": instance_json(**kw), "order_book_closed": closed}
    return service.register(wid, schemas.RegisterRequest.model_validate(body))


def _assign_direct(service, wid="w1", **body):
    from olsf.service import schemas

    return service.assign(wid, schemas.AssignRequest.model_validate({"request_id": "a1", **body}))


def test_the_first_decision_is_made_at_registration():
    """service/decided_ahead.py: a registration that holds its orders decides the first
    epoch then; the first assign in that same state answers with it (no fallback, the
    primary's), and it is the decision the assign would have made."""
    from olsf.service import decision_service

    ahead = _bq_service(deadline_ms=30_000)  # (so that the reference's order head opens every slot too)
    _register_direct(ahead, name="L-1")
    first = _assign_direct(ahead)
    assert "ahead" in first.timing_ms and first.fallback_reason is None and first.policy.order == "bq-order-head"
    assert 'olsf_decided_ahead_total{outcome="used"} 1.0' in ahead.metrics.exposition().decode()
    original = decision_service.decide_ahead
    try:
        decision_service.decide_ahead = lambda *args: None
        plain = _bq_service(deadline_ms=30_000)
        _register_direct(plain, name="L-1")
        reference = _assign_direct(plain)
    finally:
        decision_service.decide_ahead = original
    assert "ahead" not in reference.timing_ms and reference.policy.order == "bq-order-head"
    assert first.decision == reference.decision


def test_a_first_decision_the_state_moved_past_is_dropped_and_its_memory_put_back():
    ahead = _bq_service()
    _register_direct(ahead, name="L-1")
    warehouse = ahead.warehouses["w1"]
    assert warehouse.ahead is not None
    moved = warehouse.policies.primary.memory()
    put_back = warehouse.ahead.memory_before
    assert moved != put_back  # deciding moved the memory (the orders it saw)
    later = _assign_direct(ahead, now_s=5.0)  # the clock moved: not the registration's state
    assert "ahead" not in later.timing_ms
    assert 'olsf_decided_ahead_total{outcome="dropped"} 1.0' in ahead.metrics.exposition().decode()
    fresh = _bq_service()
    _register_direct(fresh, "w2", name="L-1")
    assert fresh.warehouses["w2"].ahead.memory_before == put_back
    assert warehouse.policies.primary.memory() == moved  # as deciding at 5 s moves it from the put-back memory


def test_an_order_head_past_its_share_is_completed_by_the_rule_and_says_so(monkeypatch):
    """The order head out of its share of the budget: C-SGH's rule opens the slots left, the
    decision is the primary's (no fallback), and its order part says both."""
    from olsf.policies.learned import head_choosers

    monkeypatch.setattr(head_choosers, "ORDER_SHARE", 0.0)
    service = _bq_service(deadline_ms=30_000)
    _register_direct(service, name="L-1", closed=False, orders=False)  # the orders come as events
    at_start = [o for o in instance_json(name="L-1")["orders"] if o["arrival_s"] == 0.0]
    answer = _assign_direct(service, events=[{"type": "order_arrived", "t": 0.0, "order": o} for o in at_start])
    assert answer.fallback_reason is None and len(answer.decision.open_orders) > 0
    assert answer.policy.order == "bq-order-head+csgh-rule" and answer.policy.tote == answer.policy.hold == "csgh-rule"
    assert "order_rule" in answer.timing_ms and "ahead" not in answer.timing_ms
