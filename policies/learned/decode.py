"""Decoding a stage subproblem with a policy head: greedy, or beam search.

Steps with a single valid action are taken without asking the model. Beam search keeps
the ``width`` partial solutions of highest summed log-probability, scores all of them in
one batched model run per step (so a beam costs little more latency than greedy), and
returns the finished solution that is best on the stage's own objective (``score``, lower
is better), the greedy one included, so a wider beam is never worse than greedy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from olsf.policies.learned.onnx_head import OnnxHead
from olsf.simulator.budget import NO_DEADLINE, Deadline


def greedy(sub, model: OnnxHead, deadline: Deadline = NO_DEADLINE):
    while not sub.done:
        obs = sub.observe(model.k)
        valid = np.flatnonzero(obs.mask)
        choice = valid[0] if len(valid) == 1 else int(np.argmax(model.log_probs(obs, deadline)))
        sub.apply(obs.keys[choice])
    return sub


def beam(sub, model: OnnxHead, width: int, score: Callable, deadline: Deadline = NO_DEADLINE):
    if width <= 1:
        return greedy(sub, model, deadline)
    finished = [(score(s := greedy(sub.clone(), model, deadline)), 0.0, s)]
    beams: list[tuple[float, Any]] = [(0.0, sub)]  # (log-probability, a features subproblem)
    while beams:
        expansions, asked = [], []
        for logp, s in beams:
            if s.done:
                finished.append((score(s), -logp, s))
                continue
            obs = s.observe(model.k)
            valid = np.flatnonzero(obs.mask)
            if len(valid) == 1:
                expansions.append((logp, s, obs.keys[valid[0]]))
            else:
                asked.append((logp, s, obs, valid))
        if asked:
            out = model.log_probs_many([a[2] for a in asked], deadline)
            for (logp, s, obs, valid), lp in zip(asked, out):
                for a in valid[np.argsort(-lp[valid], kind="stable")][:width]:
                    expansions.append((logp + float(lp[a]), s, obs.keys[a]))
        expansions.sort(key=lambda e: -e[0])
        beams = []
        for logp, s, key in expansions[:width]:
            child = s.clone()
            child.apply(key)
            beams.append((logp, child))
    return min(finished, key=lambda f: (f[0], f[1]))[2]
