"""Smoke runs of every CLI command, as a user would type them."""

import csv
import json
import subprocess
import sys

import pytest
from trace_checker import check_trace

from olsf.simulator.summary import Summary


def olsf(*args, ok=True):
    proc = subprocess.run(
        [sys.executable, "-m", "olsf.cli", *map(str, args)], capture_output=True, text=True, timeout=300
    )
    if ok:
        assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc


def test_instance_then_simulate_a_file_with_trace(tmp_path):
    inst, trace = tmp_path / "s2.json", tmp_path / "t.jsonl"
    out = olsf("instance", "S-2", "--system", "exotec", "--seed", 3, "--out", inst)
    assert "12 orders" in out.stdout and json.loads(inst.read_text())["system"] == "exotec"
    out = olsf("simulate", inst, "--policy", "g3", "--json", "--trace", trace)
    summary = Summary.from_json(json.loads(out.stdout))  # every field is there
    assert check_trace(trace)["z_final"] == summary.z_final


def test_simulate_a_set_name_prints_a_readable_summary():
    out = olsf("simulate", "L-1", "--policy", "csgh", "--system", "hai", "--seed", 1)
    assert "z_final" in out.stdout and "lb_z" in out.stdout


def test_bench_writes_csv_and_table(tmp_path):
    out = olsf(
        "bench",
        "--instances",
        "S-1..S-2",
        "--systems",
        "hai,exotec",
        "--policies",
        "r3,csgh",
        "--seeds",
        2,
        "--workers",
        2,
        "--out",
        tmp_path,
        "--quiet",
    )
    with open(tmp_path / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 2 * 2
    table = (tmp_path / "table.md").read_text()
    assert "| S-1 |" in table and "### exotec" in table and "z csgh" in table
    assert "results in" in out.stdout


@pytest.mark.slow
def test_bad_arguments_exit_2_with_a_message(tmp_path):
    cases = [
        (("simulate", "L-1", "--policy", "nope"), "unknown policy 'nope'"),
        (("simulate", "L-99"), "neither an instance set"),
        (("bench", "--instances", "L-1..L-20", "--quiet"), "unknown instance set 'L-16'"),
        (("bench", "--instances", "S-1", "--systems", "kiva", "--quiet"), "unknown system 'kiva'"),
        (("instance", "S-10", "--out", tmp_path / "x.json"), "unknown instance set 'S-10'"),
        (("simulate", "S-1", "--seed", "abc"), "invalid int value"),
    ]
    for args, words in cases:
        proc = olsf(*args, ok=False)
        assert proc.returncode == 2, args
        assert words in proc.stderr, (args, proc.stderr)


@pytest.mark.slow
def test_system_mismatch_with_a_file_is_bad_input(tmp_path):
    inst = tmp_path / "s1.json"
    olsf("instance", "S-1", "--system", "hai", "--out", inst)
    proc = olsf("simulate", inst, "--system", "exotec", ok=False)
    assert proc.returncode == 2 and "system" in proc.stderr


@pytest.mark.slow
def test_expert_command_writes_data_and_manifest(tmp_path):
    out = olsf(
        "expert",
        "--instances",
        "S-1",
        "--system",
        "exotec",
        "--per-instance",
        1,
        "--val-per-instance",
        1,
        "--workers",
        1,
        "--time-limit",
        1,
        "--out",
        tmp_path,
    )
    manifest = json.loads((tmp_path / "exotec" / "manifest.json").read_text())
    assert manifest["counts"]["robot"]["val"]["instances"] == 1
    assert "exotec order train: 1 instances" in out.stdout
    for stage in ("order", "tote", "robot"):
        assert (tmp_path / "exotec" / stage / "train.jsonl.gz").stat().st_size > 0
    proc = olsf("expert", "--instances", "L-1", "--system", "hai", "--out", tmp_path, ok=False)
    assert proc.returncode == 2 and "small sets" in proc.stderr


BLOCKED = """
import sys

class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "onnx", "pettingzoo", "gymnasium", "ortools"):
            raise ImportError(f"no {name} here")

sys.meta_path.insert(0, Blocked())
from olsf.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def test_commands_parse_without_the_training_and_solver_extras(tmp_path):
    """The service image has neither torch nor OR-Tools: ``olsf serve`` must not need them
    to build its parser, and a trainer without its extras says which it needs (exit 2)."""
    run = lambda *a: subprocess.run([sys.executable, "-c", BLOCKED, *a], capture_output=True, text=True, timeout=300)
    proc = run("serve", "--help")
    assert proc.returncode == 0 and "--grpc-port" in proc.stdout, proc.stderr
    proc = run("train", "mappo", "--system", "hai")
    assert proc.returncode == 2 and "needs the train,env extras" in proc.stderr
    proc = run("train", "imitate", "--stage", "order", "--system", "hai")
    assert proc.returncode == 2 and "needs the train,solve extras" in proc.stderr


def test_trainer_options_come_from_their_configs():
    """A trainer's option defaults are its config dataclass's (one source for each)."""
    pytest.importorskip("torch")
    pytest.importorskip("pettingzoo")
    from olsf.cli.main import build_parser
    from olsf.training.imitation.train import TrainConfig
    from olsf.training.mappo.train import CoordinationConfig

    parser = build_parser(["train"])
    mappo = parser.parse_args(["train", "mappo", "--system", "hai"])
    default = CoordinationConfig("mappo", "hai")
    assert (mappo.iterations, mappo.lr_actor, mappo.epochs) == (default.iterations, default.lr_actor, default.epochs)
    assert (mappo.stages, mappo.curriculum) == (default.stages, default.curriculum)
    imitate = parser.parse_args(["train", "imitate", "--stage", "tote", "--system", "hai", "--no-proven-only"])
    assert (imitate.epochs, imitate.lr, imitate.k) == (
        TrainConfig("tote", "hai").epochs,
        TrainConfig("tote", "hai").lr,
        None,
    )
