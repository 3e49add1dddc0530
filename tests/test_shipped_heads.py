"""Every shipped head scores alike in onnxruntime and in PyTorch, on the observations it
meets online.

The shipped heads are those the wheel carries: the ``current``, ``default-profile``,
``mappo`` and ``ippo`` channels of both systems, every stage a channel names, hold
included. Each drives the first 120 epochs of an L-1 shift as ``bq`` on its channel; every model feed it asks is
scored again by the torch head rebuilt from the same ONNX weights
(``training.imitation.export.head_from_onnx``). On the valid rows the log-probabilities
agree to 1e-4 (and 1e-5 of their size), and the two pick the same row wherever the best two are further apart than
that (a near tie may fall either way).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from olsf.policies.learned import model_store  # noqa: E402
from olsf.policies.learned.bq import bq  # noqa: E402
from olsf.policies.learned.model_store import DEFAULT_STORE  # noqa: E402
from olsf.policies.learned.onnx_head import OnnxHead  # noqa: E402
from olsf.simulator.instances import generate  # noqa: E402
from olsf.simulator.simulation import Simulation, Stall  # noqa: E402
from olsf.stages.spec import STAGE_NAMES as STAGES  # noqa: E402
from olsf.training.imitation.export import head_from_onnx  # noqa: E402

pytestmark = pytest.mark.slow  # every shipped head over the first epochs of a shift

CHANNELS = ("current", "default-profile", "mappo", "ippo")
FEEDS_PER_STAGE = 40
EPOCHS = 120
TOLERANCE = 1e-4


def _stages(system: str, channel: str) -> tuple[str, ...]:
    return tuple(s for s in STAGES if (DEFAULT_STORE / system / s / channel).is_file())


@pytest.mark.parametrize("channel", CHANNELS)
@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_shipped_heads_score_alike_in_onnxruntime_and_torch(system, channel, monkeypatch):
    stages = _stages(system, channel)
    assert stages, f"no {channel} head shipped for {system}"
    feeds: dict[str, list[tuple[dict, np.ndarray]]] = {s: [] for s in stages}
    original = OnnxHead.run

    def recording(self, feed, deadline=None):
        out = original(self, feed, deadline)
        kept = feeds[self.manifest["stage"]]
        if len(kept) < FEEDS_PER_STAGE:
            kept.append(({k: v.copy() for k, v in feed.items()}, out.copy()))
        return out

    monkeypatch.setattr(OnnxHead, "run", recording)
    policy = bq(system, stages=stages, channel=channel, name=f"bq@{channel}")
    with contextlib.suppress(Stall):  # the first epochs of the shift are enough feeds
        Simulation(generate("L-1", system, 0), policy, seed=0, max_epochs=EPOCHS).run()
    for stage in stages:
        assert feeds[stage], f"the {stage} head was never asked"
        data, manifest = model_store.load(DEFAULT_STORE, system, stage, None, channel)
        head = head_from_onnx(data, manifest["model"])
        for feed, got in feeds[stage]:
            with torch.no_grad():
                want = head(*(torch.from_numpy(feed[k]) for k in ("cont", "kind", "mask"))).numpy()
            for g, w, mask in zip(got, want, feed["mask"]):
                # (a row the head all but rules out scores in the hundreds: float32's step there is 6e-5)
                assert np.allclose(g[mask], w[mask], rtol=1e-5, atol=TOLERANCE), (system, channel, stage)
                top = np.sort(w[mask])[::-1]
                if len(top) > 1 and top[0] - top[1] > TOLERANCE:
                    assert np.argmax(np.where(mask, g, -np.inf)) == np.argmax(np.where(mask, w, -np.inf))
