"""The PettingZoo view of the simulator: API contract, determinism, return = -z_final, and
one encoder: every agent's rows are what :mod:`olsf.features.online` builds for the same draft."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test

from olsf.features.online import (
    LiveMove,
    order_subproblem,
    robot_subproblem,
    tote_subproblem,
    waiting_demand,
)
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.instances import generate
from olsf.simulator.state import fcfs_key
from olsf.training.env import AGENTS, N_FEATURES, WarehouseParallelEnv, tote_view

SYSTEMS = ("hai", "exotec")


def greedy(obs) -> dict[str, int]:
    return {a: 1 if o["action_mask"][1] else 0 for a, o in obs.items()}


def random_actions(obs, rng: np.random.Generator) -> dict[str, int]:
    return {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}


def rows(env: WarehouseParallelEnv, agent: str, o) -> tuple[np.ndarray, np.ndarray]:
    """The padded observation back as (kind, cont) per row."""
    table = o["observation"].reshape(env.k + 1, N_FEATURES[agent] + 1)
    return table[:, 0], table[:, 1:]


def check_views(env: WarehouseParallelEnv, obs) -> None:
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)
        mask, n = o["action_mask"], 1 + len(env.candidate_keys(agent))
        assert mask.any()  # never a fully masked row set
        assert not mask[n:].any()  # padding is masked
        if n == 1:
            assert mask[0] == 1  # nothing to decide: row 0 alone, valid
        kind, cont = rows(env, agent, o)
        assert not kind[n:].any() and not cont[n:].any()
        assert np.isfinite(o["observation"]).all()
    assert env.state_space.contains(env.state())


def first_orders(n: int):
    """S-1 (hai, seed 0) cut to its first ``n`` orders; one fits the later stations' slots,
    so the order agent may pass."""
    instance = generate("S-1", "hai", 0)
    return dataclasses.replace(instance, orders=instance.orders[:n])


def expected(draft: DecisionDraft, agent: str, k: int):
    """(observation, row keys) of the env's subproblem choice (training/env.py docstring),
    made here straight from features.online; None where the agent has nothing to decide."""
    state = draft.state
    stations = sorted(state.stations.values(), key=lambda s: s.id)
    if agent == "order":
        free = [s for s in stations if draft.free_slots(s) > 0]
        if not free:
            return None
        pool = sorted(draft.pending_orders(), key=fcfs_key)
        obs = order_subproblem(
            draft, free[0], pool, [draft.free_slots(s) for s in free[1:]], close_allowed=True
        ).observe(k)
        return obs, [(oid, free[0].id) for oid in obs.keys[1:]]
    if agent == "tote":
        demands = [
            (s, sku, gap)
            for s in stations
            if draft.buffer_room(s) > 0
            for sku, gap in sorted(draft.uncovered(s).items())
        ]
        for station, sku, gap in demands:
            if draft.available(sku):
                later = waiting_demand(draft).get(sku, 0)
                obs = tote_subproblem(draft, station, sku, gap, draft.available(sku), later).observe(k)
                return obs, [(tid, station.id) for tid in obs.keys[1:]]
        return None
    tasks = [LiveMove(state, state.totes[t], m.dest, existing=True) for t, m in draft.waiting_moves.items()]
    sub = robot_subproblem(draft, draft.idle_robots(), tasks, trip_limit=1)
    if sub.done:
        return None
    obs = sub.observe(k)
    return obs, [(sub.current.id, tasks[i].tote.id) for _, i in obs.keys[1:]]


@pytest.mark.parametrize("system", SYSTEMS)
def test_parallel_api(system):
    parallel_api_test(WarehouseParallelEnv("S-1", system), num_cycles=200)


def test_spaces_are_stable_objects():
    env = WarehouseParallelEnv("S-1", k_candidates=4)
    for agent in AGENTS:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).n == 5
        assert env.observation_space(agent)["observation"].shape == (5 * (N_FEATURES[agent] + 1),)
    env.reset(seed=3)
    assert env.state().shape == env.state_space.shape


@pytest.mark.parametrize("system", SYSTEMS)
def test_rows_are_the_feature_modules(system):
    """One encoder: the env's kinds, features and masks equal features.online's on the same draft."""
    env = WarehouseParallelEnv("S-2", system, k_candidates=8)
    obs, _ = env.reset(seed=2)
    seen = dict.fromkeys(AGENTS, 0)
    while env.agents:
        draft = DecisionDraft(env.sim.state)
        for agent in AGENTS:
            want = expected(draft, agent, env.k)
            assert (want is None) == (env.view(agent).obs is None)
            if want is None:
                assert obs[agent]["action_mask"].tolist() == [1] + [0] * env.k
                continue
            seen[agent] += 1
            want_obs, want_keys = want
            kind, cont = rows(env, agent, obs[agent])
            n = len(want_obs)
            np.testing.assert_array_equal(kind[:n], want_obs.kind)
            np.testing.assert_array_equal(cont[:n], want_obs.cont)
            np.testing.assert_array_equal(obs[agent]["action_mask"][:n], want_obs.mask)
            assert env.candidate_keys(agent) == want_keys
        obs, *_ = env.step(greedy(obs))
    assert all(seen.values())


@pytest.mark.parametrize("system", SYSTEMS)
def test_same_seed_same_episode(system):
    runs = []
    for _ in range(2):
        env = WarehouseParallelEnv("S-2", system, max_steps=300)
        rng = np.random.default_rng(0)
        obs, _ = env.reset(seed=5)
        trajectory = [(obs, None)]
        while env.agents:
            obs, rewards, *_ = env.step(random_actions(obs, rng))
            trajectory.append((obs, rewards))
        runs.append(trajectory)
    assert len(runs[0]) == len(runs[1])
    for (obs_a, rew_a), (obs_b, rew_b) in zip(*runs):
        assert rew_a == rew_b
        assert obs_a.keys() == obs_b.keys()
        for agent in obs_a:
            for key in ("observation", "action_mask"):
                np.testing.assert_array_equal(obs_a[agent][key], obs_b[agent][key])


@pytest.mark.parametrize("system", SYSTEMS)
def test_greedy_episode_return_is_minus_z_final(system):
    env = WarehouseParallelEnv("S-2", system)
    obs, infos = env.reset(seed=0)
    assert infos["order"]["z"] == 0 and infos["order"]["sim_time"] == 0.0
    ret, terminated = 0.0, {}
    while env.agents:
        check_views(env, obs)
        obs, rewards, terminated, truncated, infos = env.step(greedy(obs))
        assert len(set(rewards.values())) == 1  # one team reward
        ret += rewards["order"]
    summary = env.sim.summary()
    assert all(terminated.values()) and not any(truncated.values())
    assert ret == -summary["z_final"] == -infos["robot"]["z"]
    assert summary["orders_done"] == summary["orders"]
    assert env.sim.state.finished and env.agents == []


@pytest.mark.parametrize("system", SYSTEMS)
def test_random_play_keeps_mask_and_spaces(system):
    env = WarehouseParallelEnv("S-1", system)
    rng = np.random.default_rng(1)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        ret = 0.0
        while env.agents:
            check_views(env, obs)
            obs, rewards, terminated, *_ = env.step(random_actions(obs, rng))
            ret += rewards["order"]
        assert all(terminated.values())  # the return rule lets every episode finish
        assert ret == -env.sim.summary()["z_final"]


def test_all_no_action_on_an_idle_warehouse_truncates():
    env = WarehouseParallelEnv(instance=first_orders(1))
    obs, _ = env.reset(seed=0)  # the order fits another station's slots: the order agent may pass
    assert all(o["action_mask"][0] == 1 for o in obs.values())
    _, _, terminated, truncated, infos = env.step(dict.fromkeys(AGENTS, 0))
    assert all(truncated.values()) and not any(terminated.values())
    assert infos["order"]["stalled"] and env.agents == []
    with pytest.raises(RuntimeError):
        env.step(dict.fromkeys(AGENTS, 0))


def test_max_steps_truncates():
    env = WarehouseParallelEnv("S-2", max_steps=3)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, _, terminated, truncated, _ = env.step(greedy(obs))
    assert all(truncated.values()) and not any(terminated.values()) and env.agents == []


def test_masked_action_is_rejected():
    env = WarehouseParallelEnv("S-1", k_candidates=32)
    obs, _ = env.reset(seed=0)
    assert obs["robot"]["action_mask"].tolist() == [1] + [0] * 32  # no move waits for a robot yet
    with pytest.raises(ValueError, match="robot"):
        env.step({"order": 1, "tote": 0, "robot": 1})
    assert obs["order"]["action_mask"][0] == 0  # all ten orders do not fit the later stations' slots
    with pytest.raises(ValueError, match="order"):
        env.step(dict.fromkeys(AGENTS, 0))


def test_explicit_instance_is_used():
    instance = generate("S-1", "exotec", 7)
    env = WarehouseParallelEnv("S-9", "hai", instance=instance)
    env.reset(seed=1)
    assert env.sim.instance is instance


def test_one_step_applies_order_tote_robot_into_one_decision():
    env = WarehouseParallelEnv(instance=first_orders(1))
    env.reset(seed=0)
    [(order, station)] = env.candidate_keys("order")
    assert env.candidate_keys("tote") == []  # nothing is open yet, no tote is needed
    env.step({"order": 1, "tote": 0, "robot": 0})
    state = env.sim.state
    assert state.orders[order].status == "open" and state.orders[order].station == station
    assert state.now == 0.0  # someone acted: still the same epoch
    tote, dest = env.candidate_keys("tote")[0]
    assert dest == station and state.totes[tote].where == "storage"
    env.step({"order": 0, "tote": 1, "robot": 0})
    assert state.totes[tote].move.dest == dest
    robot, moved = env.candidate_keys("robot")[0]
    assert moved == tote and robot == min(state.idle_robots)  # the first idle robot by id
    env.step({"order": 0, "tote": 1 if env.candidate_keys("tote") else 0, "robot": 1})
    assert state.totes[tote].robot == robot and robot not in state.idle_robots


def test_tote_choice_invalidated_by_the_order_choice_is_no_action():
    """The order opened in the same step puts a new demand first: the tote choice is dropped."""
    env = WarehouseParallelEnv("S-3")
    obs, _ = env.reset(seed=0)
    state = env.sim.state
    while env.agents:
        for i, (oid, sid) in enumerate(env.candidate_keys("order")):
            if not obs["order"]["action_mask"][i + 1]:
                continue
            draft = DecisionDraft(state)
            draft.open(oid, sid)
            after = tote_view(draft, env.k).valid()
            for j, (tid, dest) in enumerate(env.candidate_keys("tote")):
                if (tid, dest) not in after:
                    env.step({"order": i + 1, "tote": j + 1, "robot": 0})
                    assert state.orders[oid].status == "open"
                    assert state.totes[tid].move is None and state.totes[tid].where == "storage"
                    return
        obs, *_ = env.step(greedy(obs))
    pytest.fail("no step where an order choice invalidates a tote choice")
