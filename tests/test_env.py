"""The PettingZoo view of the simulator: the AEC API contract, the env is the online pipeline
(the heads' choices give bq's trace), the return is -z_final, determinism, bad actions."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import api_test

from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.training.env import AGENTS, WarehouseEnv

SYSTEMS = ("hai", "exotec")


def first_valid(obs, rng=None) -> int:
    valid = np.flatnonzero(obs["action_mask"])
    return int(valid[1] if len(valid) > 1 else valid[0])


def random_valid(obs, rng: np.random.Generator) -> int:
    return int(rng.choice(np.flatnonzero(obs["action_mask"])))


def play(env: WarehouseEnv, choose, seed: int = 0, rng=None) -> dict:
    """One episode; the sum of rewards one agent received, and what the env saw."""
    env.reset(seed=seed)
    total, steps = 0.0, 0
    for agent in env.agent_iter():
        obs, _, term, trunc, _ = env.last()
        if term or trunc:
            env.step(None)
            continue
        assert env.observation_space(agent).contains(obs) and agent == env.ask.stage
        assert env.state_space.contains(env.state())
        env.step(choose(obs, rng))
        total += env.rewards[agent]
        steps += 1
    return {"return": total, "steps": steps, "z": env.z, "finished": env.sim.state.finished}


def test_pettingzoo_api():
    api_test(WarehouseEnv("S-2", "hai"), num_cycles=300)


@pytest.mark.parametrize("system", SYSTEMS)
def test_return_is_minus_z_final(system):
    out = play(WarehouseEnv("S-4", system), first_valid)
    assert out["finished"] and out["steps"] > 0
    assert out["return"] == -out["z"] and out["z"] > 0


@pytest.mark.parametrize("system", SYSTEMS)
def test_random_valid_actions_keep_the_warehouse_feasible(system):
    """Every masked-valid action is applied and the simulator's feasibility check accepts
    every decision; the return still counts each committed move once."""
    env = WarehouseEnv("S-2", system, max_steps=20_000)
    out = play(env, random_valid, seed=3, rng=np.random.default_rng(0))
    assert out["finished"] and out["return"] == -env.moves_committed == -out["z"]


def test_the_env_is_the_online_pipeline(tmp_path):
    """Driven by the shipped heads' greedy choices, the env makes bq's decisions: same trace."""
    ort = pytest.importorskip("onnxruntime")  # noqa: F841
    from olsf.policies.learned.model_store import DEFAULT_STORE
    from olsf.policies.learned.onnx_head import OnnxHead
    from olsf.policies.registry import make_policy

    for system in SYSTEMS:
        heads = {stage: OnnxHead.load(DEFAULT_STORE, system, stage) for stage in AGENTS}
        env = WarehouseEnv("S-6", system, trace=True)

        def greedy(obs, rng, env=env, heads=heads):
            o = env.ask.sub.observe(heads[env.ask.stage].k)
            valid = np.flatnonzero(o.mask)
            return int(valid[0]) if len(valid) == 1 else int(np.argmax(heads[env.ask.stage].log_probs(o)))

        play(env, greedy, seed=4)
        env.sim.write_trace(tmp_path / "env.jsonl")
        sim = Simulation(generate("S-6", system, 4), make_policy("bq", system=system), seed=4, trace=True)
        sim.run()
        sim.write_trace(tmp_path / "bq.jsonl")
        ours, theirs = ((tmp_path / f).read_text().splitlines() for f in ("env.jsonl", "bq.jsonl"))
        assert ours[1:] == theirs[1:], system  # all but the header (policy name)


def test_same_seed_same_episode(tmp_path):
    traces = []
    for run in range(2):
        env = WarehouseEnv("S-3", "exotec", trace=True)
        play(env, random_valid, seed=1, rng=np.random.default_rng(7))
        env.sim.write_trace(tmp_path / f"{run}.jsonl")
        traces.append((tmp_path / f"{run}.jsonl").read_bytes())
    assert traces[0] == traces[1]


def test_a_masked_action_is_an_error():
    env = WarehouseEnv("S-1", "hai")
    env.reset(seed=0)
    mask = env.observe(env.agent_selection)["action_mask"]
    with pytest.raises(ValueError, match="not valid"):
        env.step(int(np.flatnonzero(mask == 0)[0]))


def test_the_critic_state_is_padded_to_the_set_and_sees_no_order_early():
    env = WarehouseEnv("L-1", "hai", max_stations=8, max_robots=12)
    env.reset(seed=0)
    state = env.state()
    assert state.shape == env.state_space.shape
    instance = generate("L-1", "hai", 0)
    arrived = sum(o.arrival_s <= env.sim.state.now for o in instance.orders)
    assert state[2] == len(instance.orders) - arrived  # orders still to come: a count only


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="unknown instance set"):
        WarehouseEnv("X-1")
    with pytest.raises(ValueError, match="at least 1"):
        WarehouseEnv("S-1", k={"order": 0})
