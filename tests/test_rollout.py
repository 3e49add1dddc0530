"""The rollout probe: futures are resampled from what arrived, never read; an episode completes."""

import dataclasses

import numpy as np

from olsf.policies.compose import csgh
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.training.rollout import resample_future, run_probe


def cut(n: int):
    instance = generate("L-1", "exotec", 0)
    return dataclasses.replace(instance, orders=instance.orders[:n])


def test_resampled_futures_come_from_arrived_orders_only():
    instance = cut(30)
    sim = Simulation(instance, None, seed=0)
    policy = csgh()
    policy.reset(instance, 0)
    while sim.state.orders_arrived < 12:
        assert sim.next_epoch()
        sim.submit(policy.decide(sim.state))
    arrived = {o.id: o.order.lines for o in sim.state.orders.values()}
    future = [o.id for o in sim.orders_to_come()]
    assert future and not set(future) & set(arrived)
    resample_future(sim, np.random.default_rng(0))
    assert [o.id for o in sim.orders_to_come()] == future
    for order in sim.orders_to_come():
        assert order.lines in arrived.values()  # the lines of an order that has arrived
        assert order.arrival_s >= sim.state.now
    # the arrival events moved with them: the copy runs to the end on its new future
    while sim.next_epoch():
        sim.submit(policy.decide(sim.state))
    assert sim.state.orders_done == len(instance.orders)


def test_the_probe_finishes_an_episode_and_says_what_it_chose():
    instance = cut(15)
    out = run_probe(instance, seed=0, samples=1)
    assert out.summary.orders_done == 15 and out.summary.z_final >= out.summary.lb_z
    assert sum(out.chosen.values()) == out.summary.epochs


def test_only_orders_still_to_come_can_be_replaced():
    import pytest

    instance = cut(30)
    sim = Simulation(instance, None, seed=0)
    while sim.state.orders_arrived < 5:
        assert sim.next_epoch()
    arrived = next(o.order for o in sim.state.orders.values())
    with pytest.raises(ValueError, match="not one still to come"):
        sim.replace_future_orders([arrived])
    future = sim.orders_to_come()[0]
    with pytest.raises(ValueError, match="in the past"):
        sim.replace_future_orders([dataclasses.replace(future, arrival_s=-1.0)])
