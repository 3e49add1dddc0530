"""Policy heads: ONNX parity with PyTorch, the model store, decoding, the bq policy and method.

Models here are tiny ones trained by the real training code on a few expert records, so
the tests check the machinery, not the shipped models' quality (BENCHMARKS.md does that).
"""

from __future__ import annotations

import itertools
import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from trace_checker import check_trace  # noqa: E402

from olsf.cli.main import main  # noqa: E402
from olsf.features import SCHEMA_VERSION  # noqa: E402
from olsf.features.spec import STAGE_FEATURES, subproblem_of  # noqa: E402
from olsf.policies.learned import decode, model_store  # noqa: E402
from olsf.policies.learned.bq import bq  # noqa: E402
from olsf.policies.learned.onnx_head import OnnxHead  # noqa: E402
from olsf.policies.learned.stage_solve import solve_bq  # noqa: E402
from olsf.simulator.budget import Deadline  # noqa: E402
from olsf.simulator.instances import generate  # noqa: E402
from olsf.simulator.policy_protocol import DeadlineExceeded  # noqa: E402
from olsf.simulator.simulation import Simulation  # noqa: E402
from olsf.stages.spec import STAGE_NAMES, STATIC_STAGE_NAMES  # noqa: E402
from olsf.training.expert import input_from_json, read_records  # noqa: E402
from olsf.training.imitation.export import onnx_bytes  # noqa: E402
from olsf.training.imitation.network import PolicyHead  # noqa: E402
from olsf.training.imitation.replay import Samples, replay_record  # noqa: E402
from olsf.training.imitation.train import TrainConfig, train  # noqa: E402

SYSTEMS = ("hai", "exotec")
STAGES = STAGE_NAMES
STATIC_STAGES = STATIC_STAGE_NAMES  # the stages with a static input (olsf solve --method bq-head)


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    for system in SYSTEMS:
        for stage in STAGES:
            train(
                TrainConfig(stage, system, epochs=1, limit=15, threads=1),
                store=store,
                checkpoints=tmp_path_factory.mktemp("ckpt"),
                progress=False,
            )
    return store


def val_inputs(system: str, stage: str, n: int):
    for rec in itertools.islice(read_records(f"data/expert/{system}/{stage}/val.jsonl.gz"), n):
        yield rec, input_from_json(stage, rec["input"])


@pytest.mark.slow
@pytest.mark.parametrize("stage", STATIC_STAGES)
def test_onnx_matches_pytorch_on_200_states(stage):
    torch.manual_seed(3)
    model = PolicyHead(STAGE_FEATURES[stage].n_features).eval()
    for layer in model.layers:  # trained models have non-zero residual gates; make the layers count
        layer.alpha.data.uniform_(0.3, 1.0)
    model.mean.uniform_(-1, 1)
    model.std.uniform_(0.5, 2)
    session = ort.InferenceSession(onnx_bytes(model), providers=["CPUExecutionProvider"])
    samples = Samples()
    for rec, _ in val_inputs("hai", stage, 40):
        replay_record(stage, rec, 24, samples)
        if len(samples) >= 200:
            break
    rng = np.random.default_rng(0)
    worst = 0.0
    for i in range(200):  # real states, features jittered so that no two look alike
        cont = samples.cont[i % len(samples)] * rng.uniform(0.5, 1.5, size=samples.cont[i % len(samples)].shape).astype(
            np.float32
        )
        kind, mask = samples.kind[i % len(samples)], samples.mask[i % len(samples)]
        got = session.run(None, {"cont": cont[None], "kind": kind[None], "mask": mask[None]})[0][0]
        with torch.no_grad():
            want = model(torch.from_numpy(cont[None]), torch.from_numpy(kind[None]), torch.from_numpy(mask[None]))[
                0
            ].numpy()
        worst = max(worst, float(np.abs(got - want)[mask].max()))
        assert np.all(got[~mask] < -1e8)
    assert worst <= 1e-4


