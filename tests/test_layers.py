"""The package's imports only point down a graph of layers (docs/architecture.md), and
``olsf`` is the one namespace.

Every module of every layer is parsed (ast: nothing is imported to check it), relative
imports resolved, function-level (lazy) imports included, and each import of the project's
own code must go to the module's own layer or to one its layer lists in ``MAY_IMPORT``.
The layers are a graph, not a ladder: the service and the viewer sit above training in
the tree but may not import it (torch and the trainers stay out of what is served).
Inside the policies layer, the registry is on top: no policy imports it.
"""

from __future__ import annotations

import ast
import graphlib
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SIMULATOR, STAGES, FEATURES, POLICIES = "olsf.simulator", "olsf.stages", "olsf.features", "olsf.policies"
TRAINING, V1, VIEWER, SERVICE, CLI = "olsf.training", "olsf.v1", "olsf.viewer", "olsf.service", "olsf.cli"
#: layer -> the other layers its modules may import (each may import its own)
MAY_IMPORT: dict[str, frozenset[str]] = {
    SIMULATOR: frozenset(),  # domain model, simulator core and dynamics, the policy protocol
    STAGES: frozenset({SIMULATOR}),  # stage problems, their CP-SAT models and stage heuristics
    FEATURES: frozenset({SIMULATOR, STAGES}),  # the one feature-and-mask module
    POLICIES: frozenset({SIMULATOR, STAGES, FEATURES}),  # heuristics, cpsat-rh, the heads' run time; the registry
    TRAINING: frozenset({SIMULATOR, STAGES, FEATURES, POLICIES}),  # RL env, expert trajectories, imitation, MAPPO
    V1: frozenset(),  # generated gRPC stubs of the published contract
    VIEWER: frozenset({SIMULATOR}),  # the replay page (olsf view, and the service's live view)
    SERVICE: frozenset({SIMULATOR, STAGES, FEATURES, POLICIES, V1, VIEWER}),  # the decision service: no training
    CLI: frozenset({SIMULATOR, STAGES, FEATURES, POLICIES, TRAINING, V1, VIEWER, SERVICE}),  # the command line
}
REGISTRY = "olsf.policies.registry"
#: the folders' own names: importing one bare means a second, shadowing top-level package
BARE = {"simulator", "stages", "features", "policies", "training", "service", "cli", "heads", "viewer"}


#: installed packages that hold data, not code (the model store's served heads)
DATA_PACKAGES = {"olsf.model_store"}


def package_dirs() -> dict[str, Path]:
    """The packages of code and their folders (pyproject's package-dir)."""
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    return {package: ROOT / folder for package, folder in mapping.items() if package not in DATA_PACKAGES}


def test_data_packages_hold_no_code():
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    for package in DATA_PACKAGES:
        assert not list((ROOT / mapping[package]).rglob("*.py")), package


def modules(dirs: dict[str, Path] | None = None) -> dict[str, Path]:
    """Every module of the packages (by default the project's): dotted name -> file."""
    out = {}
    for package, folder in (package_dirs() if dirs is None else dirs).items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join([package, *parts])] = path
    return out


def layer_of(module: str) -> str | None:
    for layer in MAY_IMPORT:
        if module == layer or module.startswith(layer + "."):
            return layer
    return None


