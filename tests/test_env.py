"""The PettingZoo view of the simulator: API contract, determinism, return = -z_final."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from simulator.env import AGENTS, WarehouseParallelEnv  # noqa: E402
from simulator.instances import generate  # noqa: E402
from simulator.model import STORAGE  # noqa: E402

SYSTEMS = ("hai", "exotec")


def greedy(obs) -> dict[str, int]:
    return {a: 1 if o["action_mask"][1] else 0 for a, o in obs.items()}


def random_actions(obs, rng: np.random.Generator) -> dict[str, int]:
    return {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}


def check_views(env: WarehouseParallelEnv, obs) -> None:
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)
        assert o["action_mask"][0] == 1
        assert o["action_mask"].sum() == 1 + len(env.candidate_keys(agent))
    assert env.state_space.contains(env.state())


@pytest.mark.parametrize("system", SYSTEMS)
def test_parallel_api(system):
    parallel_api_test(WarehouseParallelEnv("S-1", system), num_cycles=200)


def test_spaces_are_stable_objects():
    env = WarehouseParallelEnv("S-1", k_candidates=4)
    for agent in AGENTS:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).n == 5
        assert env.observation_space(agent)["observation"].shape == (4 * 6,)
    env.reset(seed=3)
    assert env.state().shape == env.state_space.shape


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
            obs, rewards, *_ = env.step(random_actions(obs, rng))
            ret += rewards["order"]
        assert ret == -env.sim.summary()["z_final"]


def test_all_no_action_on_an_idle_warehouse_truncates():
    env = WarehouseParallelEnv("S-1")
    env.reset(seed=0)  # static set: every order is pending at t = 0, nothing is scheduled
    obs, rewards, terminated, truncated, infos = env.step(dict.fromkeys(AGENTS, 0))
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
    bad = int(np.flatnonzero(obs["robot"]["action_mask"] == 0)[0])
    with pytest.raises(ValueError, match="robot"):
        env.step({"order": 0, "tote": 0, "robot": bad})


def test_explicit_instance_is_used():
    instance = generate("S-1", "exotec", 7)
    env = WarehouseParallelEnv("S-9", "hai", instance=instance)
    env.reset(seed=1)
    assert env.sim.instance is instance


def test_one_step_applies_order_tote_robot_into_one_decision():
    env = WarehouseParallelEnv("S-2")
    env.reset(seed=0)
    order, station = env.candidate_keys("order")[0]
    assert env.candidate_keys("tote") == []  # nothing is open yet, no tote is needed
    env.step({"order": 1, "tote": 0, "robot": 0})
    state = env.sim.state
    assert state.orders[order].status == "open" and state.orders[order].station == station
    assert state.now == 0.0  # someone acted: still the same epoch
    tote, dest = env.candidate_keys("tote")[0]
    env.step({"order": 0, "tote": 1, "robot": 0})
    assert state.totes[tote].move.dest == dest
    robot, moved = env.candidate_keys("robot")[0]
    assert moved == tote
    env.step({"order": 0, "tote": 0, "robot": 1})
    assert state.totes[tote].robot == robot and robot not in state.idle_robots


def test_tote_choice_invalidated_by_the_order_choice_is_no_action():
    """A return of a tote that the order opened in the same step needs is dropped."""
    env = WarehouseParallelEnv("S-3")
    obs, _ = env.reset(seed=0)
    state = env.sim.state
    while env.agents:
        for i, (oid, sid) in enumerate(env.candidate_keys("order")):
            for j, (tid, dest) in enumerate(env.candidate_keys("tote")):
                tote = state.totes[tid]
                if dest == STORAGE and tote.station == sid and tote.qty > 0 and state.orders[oid].remaining.get(tote.sku, 0) > 0:
                    env.step({"order": i + 1, "tote": j + 1, "robot": 0})
                    assert state.orders[oid].status == "open"
                    assert tote.move is None and tote.station == sid
                    return
        obs, *_ = env.step(greedy(obs))
    pytest.fail("no step where an order choice invalidates a tote return")