def test_store_round_trip_and_refusals(tmp_path):
    data, manifest = b"not really onnx", {"k": 4}
    folder = model_store.save(tmp_path, "hai", "order", data, manifest)
    assert folder.name == "1" and (folder.parent / "current").read_text().strip() == "1"
    got, meta = model_store.load(tmp_path, "hai", "order")
    assert got == data and meta["feature_schema"] == SCHEMA_VERSION and meta["sha256"] == model_store.sha256(data)
    assert model_store.save(tmp_path, "hai", "order", data, manifest).name == "2"

    meta_path = folder / "manifest.json"
    meta["feature_schema"] = "olsf-features/0"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(model_store.ModelStoreError, match=r"feature schema 'olsf-features/0'.*retrain"):
        model_store.load(tmp_path, "hai", "order", "1")
    meta["feature_schema"] = SCHEMA_VERSION
    meta_path.write_text(json.dumps(meta))
    (folder / "model.onnx").write_bytes(b"tampered")
    with pytest.raises(model_store.ModelStoreError, match="sha256"):
        model_store.load(tmp_path, "hai", "order", "1")
    with pytest.raises(model_store.ModelStoreError, match="olsf train imitate --stage robot --system exotec"):
        model_store.load(tmp_path, "exotec", "robot")


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize("stage", STATIC_STAGES)
def test_bq_method_gives_feasible_solutions_and_beam_is_never_worse(tiny_store, system, stage):
    model = OnnxHead.load(tiny_store, system, stage)
    for rec, inp in val_inputs(system, stage, 4):
        greedy = solve_bq(stage, inp, model)  # solve_bq checks feasibility with the stage's own checker
        wide = solve_bq(stage, inp, model, beam=3)
        assert wide.objective <= greedy.objective + 1e-9
        assert (
            greedy.objective >= rec["objective"] - 1e-6 or rec["status"] != "OPTIMAL"
        )  # nothing beats a proven optimum


@pytest.mark.parametrize("stage", STATIC_STAGES)
def test_a_batch_of_valid_rows_scores_as_the_whole_observations_do(tiny_store, stage):
    """``log_probs_many`` feeds only the valid rows, several observations in one run: their
    scores are those of each whole observation run alone, and invalid rows get ``MASKED``."""
    from olsf.policies.learned.onnx_head import MASKED

    model = OnnxHead.load(tiny_store, "hai", stage)
    observations = []
    for _rec, inp in val_inputs("hai", stage, 3):
        sub = subproblem_of(stage).from_input(inp)
        for _ in range(4):  # a few steps into each, so masks and row counts differ
            if sub.done:
                break
            obs = sub.observe(model.k)
            observations.append(obs)
            sub.apply(obs.keys[int(np.flatnonzero(obs.mask)[-1])])
    assert any(not o.mask.all() for o in observations) and len({len(o) for o in observations}) > 1
    batched = model.log_probs_many(observations)
    for obs, logp in zip(observations, batched):
        alone = model.run({"cont": obs.cont[None], "kind": obs.kind[None], "mask": obs.mask[None]})[0]
        np.testing.assert_allclose(logp[obs.mask], alone[obs.mask], atol=1e-5)
        assert (logp[~obs.mask] == np.float32(MASKED)).all()


def test_decoding_is_deterministic(tiny_store):
    model = OnnxHead.load(tiny_store, "hai", "order")
    _rec, inp = next(val_inputs("hai", "order", 1))
    runs = [solve_bq("order", inp, model, beam=b).solution for b in (1, 1, 3, 3)]
    assert runs[0] == runs[1] and runs[2] == runs[3]


def test_a_passed_deadline_stops_decoding(tiny_store):
    model = OnnxHead.load(tiny_store, "hai", "robot")
    _, inp = next(val_inputs("hai", "robot", 1))
    sub = subproblem_of("robot").from_input(inp)
    with pytest.raises(DeadlineExceeded):
        decode.greedy(sub, model, deadline=Deadline.within(-1.0))


@pytest.mark.parametrize("system", SYSTEMS)
def test_bq_policy_runs_episodes_that_pass_the_trace_checker(tiny_store, tmp_path, system):
    for name in ("S-2", "L-1"):
        sim = Simulation(generate(name, system, 5), bq(store=tiny_store), seed=5, trace=True)
        summary = sim.run()
        path = tmp_path / f"{name}-{system}.jsonl"
        sim.write_trace(path)
        assert check_trace(path)["z_final"] == summary.z_final
        again = Simulation(generate(name, system, 5), bq(store=tiny_store), seed=5).run()
        assert again.z_final == summary.z_final and again.makespan_s == summary.makespan_s


