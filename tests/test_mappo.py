"""Coordination training (MAPPO / IPPO): the PPO arithmetic by hand, the warm start's
logits, rollouts that sum to -z_final, and one smoke iteration that changes the weights.

The heads here are tiny ones trained by the real imitation code on a few records (as in
``test_heads.py``); the tests check the machinery, not the quality (BENCHMARKS.md does).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")
pytest.importorskip("pettingzoo")

from olsf.cli.main import main  # noqa: E402
from olsf.features.observation import pad_rows  # noqa: E402
from olsf.features.spec import STAGE_FEATURES  # noqa: E402
from olsf.policies.csgh_params import FAMILY_TUNED  # noqa: E402
from olsf.policies.learned import model_store  # noqa: E402
from olsf.policies.learned.onnx_head import OnnxHead  # noqa: E402
from olsf.policies.registry import PolicyOptions, make_policy  # noqa: E402
from olsf.simulator.instances import generate  # noqa: E402
from olsf.simulator.simulation import Simulation  # noqa: E402
from olsf.stages.spec import STAGE_NAMES as STAGES  # noqa: E402
from olsf.training.imitation.export import head_from_onnx, onnx_bytes  # noqa: E402
from olsf.training.imitation.network import PolicyHead, masked_log_probs  # noqa: E402
from olsf.training.imitation.train import TrainConfig  # noqa: E402
from olsf.training.imitation.train import train as imitate  # noqa: E402
from olsf.training.mappo import ppo  # noqa: E402
from olsf.training.mappo.actors import load_actors  # noqa: E402
from olsf.training.mappo.rollout import Job, actor_weights, collect  # noqa: E402
from olsf.training.mappo.train import CoordinationConfig, train  # noqa: E402


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    for stage in STAGES:
        imitate(
            TrainConfig(stage, "hai", epochs=1, limit=15, threads=1),
            store=store,
            checkpoints=tmp_path_factory.mktemp("ckpt"),
            progress=False,
        )
    return store


def copy_of(store, where):
    """A store of one's own: a trainer run writes its channel into it."""
    shutil.copytree(store, where)
    return where


# ---------------------------------------------------------------- the arithmetic


def test_masked_rows_get_finite_log_probs_no_gradient_and_no_entropy():
    logits = torch.tensor([[1.0, 2.0, 3.0, 0.5]], requires_grad=True)
    mask = torch.tensor([[True, False, True, False]])
    logp = masked_log_probs(logits, mask)
    assert torch.isfinite(logp).all() and logp[0, 1] < -1e8
    p = torch.softmax(torch.tensor([1.0, 3.0]), 0)
    assert torch.allclose(logp[0, [0, 2]].exp(), p)
    entropy = ppo.masked_entropy(logp, mask)
    assert torch.isfinite(entropy).all() and entropy.item() == pytest.approx(float(-(p * p.log()).sum()), abs=1e-6)
    (logp[0, 0] + entropy.sum()).backward()
    assert logits.grad[0, 1] == 0 and logits.grad[0, 3] == 0 and logits.grad[0, 0] != 0


def test_gae_against_hand_computed_values():
    rewards, values = np.array([1.0, 0.0, 2.0]), np.array([0.5, 1.0, 1.5])
    gamma, lam = 0.9, 0.8
    # deltas: r + gamma V(next) - V; the last step ends the episode (no bootstrap)
    d2 = 2.0 - 1.5
    d1 = 0.0 + 0.9 * 1.5 - 1.0
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    a2 = d2
    a1 = d1 + gamma * lam * a2
    a0 = d0 + gamma * lam * a1
    adv, ret = ppo.gae(rewards, values, 99.0, np.array([False, False, True]), gamma, lam)
    assert adv == pytest.approx([a0, a1, a2]) and ret == pytest.approx(np.array([a0, a1, a2]) + values)
    adv, _ = ppo.gae(rewards, values, 4.0, np.array([False, False, False]), gamma, lam)  # bootstrapped
    assert adv[2] == pytest.approx(2.0 + 0.9 * 4.0 - 1.5)


