"""``olsf models``: every shipped head with the teacher its manifest records (issue 27: say
which teacher each shipped head had)."""

import shutil

import pytest

from olsf.cli.main import main
from olsf.policies.learned import model_store


def rows(capsys, *argv) -> dict[tuple[str, str, str], list[str]]:
    assert main(["models", *argv]) == 0
    lines = capsys.readouterr().out.splitlines()[2:]
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    return {(c[0], c[1], c[2]): c[3:] for c in cells}


def test_each_stage_of_the_served_channel_names_its_teacher(capsys):
    table = rows(capsys, "--channel", "current")
    assert {stage for _, _, stage in table} == {"order", "tote", "hold", "robot"}
    # exotec's robot head imitates exact schedules
    robot = model_store.manifest_of(model_store.DEFAULT_STORE, "exotec", "robot")
    status = robot["training_data"]["counts"]["robot"]["train"]["status"]
    total = sum(status.values())
    version, teacher, validation = table[("exotec", "current", "robot")]
    assert version == robot["version"]
    assert teacher.startswith("exact robot-stage solves")
    assert f"{100 * status['OPTIMAL'] / total:.0f}% of {total} proven optimal" in teacher
    assert validation == f"accuracy {robot['metrics']['val']['accuracy']:.3f}"
    # hai's C-SGH's trips in the shifts the learned pipeline carried out (DAgger)
    robot = model_store.manifest_of(model_store.DEFAULT_STORE, "hai", "robot")
    version, teacher, validation = table[("hai", "current", "robot")]
    assert version == robot["version"] and robot["targets"] == "online"
    acting = robot["training_data"]["acting"]
    assert teacher.startswith(f"the choices of csgh-family (tuned on the profile family) in the shifts {acting}")
    assert teacher.split(",")[0].endswith("(DAgger)")
    for system in ("hai", "exotec"):
        assert table[(system, "current", "tote")][1].startswith("the choices of csgh")  # imitation of C-SGH online
        assert "proven optima only" in table[(system, "current", "order")][1]


def test_coordination_heads_name_their_trainer_and_warm_start(capsys):
    table = rows(capsys, "--channel", "mappo")
    assert {system for system, _, _ in table} == {"hai", "exotec"}
    for (system, _, stage), (version, teacher, validation) in table.items():
        assert version == manifest_version(system, stage)
        manifest = model_store.manifest_of(model_store.DEFAULT_STORE, system, stage, "mappo")
        assert teacher.startswith(f"mappo on tote moves, {manifest['iterations']} iterations")
        assert validation == f"{manifest['val_ratio_to_csgh']:.4f} of C-SGH's moves"


def test_a_family_run_names_the_c_sgh_it_was_scored_against(capsys):
    table = rows(capsys, "--channel", "mappo-family")
    for (system, _, stage), (_, teacher, validation) in table.items():
        manifest = model_store.manifest_of(model_store.DEFAULT_STORE, system, stage, "mappo-family")
        assert manifest["reference"] == "csgh-family"
        assert teacher.endswith("of csgh-family's moves)")
        assert validation == f"{manifest['val_ratio_to_csgh']:.4f} of csgh-family's moves"


def manifest_version(system: str, stage: str) -> str:
    return model_store.current_version(model_store.DEFAULT_STORE, system, stage, "mappo")


@pytest.mark.parametrize(
    "argv,says",
    [(["--channel", "no-such"], "no channel 'no-such'"), (["--store", "/nonexistent"], "is not a folder")],
)
def test_an_unknown_channel_or_store_is_exit_2_naming_it(capsys, argv, says):
    assert main(["models", *argv]) == 2
    assert says in capsys.readouterr().err


def test_a_manifest_that_is_not_one_is_exit_2_naming_it(tmp_path, capsys):
    store = tmp_path / "store"
    shutil.copytree(model_store.DEFAULT_STORE / "hai" / "robot", store / "hai" / "robot")
    version = model_store.current_version(store, "hai", "robot")
    (store / "hai" / "robot" / version / "manifest.json").write_text("[1, 2]")
    assert main(["models", "--store", str(store), "--system", "hai"]) == 2
    assert "not the manifest of hai/robot" in capsys.readouterr().err