def test_train_imitate_command_writes_a_loadable_model(tmp_path, capsys):
    store = tmp_path / "store"
    argv = [
        "train",
        "imitate",
        "--stage",
        "tote",
        "--system",
        "exotec",
        "--epochs",
        "1",
        "--limit",
        "10",
        "--store",
        str(store),
        "--checkpoints",
        str(tmp_path / "ckpt"),
        "--quiet",
        "--threads",
        "1",
    ]
    assert main(argv) == 0
    assert "model written to" in capsys.readouterr().out
    data, manifest = model_store.load(store, "exotec", "tote")
    assert manifest["command"].startswith("olsf train imitate") and manifest["samples"]["train"] > 0
    assert manifest["training_data"]["format"] == "olsf-online-expert/1" and manifest["targets"] == "online"
    OnnxHead(data, manifest)  # onnxruntime accepts it
    # a second head on another channel leaves current where it was
    assert main([*argv, "--channel", "trial"]) == 0
    assert "(now trial)" in capsys.readouterr().out
    assert model_store.current_version(store, "exotec", "tote") == manifest["version"]
    assert model_store.current_version(store, "exotec", "tote", "trial") != manifest["version"]
    assert manifest["warm_start_val"] is None  # trained from scratch
    # adapted from a head: what it scored on the data before, beside what it scores after
    assert main([*argv, "--channel", "adapted", "--init-channel", "current"]) == 0
    assert "the warm start (current) before: accuracy" in capsys.readouterr().out
    _, adapted = model_store.load(store, "exotec", "tote", channel="adapted")
    assert set(adapted["warm_start_val"]) == {"ce", "coupling", "accuracy"}


def test_bq_on_a_channel_serves_the_heads_it_holds_and_csgh_elsewhere(tiny_store, tmp_path):
    from olsf.policies.registry import PolicyOptions, make_policy

    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    for stage in ("order", "tote", "hold"):  # a channel of three heads: no robot head on it
        (model_store.stage_dir(store, "hai", stage) / "three").write_text(
            model_store.current_version(store, "hai", stage) + "\n"
        )
    options = PolicyOptions(model_store=str(store))
    three = make_policy("bq@three", options, system="hai")
    assert three.name == "bq@three"
    assert [type(c).__name__ for c in (three.order, three.tote, three.hold, three.robot)] == [
        "HeadOrder", "HeadTote", "HeadHold", "CSGHRobot",
    ]  # fmt: skip
    every = make_policy("bq", options, system="hai")  # current holds all four
    assert type(every.robot).__name__ == "HeadRobot"
    with pytest.raises(model_store.ModelStoreError):
        make_policy("bq@nothing", options, system="hai")


def test_train_imitate_bad_input_names_the_option(tmp_path, capsys):
    assert main(["train", "imitate", "--stage", "tote", "--system", "hai", "--epochs", "0"]) == 2
    assert "--epochs" in capsys.readouterr().err
    assert main(["train", "imitate", "--stage", "tote", "--system", "hai", "--channel", "Bad Name"]) == 2
    assert "--channel" in capsys.readouterr().err
    assert main(["train", "imitate", "--stage", "tote", "--system", "hai", "--data", str(tmp_path)]) == 2
    assert "--data" in capsys.readouterr().err


