"""One onnxruntime session per policy head, tuned for the tail latency of single requests.

One intra-op thread and sequential execution: a head scores a few dozen candidates, where
thread hand-offs cost more than they save, and the service runs requests side by side.
``cancel`` (from another thread) stops an in-flight run through ``RunOptions.terminate``;
a deadline is checked before every run.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import onnxruntime as ort

from olsf.features import READ_WIDTH, Observation
from olsf.features.observation import pad_rows
from olsf.policies.learned import model_store
from olsf.simulator.budget import NO_DEADLINE, Deadline
from olsf.simulator.policy_protocol import DeadlineExceeded

MASKED = -1e9  # an invalid row's log-probability (the exported model's own value for it)


class OnnxHead:
    """A trained policy head (one stage, one system) in an onnxruntime session."""

    def __init__(self, data: bytes, manifest: dict, *, intra_op_threads: int = 1):
        options = ort.SessionOptions()
        options.intra_op_num_threads = intra_op_threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3
        self.session = ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])
        self.manifest = manifest
        self.k: int = manifest["k"]
        # a head of an older feature schema reads the prefix of today's columns it was trained on
        # (a manifest that names no schema and stage: every column)
        schema, stage = manifest.get("feature_schema"), manifest.get("stage")
        self.width: int | None = READ_WIDTH[schema][stage] if schema in READ_WIDTH and stage else None
        self._active: ort.RunOptions | None = None
        self._lock = threading.Lock()

    @classmethod
    def load(
        cls,
        store: str | Path,
        system: str,
        stage: str,
        *,
        version: str | None = None,
        channel: str = "current",
        intra_op_threads: int = 1,
    ) -> OnnxHead:
        data, manifest = model_store.load(store, system, stage, version, channel)
        return cls(data, manifest, intra_op_threads=intra_op_threads)

    def log_probs(self, obs: Observation, deadline: Deadline = NO_DEADLINE) -> np.ndarray:
        """Log-probabilities over the observation's rows (invalid rows ``MASKED``)."""
        return self.log_probs_many([obs], deadline)[0]

    def log_probs_many(self, observations: list[Observation], deadline: Deadline = NO_DEADLINE) -> list[np.ndarray]:
        """:meth:`log_probs` of each observation, in one batched run of their valid rows only:
        no row attends to an invalid one and the softmax gives it nothing, so an invalid row
        changes no valid row's score and only costs time (a hold question's row 0, a tote
        demand's skip row while stored totes are left)."""
        valid = [np.flatnonzero(o.mask) for o in observations]
        cont, kind, mask = pad_rows(
            [o.cont[v, : self.width] for o, v in zip(observations, valid)],
            [o.kind[v] for o, v in zip(observations, valid)],
            [np.ones(len(v), bool) for v in valid],
        )
        out = self.run({"cont": cont, "kind": kind, "mask": mask}, deadline)
        logps = []
        for o, v, row in zip(observations, valid, out):
            logp = np.full(len(o), MASKED, np.float32)
            logp[v] = row[: len(v)]
            logps.append(logp)
        return logps

    def run(self, feed: dict[str, np.ndarray], deadline: Deadline = NO_DEADLINE) -> np.ndarray:
        if deadline.expired():
            raise DeadlineExceeded("deadline passed before a model run")
        options = ort.RunOptions()
        with self._lock:
            self._active = options
        try:
            return self.session.run(None, feed, options)[0]
        except Exception as exc:
            if options.terminate:
                raise DeadlineExceeded("model run terminated") from None
            raise RuntimeError(f"model run failed: {exc}") from exc
        finally:
            with self._lock:
                self._active = None

    def cancel(self) -> None:
        with self._lock:
            if self._active is not None:
                self._active.terminate = True
