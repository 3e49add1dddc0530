"""Expert trajectories replay into the solutions they came from."""

import json

import pytest

from olsf.stages.problems import (
    OrderStageInput,
    RobotStageInput,
    RobotTask,
    StageTote,
    ToteStageInput,
    check_order,
    check_tote,
    evaluate_order,
    evaluate_robot,
    evaluate_tote,
)
from olsf.training.expert import CLOSE, END, generate_experts, read_records


def replay_order(rec):
    inp = rec["input"]
    order_in = OrderStageInput(
        tuple((o, frozenset(k)) for o, k in inp["orders"]), tuple(map(tuple, inp["stations"])), inp["waves"]
    )
    bins, current, assignment = order_in.bins, 0, {}
    for chosen, optimal in rec["steps"]:
        assert chosen in optimal
        if chosen == CLOSE:
            current += 1
        else:
            assignment[chosen] = bins[current]
    check_order(order_in, assignment)
    return evaluate_order(order_in, assignment)


def replay_tote(rec):
    inp = rec["input"]
    tote_in = ToteStageInput(
        tuple(((b[0], b[1]), tuple(map(tuple, lines))) for b, lines in inp["bins"]),
        tuple(StageTote(**t) for t in inp["totes"]),
    )
    sku_of = {t.id: t.sku for t in tote_in.totes}
    demands = [(b, sku, units) for b, lines in tote_in.bins for sku, units in lines]
    uses, k, left = [], 0, demands[0][2]
    for (tote, units), optimal in rec["steps"]:
        assert [tote, units] in optimal
        b, sku, _ = demands[k]
        assert sku_of[tote] == sku
        uses.append((b, tote, units))
        left -= units
        if left == 0 and k + 1 < len(demands):
            k += 1
            left = demands[k][2]
    check_tote(tote_in, uses)
    return evaluate_tote(tote_in, uses)[0]


def replay_robot(rec):
    inp = rec["input"]
    robot_in = RobotStageInput(
        tuple(
            RobotTask(t["tote"], tuple(t["pickup"]), t["pickup_s"], tuple(t["dropoff"]), t["dropoff_s"])
            for t in inp["tasks"]
        ),
        tuple((r, tuple(p)) for r, p in inp["robots"]),
        inp["capacity"],
        inp["v_floor_mps"],
    )
    robots = iter(r for r, _ in robot_in.robots)
    current, routes = next(robots), {}
    for chosen, optimal in rec["steps"]:
        assert chosen in optimal
        if chosen == END:
            current = next(robots, None)
        else:
            routes.setdefault(current, []).append(tuple(chosen))
    return evaluate_robot(robot_in, routes)


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_expert_records_replay_to_their_objective(tmp_path, system):
    manifest = generate_experts(["S-1", "S-2"], system, 2, 1, tmp_path, workers=2, time_limit_s=2.0, progress=False)
    assert (
        manifest["counts"]["order"]["train"]["instances"] == 4 and manifest["counts"]["order"]["val"]["instances"] == 2
    )
    assert set(range(manifest["train_seeds"][0], manifest["train_seeds"][1] + 1)).isdisjoint(
        range(manifest["val_seeds"][0], manifest["val_seeds"][1] + 1)
    )
    assert json.loads((tmp_path / system / "manifest.json").read_text()) == manifest
    replay = {"order": replay_order, "tote": replay_tote, "robot": replay_robot}
    for stage, fn in replay.items():
        for split in ("train", "val"):
            records = list(read_records(tmp_path / system / stage / f"{split}.jsonl.gz"))
            assert records and all(r["split"] == split for r in records)
            for rec in records:
                assert fn(rec) == pytest.approx(rec["objective"])