def test_solve_method_bq_head_from_the_command_line(tiny_store, capsys):
    args = ["solve", "S-3", "--stage", "order", "--store", str(tiny_store), "--json"]
    assert main([*args, "--method", "bq-head"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "bq-head" and out["objective"] > 0
    assert main([*args, "--method", "bq"]) == 0  # the deprecated spelling: the same head, and a warning
    old = capsys.readouterr()
    assert json.loads(old.out)["objective"] == out["objective"] and "--method bq-head" in old.err
    assert main(["solve", "S-3", "--stage", "order", "--method", "bq-head", "--beam", "0"]) == 2
    assert main(["solve", "S-3", "--stage", "robot", "--method", "bq-head", "--store", "/nonexistent"]) == 2
    assert "olsf train imitate" in capsys.readouterr().err


def test_training_is_reproducible_byte_for_byte(tmp_path):
    shas = []
    for run in ("a", "b"):
        train(
            TrainConfig("order", "exotec", epochs=2, limit=12, threads=1, seed=7),
            store=tmp_path / run,
            checkpoints=tmp_path / f"ckpt-{run}",
            progress=False,
        )
        shas.append(model_store.load(tmp_path / run, "exotec", "order")[1]["sha256"])
    assert shas[0] == shas[1]


@pytest.mark.parametrize("system", SYSTEMS)
def test_shipped_heads_load_and_drive_l5(system, capsys):
    for stage in STAGES:  # the committed models speak this code's feature schema, checksums intact
        assert model_store.load(model_store.DEFAULT_STORE, system, stage)[1]["command"].startswith("olsf train imitate")
    assert main(["simulate", "L-5", "--system", system, "--policy", "bq", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["policy"] == "bq" and summary["orders_done"] == len(generate("L-5", system, 0).orders)


def test_remembered_answers_are_the_answers_they_save(tiny_store, monkeypatch, tmp_path):
    """The heads remember tote and hold answers on the questions' inputs: a run that asks
    every question afresh makes the same decisions, with more model runs."""
    from olsf.policies.learned.bq import Heads

    runs = {"n": 0}
    original = OnnxHead.run

    def counted(self, feed, deadline=None):
        runs["n"] += 1
        return original(self, feed, deadline)

    monkeypatch.setattr(OnnxHead, "run", counted)
    traces, counts = [], []
    for remember in (True, False):
        if not remember:
            monkeypatch.setattr(Heads, "remembered", lambda self, inputs, epoch, answer: answer())
            monkeypatch.setattr(Heads, "_remember", lambda self, key, value: None)
        runs["n"] = 0
        sim = Simulation(generate("L-1", "hai", 5), bq(store=tiny_store), seed=5, trace=True)
        sim.run()
        path = tmp_path / f"{remember}.jsonl"
        sim.write_trace(path)
        traces.append(path.read_text().splitlines()[1:])
        counts.append(runs["n"])
    assert traces[0] == traces[1]
    assert counts[0] < counts[1]


def test_questions_asked_ahead_in_one_batch_get_the_answers_asked_one_by_one(tiny_store, monkeypatch, tmp_path):
    """The tote and hold heads answer an epoch's independent questions (each SKU's first
    demand, the leaving totes) in one batched model run of their valid rows: the same
    decisions as asking each question alone, in fewer model runs, some of several questions."""
    from olsf.policies.learned.head_choosers import HeadHold, HeadTote

    batches = []
    original = OnnxHead.run

    def counted(self, feed, deadline=None):
        batches.append(len(feed["cont"]))
        return original(self, feed, deadline)

    monkeypatch.setattr(OnnxHead, "run", counted)
    traces, sizes = [], []
    for ahead in (True, False):
        if not ahead:
            monkeypatch.setattr(HeadTote, "ask_ahead", lambda self, epoch, demands: None)
            monkeypatch.setattr(HeadHold, "ask_ahead", lambda self, epoch, leaving: None)
        batches.clear()
        sim = Simulation(generate("L-1", "hai", 5), bq(store=tiny_store), seed=5, trace=True)
        sim.run()
        path = tmp_path / f"{ahead}.jsonl"
        sim.write_trace(path)
        traces.append(path.read_text().splitlines()[1:])
        sizes.append(list(batches))
    assert traces[0] == traces[1]
    assert len(sizes[0]) < len(sizes[1])
    assert max(sizes[0]) > 1 and max(sizes[1]) == 1


def test_the_robot_head_learns_from_csghs_trips_online_when_asked(tmp_path, capsys):
    from olsf.policies.learned.provenance import teacher

    data = tmp_path / "online"
    argv = ["expert", "--online", "--system", "hai", "--instances", "L-1", "--per-instance", "1"]
    assert main([*argv, "--val-per-instance", "1", "--workers", "1", "--out", str(data), "--quiet"]) == 0
    train = ["train", "imitate", "--stage", "robot", "--system", "hai", "--epochs", "1", "--threads", "1", "--quiet"]
    train += ["--store", str(tmp_path / "store"), "--checkpoints", str(tmp_path / "ckpt"), "--data", str(data)]
    assert main([*train, "--source", "online"]) == 0
    capsys.readouterr()
    _, manifest = model_store.load(tmp_path / "store", "hai", "robot")
    assert manifest["targets"] == "online" and manifest["config"]["source"] == "online"
    assert manifest["samples"]["train"] > 0 and teacher(manifest).startswith("the choices of csgh")
    # the default source is the exact schedules, which this folder does not hold
    assert main(train) == 2
    assert "--data: no hai/robot/train.jsonl.gz" in capsys.readouterr().err
    # a stage that has no such source
    assert main(["train", "imitate", "--stage", "order", "--system", "hai", "--source", "online"]) == 2
    assert "--source: the order head learns from static targets" in capsys.readouterr().err