def test_value_normaliser_matches_numpy_over_batches_and_round_trips():
    rng = np.random.default_rng(0)
    batches = [rng.normal(-200, 40, size=n) for n in (5, 50, 17)]
    norm = ppo.ValueNormaliser(eps=0.0 + 1e-12)
    for b in batches:
        norm.update(b)
    everything = np.concatenate(batches)
    assert norm.mean == pytest.approx(everything.mean()) and norm.std == pytest.approx(everything.std())
    x = np.array([-250.0, -100.0])
    assert norm.denormalise(norm.normalise(x)) == pytest.approx(x)
    assert norm.normalise(np.array([everything.mean()])) == pytest.approx([0.0], abs=1e-9)


def test_advantages_are_normalised_per_agent():
    adv = np.array([1.0, 2.0, 3.0, 100.0, 300.0])
    agents = np.array([0, 0, 0, 1, 1])
    out = ppo.normalise_per_agent(adv, agents)
    for a in (0, 1):
        assert out[agents == a].mean() == pytest.approx(0.0, abs=1e-9)
        assert out[agents == a].std() == pytest.approx(1.0, abs=1e-6)


def test_policy_and_value_losses_clip():
    old = torch.zeros(2)
    new = torch.log(torch.tensor([1.5, 0.5]))  # ratios 1.5 and 0.5
    adv = torch.tensor([1.0, -1.0])
    out = ppo.policy_loss(new, old, adv, clip=0.2)
    assert out["loss"].tolist() == pytest.approx([-1.2, 0.8])  # both clipped to their bound
    assert out["clip_fraction"].item() == 1.0
    v = ppo.value_loss(torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([1.0]), clip=0.5)
    assert v.item() == pytest.approx(0.5 * max((2 - 1) ** 2, (0.5 - 1) ** 2))


# ---------------------------------------------------------------- warm start, rollouts


@pytest.mark.parametrize("stage", ("order", "robot"))
def test_onnx_initializers_map_back_onto_the_torch_head(stage):
    torch.manual_seed(1)
    head = PolicyHead(STAGE_FEATURES[stage].n_features).eval()
    for layer in head.layers:
        layer.alpha.data.uniform_(0.3, 1.0)
    head.mean.uniform_(-1, 1)
    head.std.uniform_(0.5, 2)
    data = onnx_bytes(head)
    back = head_from_onnx(data, head.config)
    rng = np.random.default_rng(2)
    cont = rng.normal(size=(3, 7, STAGE_FEATURES[stage].n_features)).astype(np.float32)
    kind = rng.integers(0, 3, size=(3, 7))
    mask = rng.random((3, 7)) > 0.3
    mask[:, 0] = True
    with torch.no_grad():
        want = head(torch.from_numpy(cont), torch.from_numpy(kind), torch.from_numpy(mask)).numpy()
        got = back(torch.from_numpy(cont), torch.from_numpy(kind), torch.from_numpy(mask)).numpy()
    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    onnx_out = session.run(None, {"cont": cont, "kind": kind, "mask": mask})[0]
    assert np.abs(got - want)[mask].max() < 1e-5 and np.abs(got - onnx_out)[mask].max() < 1e-4


def test_a_rollout_samples_only_real_choices_and_sums_to_minus_z_final(tiny_store):
    actors = load_actors(tiny_store, "hai")
    ep = collect(Job(actor_weights(actors), "hai", "S-3", 30_000, 5))
    assert ep.finished and len(ep) > 0 and ep.forced > 0
    assert sum(ep.reward) == -ep.z_final
    assert all(m.sum() >= 2 for m in ep.mask) and all(m[a] for m, a in zip(ep.mask, ep.action))
    assert all(lp <= 0 for lp in ep.logp) and min(ep.dt) >= 0
    again = collect(Job(actor_weights(actors), "hai", "S-3", 30_000, 5))
    assert again.action == ep.action and again.z_final == ep.z_final  # same seeds, same episode


def test_greedy_rollout_is_bq_on_the_same_heads(tiny_store):
    """The greedy actors in the env decide as ``bq`` with the same heads does."""
    ep = collect(Job(actor_weights(load_actors(tiny_store, "hai")), "hai", "S-4", 2, 0, greedy=True))
    from olsf.policies.learned.bq import bq

    summary = Simulation(generate("S-4", "hai", 2), bq(store=tiny_store), seed=2).run()
    assert ep.z_final == summary.z_final


# ---------------------------------------------------------------- the trainer


