"""The layers of the repository, enforced on its import statements (read with ast, nothing is
imported):

* ``common`` imports nothing of ``sim``, ``services`` or ``zennav``;
* ``sim`` imports only ``common`` (and itself) of the repository;
* a service package ``services/<a>`` imports no ``services/<b>`` (b != a), and never ``zennav``;
* of the services only ``world_sim`` (the simulator's service) imports ``sim``: the others
  read their inputs from the bus and their files (a map file, not a scenario);
* nothing outside ``zennav`` imports ``zennav`` (the tests aside: they test it);
* the operator floor (``zennav``) never imports the research floor (``zennav.lab``): only the
  entry point, ``zennav.cli``, names both.

Every import counts: at the top, inside functions, under ``if TYPE_CHECKING``, relative ones,
and ``importlib.import_module("...")`` / ``__import__("...")`` with a literal name.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("common", "sim", "services", "zennav")
SIM_SERVICES = ("world_sim",)  # the services that may import sim


def module_of(path: Path, root: Path = REPO_ROOT) -> tuple[str, bool]:
    """The dotted module name of a file under ``root``, and whether it is a package."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    if is_package:
        parts = parts[:-1]
    return ".".join(parts), is_package


def imports_of(module: str, is_package: bool, source: str) -> Iterator[tuple[int, str]]:
    """(line, dotted name) of everything the source imports, relative imports resolved."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                if not is_package:
                    base = base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            yield node.lineno, target
            for alias in node.names:  # `from services import map_server` names a module
                if alias.name != "*":
                    yield node.lineno, f"{target}.{alias.name}"
        elif isinstance(node, ast.Call) and node.args:
            f = node.func
            name = (
                f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            )
            arg = node.args[0]
            is_literal = isinstance(arg, ast.Constant) and isinstance(arg.value, str)
            if name in ("import_module", "__import__") and is_literal:
                yield node.lineno, str(getattr(arg, "value", ""))


def rule_broken(importer: str, imported: str) -> str | None:
    """Why ``importer`` may not import ``imported``, or None when it may."""
    src, dst = importer.split("."), imported.split(".")
    if dst[0] == src[0] == "zennav":
        lab = dst[1:2] == ["lab"]
        if lab and src[1:2] != ["lab"] and importer != "zennav.cli":
            return "the operator floor (zennav) imports nothing of the lab (zennav.lab)"
        return None
    if dst[0] not in LAYERS:
        return None
    if dst[0] == "zennav":
        return "only zennav imports zennav"
    if src[0] == "common" and dst[0] != "common":
        return "common imports nothing of sim, services or zennav"
    if src[0] == "sim" and dst[0] not in ("common", "sim"):
        return "sim imports only common"
    if src[0] == "services" and dst[0] == "sim":
        own = src[1] if len(src) > 1 else ""
        if own not in SIM_SERVICES:
            return f"services.{own} imports nothing of sim (only {', '.join(SIM_SERVICES)} does)"
    if src[0] == "services" and dst[0] == "services" and len(dst) > 1:
        own = src[1] if len(src) > 1 else ""
        if dst[1] != own:
            return f"services.{own} imports no other service (services.{dst[1]})"
    return None


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    out = []
    for line, name in imports_of(module, is_package, source):
        why = rule_broken(module, name)
        if why is not None:
            out.append(f"{module}:{line}: imports {name}: {why}")
    return sorted(set(out))


def repository_files() -> list[Path]:
    return sorted(
        p
        for layer in LAYERS
        for p in (REPO_ROOT / layer).rglob("*.py")
        if "__pycache__" not in p.parts
    )


# ---------------------------------------------------------------- the checker itself


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("common.grid", "import sim.world"),
        ("common.grid", "from services.map_server.node import MapServerNode"),
        ("common.grid", "def f():\n    from zennav import lockstep\n"),
        ("common.grid", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import sim\n"),
        ("common.grid", "import importlib\nimportlib.import_module('services.world_sim.node')\n"),
        ("common.grid", "__import__('zennav.cli')\n"),
        ("sim.world", "from services.local_planner.dwa import DwaConfig"),
        ("sim.world", "import zennav.lab.lockstep as z"),
        ("services.global_planner.node", "from services.map_server.config import MapServerConfig"),
        ("services.global_planner.node", "from services import keypoint_manager"),
        ("services.global_planner.node", "from ..map_server import node"),
        ("services.global_planner.node", "from zennav.paths import REPO"),
        ("services.global_planner", "import services.common_node"),
        ("services.common_node", "from services.map_server import node"),
        ("zennav.up_cmd", "from zennav.lab import lockstep"),
        ("zennav.up_cmd", "def f():\n    from zennav.lab.draw import draw_plan\n"),
        ("zennav.status_cmd", "import zennav.lab.bench.bus"),
        ("services.map_server.node", "from sim.scenario import load_scenario"),
        ("services.global_planner.node", "import sim.world"),
        ("services.local_planner.node", "def f():\n    from sim import sensors\n"),
        ("services.recorder", "import importlib\nimportlib.import_module('sim.scenario')\n"),
        ("services", "import sim"),
    ],
)
def test_the_checker_finds_a_forbidden_import(module: str, source: str) -> None:
    assert violations(module, source, is_package=module.count(".") < 2)


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("common.node", "from common.bus import MemoryBus\nimport numpy as np\nimport zenoh"),
        ("common.node", "from . import bus\nfrom .clock import SimClock"),
        ("sim.world", "from common.grid import OccupancyGrid\nfrom sim.sensors import Tracker"),
        ("services.world_sim.node", "from sim.scenario import load_scenario\nimport sim.world"),
        ("services.world_sim", "from sim import sensors"),
        ("services.map_server.node", "from common.maps import load_map"),
        ("services.map_server.node", "from services.map_server.config import MapServerConfig"),
        ("services.map_server.node", "from .config import MapServerConfig\nfrom . import node"),
        ("services.map_server.node", "from common.node import Node\nimport services.map_server"),
        ("zennav.lab.lockstep", "from services.world_sim.node import WorldSimNode\nimport zennav"),
        ("zennav.lab.lockstep", "from sim.scenario import Scenario\nfrom . import paths"),
        ("zennav.lab.plan_cmd", "from zennav.errors import CliError\nfrom zennav import figure"),
        ("zennav.cli", "from zennav.lab import bench\nfrom zennav import up_cmd"),
    ],
)
def test_the_checker_allows_what_the_layers_allow(module: str, source: str) -> None:
    assert violations(module, source, is_package=False) == []


def test_relative_imports_resolve_against_the_package() -> None:
    found = {n for _, n in imports_of("services.map_server.node", False, "from .. import x")}
    assert "services.x" in found
    found = {n for _, n in imports_of("services.map_server", True, "from .config import C")}
    assert "services.map_server.config" in found
    found = {n for _, n in imports_of("sim.world", False, "from ..zennav import cli")}
    assert "zennav.cli" in found


# ---------------------------------------------------------------- the repository


def test_the_repository_keeps_its_layers() -> None:
    files = repository_files()
    seen_layers = {module_of(p)[0].split(".")[0] for p in files}
    assert seen_layers == set(LAYERS)
    found: list[str] = []
    imports = 0
    for p in files:
        module, is_package = module_of(p)
        source = p.read_text()
        imports += sum(1 for _ in imports_of(module, is_package, source))
        found += violations(module, source, is_package)
    assert found == [], "\n".join(found)
    assert imports > 100  # the checker did read real imports


def test_the_repository_scan_sees_real_cross_layer_imports() -> None:
    """A canary: imports the layers allow are seen, so an empty violation list means something."""
    p = REPO_ROOT / "services" / "world_sim" / "node.py"
    module, is_package = module_of(p)
    assert module == "services.world_sim.node"
    names = {n for _, n in imports_of(module, is_package, p.read_text())}
    assert any(n.startswith("sim.") for n in names)  # the simulator's service may
    assert "common.node" in names
    # the same file with one more import breaks the rule
    bad = p.read_text() + "\nfrom services.map_server.node import MapServerNode\n"
    line = bad.count("\n")
    why = "services.world_sim imports no other service (services.map_server)"
    assert violations(module, bad) == sorted(
        [
            f"{module}:{line}: imports services.map_server.node: {why}",
            f"{module}:{line}: imports services.map_server.node.MapServerNode: {why}",
        ]
    )
    # map_server with the simulator's import it had: the rule for services breaks
    p = REPO_ROOT / "services" / "map_server" / "node.py"
    module, _ = module_of(p)
    names = {n for _, n in imports_of(module, False, p.read_text())}
    assert "common.node" in names
    assert not any(n.split(".")[0] == "sim" for n in names)
    bad = p.read_text() + "\nfrom sim.scenario import load_scenario\n"
    line = bad.count("\n")
    why = "services.map_server imports nothing of sim (only world_sim does)"
    assert violations(module, bad) == sorted(
        [
            f"{module}:{line}: imports sim.scenario: {why}",
            f"{module}:{line}: imports sim.scenario.load_scenario: {why}",
        ]
    )
