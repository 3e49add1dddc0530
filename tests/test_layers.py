"""The package's imports only point down (docs/architecture.md), and ``olsf`` is the one namespace.

Every module of every layer is parsed (ast: nothing is imported to check it), relative
imports resolved, function-level (lazy) imports included, and each import of the project's
own code must go to the module's own layer or one below. Inside the policies layer, the
registry is on top: no policy imports it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: ground first; a module may import its own layer and the layers before it
LAYERS = (
    "olsf.simulator",  # domain model, simulator core and dynamics, the policy protocol
    "olsf.stages",  # stage problems, their CP-SAT models and stage heuristics
    "olsf.features",  # the one feature-and-mask module
    "olsf.policies",  # heuristics, cpsat-rh, the learned heads' run time; the registry on top
    "olsf.training",  # RL env, expert trajectories, imitation learning
    "olsf.v1",  # generated gRPC stubs of the published contract
    "olsf.viewer",  # the replay page (olsf view, and the service's live view)
    "olsf.service",  # the decision service
    "olsf.cli",  # the command line
)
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


def modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for package, folder in package_dirs().items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join([package, *parts])] = path
    return out


def layer_of(module: str) -> int | None:
    for rank, layer in enumerate(LAYERS):
        if module == layer or module.startswith(layer + "."):
            return rank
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
        rank = layer_of(target)
        if rank is None or own is None:
            continue
        if rank > own:
            bad[line] = f"{at} imports {target} (layer {LAYERS[rank]}, above {LAYERS[own]})"
        elif target.startswith(REGISTRY) and module.startswith("olsf.policies.") and not module.startswith(REGISTRY):
            bad[line] = f"{at} imports {REGISTRY}, which sits above every policy"
    return list(bad.values())


def test_no_module_imports_a_layer_above_it():
    bad = []
    for module, path in modules().items():
        where = str(path.relative_to(ROOT))
        bad += violations(module, path.read_text(), path.name == "__init__.py", where)
    assert not bad, "uphill imports:\n" + "\n".join(bad)


def test_every_module_is_in_a_layer():
    assert {m for m in modules() if layer_of(m) is None} == set()
    assert set(LAYERS) == set(package_dirs())


@pytest.mark.parametrize(
    "module, source, words",
    [
        ("olsf.simulator.env", "from olsf.features import online", "layer olsf.features, above olsf.simulator"),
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