@pytest.mark.parametrize("trainer", ("mappo", "ippo"))
def test_one_iteration_changes_the_weights_exports_and_serves(tiny_store, tmp_path, trainer):
    store = copy_of(tiny_store, tmp_path / "store")
    cfg = CoordinationConfig(
        trainer,
        "hai",
        stages=STAGES,
        curriculum=("S-3",),
        iterations=1,
        episodes=2,
        epochs=1,
        critic_warmup=0,
        lr_actor=1e-3,
        val_sets="S-3",
        val_seeds=1,
        workers=1,
        store=str(store),
    )
    out = train(cfg, out=tmp_path / "runs", progress=False, command="test")
    folder = tmp_path / "runs" / "hai" / f"{trainer}-seed0"
    assert out["iterations"] == 1 and (folder / "curves.png").is_file()
    trained = torch.load(folder / "checkpoint.pt", weights_only=False)["actors"]
    warm_actors = load_actors(store, "hai")
    moved = [s for s in STAGES if any((trained[s][k] != v).any() for k, v in warm_actors[s].state_dict().items())]
    assert moved  # a step of PPO moved at least one head
    # the export is the better of the warm start and the trained actors on validation
    kept_warm = out["best_iteration"] == -1
    assert kept_warm == (out["val_ratio_to_csgh"] == out["val_ratio_to_csgh_warm_start"])
    for stage in STAGES:
        warm, _ = model_store.load(store, "hai", stage)
        tuned, manifest = model_store.load(store, "hai", stage, channel=trainer)
        assert manifest["trainer"] == trainer and manifest["iterations"] == 1 and manifest["command"] == "test"
        assert (warm == tuned) == (kept_warm or stage not in moved)
        head = OnnxHead(tuned, manifest)  # the exported model's parity with its torch actor
        actor = head_from_onnx(tuned, manifest["model"])
        ep = collect(Job(actor_weights(warm_actors), "hai", "S-2", 1, 0, greedy=True))
        obs = [(c, k, m) for g, c, k, m in zip(ep.agent, ep.cont, ep.kind, ep.mask) if STAGES[g] == stage][:5]
        if obs:
            c, k, m = pad_rows(*map(list, zip(*obs)))
            with torch.no_grad():
                want = actor(torch.from_numpy(c), torch.from_numpy(k), torch.from_numpy(m)).numpy()
            got = head.run({"cont": c, "kind": k, "mask": m})
            assert np.abs(got - want)[m].max() < 1e-4
    served = make_policy(trainer, PolicyOptions(model_store=str(store)), system="hai")
    assert {m.manifest["version"] for m in served.order.heads.models.values()} == {f"{trainer}-0"}
    assert Simulation(generate("S-2", "hai", 0), served, seed=0).run().orders_done > 0
    curves = (folder / "curves.csv").read_text().splitlines()
    assert len(curves) == 2 and "val_ratio_to_csgh" in curves[0]


def test_a_subset_of_agents_trains_and_the_rest_serve_as_csgh(tiny_store, tmp_path):
    """``--stages order``: one agent in the env, one head exported; the policy's other
    stages are C-SGH's choosers, and an earlier all-stage run's pointers are withdrawn."""
    store = copy_of(tiny_store, tmp_path / "store")
    for stage in STAGES:  # as if an all-stage mappo run had exported before
        data, manifest = model_store.load(store, "hai", stage)
        model_store.save(store, "hai", stage, data, manifest, "mappo-0", channel="mappo")
    ep = collect(Job(actor_weights(load_actors(store, "hai", ("order",))), "hai", "S-3", 30_000, 5))
    assert ep.finished and set(ep.agent) == {STAGES.index("order")} and sum(ep.reward) == -ep.z_final
    cfg = CoordinationConfig(
        "mappo", "hai", stages=("order",), curriculum=("S-3",), iterations=1, episodes=2, epochs=1,
        critic_warmup=0, val_sets="S-3", val_seeds=1, workers=1, store=str(store),
    )  # fmt: skip
    out = train(cfg, out=tmp_path / "runs", progress=False)
    assert (tmp_path / "runs" / "hai" / "mappo-order-seed0" / "curves.csv").is_file()
    assert model_store.channel_stages(store, "hai", "mappo") == ("order",)
    assert model_store.current_version(store, "hai", "order", "mappo") == "mappo-order-0"
    served = make_policy("mappo", PolicyOptions(model_store=str(store)), system="hai")
    assert type(served.robot).__name__ == "CSGHRobot" and type(served.order).__name__ == "HeadOrder"
    assert out["iterations"] == 1
    assert main(["train", "mappo", "--system", "hai", "--stages", "order,drive", "--store", str(store)]) == 2