def imports(module: str, source: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module) for every import in ``source``, at any depth."""
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            found.append((node.lineno, target))
            # ``from olsf.policies import registry`` imports the submodule: check it as such
            found += [(node.lineno, f"{target}.{alias.name}") for alias in node.names if target.startswith("olsf")]
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.append((node.lineno, node.args[0].value))
    return found


def violations(module: str, source: str, is_package: bool = False, where: str = "") -> list[str]:
    own = layer_of(module)
    bad = {}  # line -> the first problem on it
    for line, target in imports(module, source, is_package):
        if line in bad:
            continue
        at = f"{where or module}:{line}"
        if target.split(".")[0] in BARE:
            bad[line] = f"{at} imports {target!r} as a top-level package; it is olsf.{target}"
            continue
        layer = layer_of(target)
        if layer is None or own is None:
            continue
        if layer != own and layer not in MAY_IMPORT[own]:
            bad[line] = f"{at} imports {target} (layer {layer}, which {own} may not import)"
        elif target.startswith(REGISTRY) and module.startswith("olsf.policies.") and not module.startswith(REGISTRY):
            bad[line] = f"{at} imports {REGISTRY}, which sits above every policy"
    return list(bad.values())


def tree_violations(dirs: dict[str, Path], root: Path) -> list[str]:
    """Every forbidden import in the modules of ``dirs`` (package -> folder), named by file under ``root``."""
    bad = []
    for module, path in modules(dirs).items():
        where = str(path.relative_to(root))
        bad += violations(module, path.read_text(), path.name == "__init__.py", where)
    return bad


def test_no_module_imports_a_layer_its_layer_may_not():
    bad = tree_violations(package_dirs(), ROOT)
    assert not bad, "imports against the layer graph:\n" + "\n".join(bad)


def test_the_tree_check_reports_a_service_module_that_imports_training(tmp_path):
    """The same scan over a small tree: one service module importing training (lazily, as a
    torch-free service must never do), one importing what it may."""
    (tmp_path / "service").mkdir()
    (tmp_path / "service" / "__init__.py").write_text("")
    (tmp_path / "service" / "ok.py").write_text("from olsf.policies.registry import make_policy\n")
    (tmp_path / "service" / "bad.py").write_text("import json\n\n\ndef train():\n    from olsf.training import env\n")
    bad = tree_violations({SERVICE: tmp_path / "service"}, tmp_path)
    assert bad == [
        "service/bad.py:5 imports olsf.training (layer olsf.training, which olsf.service may not import)",
    ]


def test_every_module_is_in_a_layer():
    assert {m for m in modules() if layer_of(m) is None} == set()
    assert set(MAY_IMPORT) == set(package_dirs())


def reachable(layer: str, graph: dict[str, frozenset[str]] = MAY_IMPORT) -> set[str]:
    """The layers ``layer`` imports directly or through the layers it may import."""
    seen: set[str] = set()
    todo = list(graph[layer])
    while todo:
        if (nxt := todo.pop()) not in seen:
            seen.add(nxt)
            todo += graph[nxt]
    return seen


def test_what_is_served_reaches_no_training():
    """Not even through a layer it may import: the service's and the viewer's imports stay torch-free."""
    assert TRAINING not in reachable(SERVICE) | reachable(VIEWER)
    assert TRAINING in reachable(SERVICE, {**MAY_IMPORT, POLICIES: MAY_IMPORT[POLICIES] | {TRAINING}})


def test_the_layers_form_a_graph_without_cycles():
    """Imports point down: no layer may import, through others, a layer that may import it."""
    assert all(set(allowed) <= set(MAY_IMPORT) for allowed in MAY_IMPORT.values())
    assert list(graphlib.TopologicalSorter(MAY_IMPORT).static_order())  # raises CycleError on a cycle
    cyclic = {**MAY_IMPORT, SIMULATOR: frozenset({CLI})}
    with pytest.raises(graphlib.CycleError):
        list(graphlib.TopologicalSorter(cyclic).static_order())


@pytest.mark.parametrize(
    "module, source, words",
    [
        ("olsf.simulator.env", "from olsf.features import online", "olsf.features, which olsf.simulator may not"),
        ("olsf.service.fallback", "from olsf.training.env import WarehouseEnv", "olsf.service may not import"),
        ("olsf.viewer.replay", "import olsf.training.expert", "olsf.training, which olsf.viewer may not"),
        ("olsf.viewer.replay", "from olsf.policies import csgh", "olsf.policies, which olsf.viewer may not"),
        ("olsf.policies.x", "def f():\n    from olsf.training import expert", "olsf.training"),  # lazy counts
        ("olsf.stages.solve", "from ..policies.learned import stage_solve", "olsf.policies.learned"),  # relative
        ("olsf.policies.csgh", "from olsf.policies import registry", "sits above every policy"),
        ("olsf.service.fallback", "import simulator.domain", "top-level package"),
        ("olsf.features.x", "importlib.import_module('olsf.service.rest')", "olsf.service.rest"),
    ],
)
def test_the_checker_names_an_uphill_import(module, source, words):
    [message] = violations(module, source)
    assert words in message and module in message


def test_downhill_and_own_layer_imports_pass():
    source = "from olsf.simulator.domain import Decision\nfrom olsf.policies import csgh\nfrom . import tote_rules\n"
    assert violations("olsf.policies.r3", source) == []
    assert violations(REGISTRY, "from olsf.policies.learned.bq import bq") == []
    served = "from olsf.policies.registry import make_policy\nfrom olsf.viewer import replay\nfrom olsf.v1 import x\n"
    assert violations("olsf.service.rest", served) == []
    assert violations("olsf.cli.main", "from olsf.training import env\nfrom olsf.service import server") == []


def test_only_the_olsf_namespace_is_installed(tmp_path):
    """From outside the repository the folders are not packages of their own."""
    code = (
        "import importlib.util as u, olsf.simulator, olsf.service, olsf.cli.main\n"
        "print(sorted(n for n in ('simulator', 'service', 'training', 'features', 'heads', 'policies', 'stages', 'cli')"
        " if u.find_spec(n) is not None))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True, timeout=60
    )
    assert out.stdout.strip() == "[]"
