"""Which package may import which (README "Architecture"), read from every module's syntax tree.

Every ``import`` / ``from ... import`` anywhere in a module counts, also inside functions: a lazy
import still makes the dependency. Imports under ``if TYPE_CHECKING:`` are left out (they never
run). The rules:

- ``planner`` imports nothing of ours.
- ``missions`` imports neither ``mavlink_bridge`` nor ``missionctl``; only the GridPath ->
  Mission builder (``missions.builder``, its helper ``missions._clearance``) and the site
  rasteriser's grid constructor import ``planner``, and no other module of ``missions`` imports
  those at module level.
- ``mavlink_bridge`` (the ground station) imports neither ``planner``, ``missionctl`` nor its
  own ``mavlink_bridge.loopback``.
- ``mavlink_bridge.loopback`` (the simulated vehicle) imports neither ``planner`` nor
  ``missionctl``.
- ``missionctl`` (the application) may import all of them.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("planner", "missions", "mavlink_bridge", "missionctl")

# Modules of `missions` that may import the planner, and how (module level or in a function).
MISSIONS_PLANNER_AT_TOP = {"missions.builder", "missions._clearance"}
MISSIONS_PLANNER_LAZY = {"missions.site._raster"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(path: Path) -> list[tuple[str, bool]]:
    """``(imported module, at module level)`` for every runtime import in the file."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[str, bool]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for other in child.orelse:
                    visit(other, top)
                continue
            if isinstance(child, ast.Import):
                found.extend((alias.name, top) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    name = ".".join([*base, child.module] if child.module else base)
                else:
                    name = child.module or ""
                found.append((name, top))
                # `from pkg import submodule` imports pkg.submodule as well.
                found.extend((f"{name}.{alias.name}", top) for alias in child.names)
            inner = top and not isinstance(
                child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            visit(child, inner)

    visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), True)
    return found


def _all_modules() -> dict[str, list[tuple[str, bool]]]:
    modules = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            modules[_module_name(path)] = _imports(path)
    return modules


MODULES = _all_modules()


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _violations(source: str, forbidden: tuple[str, ...], *, lazy_ok: bool = False) -> list[str]:
    bad = []
    for module, imports in MODULES.items():
        if not _within(module, source):
            continue
        for name, top in imports:
            if any(_within(name, f) for f in forbidden) and (top or not lazy_ok):
                bad.append(f"{module} imports {name}")
    return bad


def test_the_scan_sees_every_module_and_their_imports():
    # Guard against a scan that silently finds nothing (the rules below would pass vacuously).
    assert {"planner.jps", "missions.builder", "mavlink_bridge.client",
            "mavlink_bridge.loopback.autopilot", "missionctl.pipeline"} <= set(MODULES)
    assert ("planner", True) in MODULES["missions.builder"]
    assert ("mavlink_bridge.loopback.storage", True) in MODULES["mavlink_bridge.loopback.autopilot"]
    # A function-level import is seen, and seen as lazy.
    assert ("missionctl._plan_files", False) in MODULES["missionctl._transfers"]


def test_planner_imports_nothing_of_ours():
    assert _violations("planner", ("missions", "mavlink_bridge", "missionctl")) == []


def test_missions_imports_neither_the_ground_station_nor_the_application():
    assert _violations("missions", ("mavlink_bridge", "missionctl")) == []


def test_only_the_builder_of_missions_imports_the_planner():
    bad = []
    for module, imports in MODULES.items():
        if not _within(module, "missions") or module in MISSIONS_PLANNER_AT_TOP:
            continue
        for name, top in imports:
            if _within(name, "planner") and (top or module not in MISSIONS_PLANNER_LAZY):
                bad.append(f"{module} imports {name}")
            # The builder itself is loaded only when used.
            if top and any(_within(name, b) for b in MISSIONS_PLANNER_AT_TOP):
                bad.append(f"{module} imports {name} at module level")
    assert bad == []


def test_the_ground_station_imports_no_planner_no_application_and_no_vehicle():
    bad = [v for v in _violations("mavlink_bridge", ("planner", "missionctl",
                                                     "mavlink_bridge.loopback"))
           if not v.startswith("mavlink_bridge.loopback")]
    assert bad == []


def test_the_loopback_vehicle_imports_neither_the_planner_nor_the_application():
    assert _violations("mavlink_bridge.loopback", ("planner", "missionctl")) == []



# Firmware differences live in missions.firmware (one FirmwareProfile per autopilot).
FIRMWARE_NAMES = frozenset({"px4", "ardupilot"})
FIRMWARE_COMPARISONS_ALLOWED = {"missions.firmware"}


def _firmware_name_comparisons(path: Path) -> list[int]:
    lines = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.Compare):
            continue
        operands = [node.left, *node.comparators]
        constants = [c for o in operands
                     for c in ([o] if not isinstance(o, ast.Tuple | ast.List | ast.Set)
                               else o.elts)
                     if isinstance(c, ast.Constant) and isinstance(c.value, str)]
        if any(c.value.lower() in FIRMWARE_NAMES for c in constants):
            lines.append(node.lineno)
    return lines


def test_nothing_outside_the_firmware_profile_compares_firmware_names():
    found = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            module = _module_name(path)
            if module not in FIRMWARE_COMPARISONS_ALLOWED:
                lines = _firmware_name_comparisons(path)
                if lines:
                    found[module] = lines
    assert found == {}


def test_the_firmware_name_scan_finds_a_comparison(tmp_path):
    # The scan is not vacuous: each way of writing the comparison is found.
    source = tmp_path / "sample.py"
    source.write_text('if fw == "px4":\n    pass\nok = name in ("px4", "ardupilot")\n'
                      'other = "ArduPilot" != label\nfine = {"px4": 1}["px4"]\n')
    assert _firmware_name_comparisons(source) == [1, 3, 4]