def test_a_family_run_trains_on_family_members_against_csgh_family_and_serves_on_its_own_channel(tiny_store, tmp_path):
    store = copy_of(tiny_store, tmp_path / "store")
    # the rollouts draw the seed's member of the family, and the untrained stages decide as csgh-family
    family = collect(Job(actor_weights(load_actors(store, "hai")), "hai", "S-3", 30_000, 5, profile="family"))
    default = collect(Job(actor_weights(load_actors(store, "hai")), "hai", "S-3", 30_000, 5))
    assert family.finished and sum(family.reward) == -family.z_final and family.z_final != default.z_final
    cfg = CoordinationConfig(
        "mappo", "hai", profile="family", channel="mappo-fam", stages=("order",), curriculum=("S-3",),
        iterations=1, episodes=2, epochs=1, critic_warmup=0, val_sets="S-3", val_seeds=1, workers=1, store=str(store),
    )  # fmt: skip
    train(cfg, out=tmp_path / "runs", progress=False)
    assert (tmp_path / "runs" / "hai" / "mappo-order-family-seed0" / "curves.csv").is_file()
    assert model_store.channel_stages(store, "hai", "mappo") == ()  # the shipped channel is left alone
    _, manifest = model_store.load(store, "hai", "order", channel="mappo-fam")
    assert manifest["version"] == "mappo-order-family-0" and manifest["profile"] == "family"
    assert manifest["reference"] == "csgh-family"
    served = make_policy("mappo@mappo-fam", PolicyOptions(model_store=str(store)), system="hai")
    assert served.name == "mappo@mappo-fam" and served.preset == FAMILY_TUNED
    with pytest.raises(ValueError, match="held-out"):
        CoordinationConfig("mappo", "hai", profile="holdout", store=str(store))


def test_resume_goes_on_from_the_checkpoint(tiny_store, tmp_path):
    store = copy_of(tiny_store, tmp_path / "store")
    base = {
        "curriculum": ("S-2",),
        "episodes": 1,
        "epochs": 1,
        "val_sets": "S-2",
        "val_seeds": 1,
        "workers": 1,
        "store": str(store),
    }
    train(CoordinationConfig("ippo", "hai", iterations=1, **base), out=tmp_path / "runs", progress=False)
    out = train(
        CoordinationConfig("ippo", "hai", iterations=2, **base), out=tmp_path / "runs", resume=True, progress=False
    )
    history = (tmp_path / "runs" / "hai" / "ippo-order-tote-hold-seed0" / "curves.csv").read_text().splitlines()
    assert out["iterations"] == 2 and [line.split(",")[0] for line in history[1:]] == ["0", "1"]
    # the resumed run's minutes go on from the first run's: the curves' and the manifest's
    minutes = [float(line.split(",")[1]) for line in history[1:]]
    assert minutes[1] >= minutes[0] > 0 and out["minutes"] >= minutes[1]


@pytest.mark.slow
def test_one_iteration_on_a_local_ray_instance_trains_exactly_as_the_local_pool(tiny_store, tmp_path):
    pytest.importorskip("ray")
    shas = []
    for where in (None, "local"):
        store = copy_of(tiny_store, tmp_path / f"store-{where}")
        cfg = CoordinationConfig(
            "mappo",
            "hai",
            curriculum=("S-1",),
            iterations=1,
            episodes=2,
            epochs=1,
            critic_warmup=0,
            val_sets="S-1",
            val_seeds=1,
            workers=1,
            ray_address=where,
            store=str(store),
            stages=STAGES,
        )
        train(cfg, out=tmp_path / f"runs-{where}", progress=False)
        shas.append([model_store.load(store, "hai", s, channel="mappo")[1]["sha256"] for s in STAGES])
    assert shas[0] == shas[1]  # the same rollouts, the same update, the same models


def test_train_command_refuses_bad_settings(tmp_path, capsys):
    assert main(["train", "mappo", "--system", "hai", "--iterations", "0", "--store", str(tmp_path)]) == 2
    assert "iterations" in capsys.readouterr().err
    assert main(["train", "ippo", "--system", "hai", "--curriculum", "L-99", "--store", str(tmp_path)]) == 2
    assert "L-99" in capsys.readouterr().err
    assert main(["train", "mappo", "--system", "hai", "--store", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "olsf train imitate" in capsys.readouterr().err  # no heads to warm-start from
