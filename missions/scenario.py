"""Scenario files: one YAML document describing a map, a drone, a route query and a link.

A scenario is validated against ``scenario.schema.json`` (next to this module; every key is
documented there), and every error names the file, the YAML line and the key path::

    warehouse.yaml:7: drone.radius: unknown key (did you mean 'radius_m'?)
    warehouse.yaml:9: goals[1][0]: expected integer, got 'a'

Relative paths (the map, a signing-key file) are relative to the scenario file. Bundled
scenarios live in the repository's ``sim_configs/`` directory; `resolve_scenario` finds them
by name (``"warehouse"``) so ``missionctl demo`` works from any working directory.

Example
-------
>>> text = "map: m.map\\nstart: [1, 2]\\ngoals: [[3, 4]]\\n"
>>> s = parse_scenario(text, base_dir=".", check_files=False)
>>> s.start, s.goals, s.mode
((1, 2), ((3, 4),), 'local')
"""

from __future__ import annotations

import difflib
import json
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from missions.errors import ScenarioError

if TYPE_CHECKING:
    import jsonschema

__all__ = [
    "DEFAULT_SCENARIO",
    "SITE_SUFFIXES",
    "DroneSettings",
    "GeoSettings",
    "LinkSettings",
    "Scenario",
    "bundled_scenarios",
    "bundled_scenarios_dir",
    "is_site_map",
    "load_scenario",
    "parse_scenario",
    "resolve_scenario",
    "scenario_schema",
]

DEFAULT_SCENARIO = "warehouse_wide"
_SCHEMA_FILE = Path(__file__).with_name("scenario.schema.json")
_HEX_KEY = re.compile(r"^[0-9a-fA-F]{64}$")
# Scenario files are small; refusing big ones keeps a mistaken path (a map, a log) from
# being parsed as YAML for minutes.
_MAX_BYTES = 1 << 20
# Map files that are sites (footprints and no-fly zones, `missions.site`), not grids.
SITE_SUFFIXES = (".geojson", ".json", ".kml")


def is_site_map(path: str | os.PathLike) -> bool:
    """Whether `path` names a site file (GeoJSON / KML) by its extension."""
    return Path(os.fspath(path)).suffix.lower() in SITE_SUFFIXES


@dataclass(frozen=True, kw_only=True)
class GeoSettings:
    """Geo-reference of the map (see the schema for each key's meaning and default).

    There is no default origin: a mission placed at a made-up position is flown there, so
    `origin_lat_deg` / `origin_lon_deg` stay None until a scenario, a flag (``--origin``) or a
    geo-referenced map gives them, and writing mission files without them is refused.
    """

    origin_lat_deg: float | None = None
    origin_lon_deg: float | None = None
    rotation_deg: float = 0.0
    home_alt_amsl_m: float = 0.0

    @property
    def has_origin(self) -> bool:
        """Whether the map's south-west corner is placed on the Earth."""
        return self.origin_lat_deg is not None and self.origin_lon_deg is not None


@dataclass(frozen=True, kw_only=True)
class DroneSettings:
    """Drone size and flight performance."""

    radius_m: float
    safety_margin_m: float = 0.0
    cruise_speed_m_s: float = 3.0
    max_accel_m_s2: float = 2.0
    altitude_m: float = 10.0


@dataclass(frozen=True, kw_only=True)
class LinkSettings:
    """MAVLink link, simulated autopilot profile and injected faults.

    ``signing_key`` is either 64 hex characters or an absolute path to a key file (relative
    paths in the YAML are resolved against the scenario file).
    """

    connect: str = "udpout:127.0.0.1:14550"
    signing_key: str | None = None
    profile: str | None = None
    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    latency_ms: float = 0.0
    seed: int = 0
    capacity: int = 1000
    timeout_s: float = 10.0

    @property
    def has_faults(self) -> bool:
        """Whether any fault (loss, duplication, reordering, corruption, latency) is asked for."""
        faults = (self.loss, self.dup, self.reorder, self.corrupt, self.latency_ms)
        return any(v > 0 for v in faults)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A parsed, validated scenario.

    Attributes
    ----------
    name : str
    description : str
    map_path : Path
        Absolute path of the map file (exists when the scenario was loaded).
    resolution_m : float or None
        Override of the map's resolution.
    georef : GeoSettings
    drone : DroneSettings
    mode, edge : str
        Inflation mode and edge handling.
    compare_modes : tuple of str
        Extra modes the demo plans for comparison.
    start : tuple[int, int] or None
        Start cell ``(x, y)``; None when the start is given as `start_latlon` and not yet
        resolved to a cell (the planner does that: `resolved`).
    goals : tuple of tuple[int, int]
        Goal cells, visited in order (empty while `goals_latlon` is not resolved).
    start_latlon : tuple[float, float] or None
        Start as WGS84 ``(lat, lon)`` degrees; required for a site map (GeoJSON / KML).
    goals_latlon : tuple of tuple[float, float]
        Goals as ``(lat, lon)``, visited in order.
    firmware, end_action : str
    hold_s : float
    link : LinkSettings
    source : Path or None
        The scenario file, when loaded from one.
    """

    name: str
    map_path: Path
    start: tuple[int, int] | None = None
    goals: tuple[tuple[int, int], ...] = ()
    start_latlon: tuple[float, float] | None = None
    goals_latlon: tuple[tuple[float, float], ...] = ()
    description: str = ""
    resolution_m: float | None = None
    georef: GeoSettings = field(default_factory=GeoSettings)
    drone: DroneSettings = field(default_factory=lambda: DroneSettings(radius_m=0.5))
    mode: str = "local"
    edge: str = "open"
    compare_modes: tuple[str, ...] = ()
    firmware: str = "px4"
    end_action: str = "land"
    hold_s: float = 0.0
    link: LinkSettings = field(default_factory=LinkSettings)
    source: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "map_path", Path(self.map_path))
        if self.start is not None:
            object.__setattr__(self, "start", _cell(self.start))
        object.__setattr__(self, "goals", tuple(_cell(g) for g in self.goals))
        if self.start_latlon is not None:
            object.__setattr__(self, "start_latlon", _latlon(self.start_latlon, "start_latlon"))
        object.__setattr__(
            self,
            "goals_latlon",
            tuple(_latlon(g, f"goals_latlon[{i}]") for i, g in enumerate(self.goals_latlon)),
        )
        object.__setattr__(self, "compare_modes", tuple(self.compare_modes))
        if self.start is None and self.start_latlon is None:
            raise ScenarioError(
                "a start is needed: start [x, y] (a cell) or start_latlon [lat, lon]",
                key="start",
            )
        if not self.goals and not self.goals_latlon:
            raise ScenarioError(
                "at least one goal is needed: goals [[x, y], ...] or goals_latlon "
                "[[lat, lon], ...]",
                key="goals",
            )
        # Validate the same way a file is validated, so flags-built scenarios get the same
        # checks and messages as YAML ones.
        _validate(_as_document(self), lines={}, source=self.source)

    @property
    def resolved(self) -> bool:
        """Whether the start and goals are cells (lat/lon endpoints resolved, or none)."""
        return self.start is not None and bool(self.goals) and (
            not self.goals_latlon or len(self.goals) == len(self.goals_latlon)
        )

    def route_cells(self) -> tuple[tuple[int, int], tuple[tuple[int, int], ...]]:
        """``(start, goals)`` as cells.

        Raises
        ------
        ScenarioError
            The endpoints are lat/lon and were not resolved against a map yet.
        """
        if self.start is None or not self.resolved:
            raise ScenarioError(
                "the start and goals are lat/lon: plan the scenario to resolve them to cells",
                key="start_latlon",
            )
        return self.start, self.goals

    @property
    def profile(self) -> str:
        """Simulated autopilot profile: ``link.profile`` or, by default, the firmware."""
        return self.link.profile or self.firmware


def _cell(value: Any) -> tuple[int, int]:
    try:
        x, y = value
        if isinstance(x, bool) or isinstance(y, bool) or int(x) != x or int(y) != y:
            raise ValueError
    except (TypeError, ValueError):
        raise ScenarioError(f"a cell is [x, y] (two integers), got {value!r}") from None
    return (int(x), int(y))


def _latlon(value: Any, key: str) -> tuple[float, float]:
    try:
        lat, lon = value
        if isinstance(lat, bool) or isinstance(lon, bool):
            raise ValueError
        lat, lon = float(lat), float(lon)
    except (TypeError, ValueError):
        raise ScenarioError(f"a position is [lat, lon] (two numbers), got {value!r}",
                            key=key) from None
    return (lat, lon)


def _as_document(s: Scenario) -> dict:
    """The scenario as the YAML document that would produce it (for validation)."""
    doc: dict[str, Any] = {
        "name": s.name,
        "description": s.description,
        "map": str(s.map_path),
        "georef": {k: v for k, v in vars(s.georef).items() if v is not None},
        "drone": vars(s.drone).copy(),
        "inflation": {"mode": s.mode, "edge": s.edge, "compare": list(s.compare_modes)},
        "firmware": s.firmware,
        "end_action": s.end_action,
        "hold_s": s.hold_s,
        "link": {k: v for k, v in vars(s.link).items() if v is not None},
    }
    if s.resolution_m is not None:
        doc["resolution_m"] = s.resolution_m
    if s.start is not None:
        doc["start"] = list(s.start)
    if s.goals:
        doc["goals"] = [list(g) for g in s.goals]
    if s.start_latlon is not None:
        doc["start_latlon"] = list(s.start_latlon)
    if s.goals_latlon:
        doc["goals_latlon"] = [list(g) for g in s.goals_latlon]
    return doc


@lru_cache(maxsize=1)
def _validator(jsonschema):
    return jsonschema.Draft202012Validator(scenario_schema())


@lru_cache(maxsize=1)
def scenario_schema() -> dict:
    """The JSON schema (draft 2020-12) scenario files are validated against."""
    return json.loads(_SCHEMA_FILE.read_text(encoding="utf-8"))


# --------------------------------------------------------------------------------------------
# YAML with line numbers: compose the node tree once, record the line of every key path, and
# reject what PyYAML would silently accept (duplicate keys, non-string keys).


def _key_path(path: tuple) -> str:
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text or "<document>"


def _collect_lines(
    node: yaml.Node, path: tuple, lines: dict[tuple, int], source: str | None
) -> None:
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag != "tag:yaml.org,2002:str":
                raise ScenarioError(
                    f"keys must be plain strings, got {key_node.value!r}",
                    path=source,
                    line=key_node.start_mark.line + 1,
                    key=_key_path(path),
                )
            key = key_node.value
            if key in seen:
                raise ScenarioError(
                    "duplicate key",
                    path=source,
                    line=key_node.start_mark.line + 1,
                    key=_key_path((*path, key)),
                )
            seen.add(key)
            key_path = (*path, key)
            lines[key_path] = key_node.start_mark.line + 1
            _collect_lines(value_node, key_path, lines, source)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            item_path = (*path, index)
            lines[item_path] = item.start_mark.line + 1
            _collect_lines(item, item_path, lines, source)


def _line_for(lines: dict[tuple, int], path: tuple) -> int | None:
    # The deepest recorded ancestor: an error inside a value points at its key's line.
    for end in range(len(path), -1, -1):
        if path[:end] in lines:
            return lines[path[:end]]
    return None


_TYPE_NAMES = {
    "number": "a number",
    "integer": "an integer",
    "string": "a string",
    "object": "a mapping",
    "array": "a list",
}


def _describe(error: jsonschema.ValidationError) -> tuple[tuple, str]:
    """(key path, one-line message) for a schema violation."""
    path = tuple(error.absolute_path)
    value = error.instance
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        unknown = sorted(k for k in value if k not in allowed)
        key = unknown[0]
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(allowed)}"
        return (*path, key), f"unknown key ({hint})"
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in value]
        return (*path, missing[0]), "required key is missing"
    if error.validator == "type":
        expected = error.validator_value
        names = [expected] if isinstance(expected, str) else list(expected)
        wanted = " or ".join(_TYPE_NAMES.get(n, n) for n in names)
        return path, f"expected {wanted}, got {value!r}"
    if error.validator == "enum":
        options = ", ".join(str(v) for v in error.validator_value)
        return path, f"{value!r} is not one of: {options}"
    if error.validator in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        word = {
            "minimum": ">=",
            "maximum": "<=",
            "exclusiveMinimum": ">",
            "exclusiveMaximum": "<",
        }[error.validator]
        return path, f"must be {word} {error.validator_value}, got {value!r}"
    if error.validator in ("minItems", "maxItems") and path and path[0] in ("start", "goals"):
        return path, f"a cell is [x, y], got {value!r}"
    if error.validator in ("minItems", "maxItems") and path and path[0] == "start_latlon":
        return path, f"a position is [lat, lon], got {value!r}"
    if (error.validator in ("minItems", "maxItems") and len(path) == 2
            and path[0] == "goals_latlon"):
        return path, f"a position is [lat, lon], got {value!r}"
    return path, error.message


def _validate(document: Any, *, lines: dict[tuple, int], source: Path | str | None) -> None:
    # Imported here: jsonschema costs a noticeable share of `import missions`, and only
    # scenario files need it.
    import jsonschema

    validator = _validator(jsonschema)
    errors = list(validator.iter_errors(document))
    if not errors:
        return
    described = [(_describe(e), e) for e in errors]
    # Report the error nearest the top of the file (what a user reads first); ties keep the
    # deepest path, which is the most specific. A missing key comes last: it is usually the
    # consequence of a misspelt one, which is the error worth reporting.
    (path, message), _ = min(
        described,
        key=lambda d: (
            d[1].validator == "required",
            _line_for(lines, d[0][0]) or 0,
            -len(d[0][0]),
        ),
    )
    raise ScenarioError(
        message,
        path=str(source) if source is not None else None,
        line=_line_for(lines, path),
        key=_key_path(path),
    )


def parse_scenario(
    text: str,
    *,
    base_dir: str | os.PathLike,
    source: str | os.PathLike | None = None,
    check_files: bool = True,
) -> Scenario:
    """Parse and validate scenario YAML.

    Parameters
    ----------
    text : str
        The YAML document.
    base_dir : path-like
        Directory relative paths (map, signing-key file) are resolved against.
    source : path-like, optional
        The file name, for error messages.
    check_files : bool
        Check that the map (and a signing-key file) exist.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Malformed YAML, an unknown key, a wrong type or range, a missing file; the message
        names the file, line and key path.
    """
    where = str(source) if source is not None else None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = " ".join(p for p in (exc.context, exc.problem) if p)
        raise ScenarioError(f"malformed YAML: {problem}", path=where, line=line) from exc
    except yaml.YAMLError as exc:
        raise ScenarioError(f"malformed YAML: {exc}", path=where) from exc
    if node is None or not isinstance(node, yaml.MappingNode):
        raise ScenarioError("a scenario must be a YAML mapping of keys to values", path=where,
                            line=1 if node is None else node.start_mark.line + 1)
    lines: dict[tuple, int] = {}
    _collect_lines(node, (), lines, where)
    _validate(data, lines=lines, source=where)

    base = Path(base_dir)
    map_path = (base / data["map"]).resolve()
    if check_files and not map_path.is_file():
        raise ScenarioError(
            f"map file not found: {map_path}", path=where, line=lines.get(("map",)), key="map"
        )
    link = dict(data.get("link", {}))
    key = link.get("signing_key")
    if key is not None and not _HEX_KEY.match(key):
        key_path = (base / key).resolve()
        if check_files and not key_path.is_file():
            raise ScenarioError(
                "signing key is neither 64 hex characters nor an existing file "
                f"({key_path})",
                path=where,
                line=lines.get(("link", "signing_key")),
                key="link.signing_key",
            )
        link["signing_key"] = str(key_path)
    for cells, latlon in (("start", "start_latlon"), ("goals", "goals_latlon")):
        if cells in data and latlon in data:
            raise ScenarioError(
                f"give {cells} (cells) or {latlon} (WGS84), not both", path=where,
                line=lines.get((latlon,)), key=latlon,
            )
    for cells, latlon, form in (("start", "start_latlon", "[x, y] / [lat, lon]"),
                                ("goals", "goals_latlon", "[[x, y], ...] / [[lat, lon], ...]")):
        if cells not in data and latlon not in data:
            raise ScenarioError(
                f"required key is missing: {cells} or {latlon} ({form})", path=where, key=cells
            )
    needs_latlon = is_site_map(str(data["map"]))
    if needs_latlon and ("start" in data or "goals" in data):
        raise ScenarioError(
            "a site map (GeoJSON / KML) has no cells before it is rasterised: give "
            "start_latlon and goals_latlon", path=where,
            line=lines.get(("start",), lines.get(("goals",))),
            key="start" if "start" in data else "goals",
        )
    if needs_latlon:
        for key in ("origin_lat_deg", "origin_lon_deg", "rotation_deg"):
            if key in data.get("georef", {}):
                raise ScenarioError(
                    "does not apply to a site map: its grid is laid north-up from its own "
                    "south-west corner (only georef.home_alt_amsl_m is used)", path=where,
                    line=lines.get(("georef", key)), key=f"georef.{key}",
                )
    inflation = data.get("inflation", {})
    name = data.get("name") or (Path(source).stem if source is not None else "scenario")
    return Scenario(
        name=name,
        description=data.get("description", ""),
        map_path=map_path,
        resolution_m=data.get("resolution_m"),
        georef=GeoSettings(**data.get("georef", {})),
        drone=DroneSettings(**data["drone"]) if "drone" in data else DroneSettings(radius_m=0.5),
        mode=inflation.get("mode", "local"),
        edge=inflation.get("edge", "open"),
        compare_modes=tuple(inflation.get("compare", ())),
        start=tuple(data["start"]) if "start" in data else None,
        goals=tuple(tuple(g) for g in data.get("goals", ())),
        start_latlon=tuple(data["start_latlon"]) if "start_latlon" in data else None,
        goals_latlon=tuple(tuple(g) for g in data.get("goals_latlon", ())),
        firmware=data.get("firmware", "px4"),
        end_action=data.get("end_action", "land"),
        hold_s=data.get("hold_s", 0.0),
        link=LinkSettings(**link),
        source=Path(source).resolve() if source is not None else None,
    )


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file (see `parse_scenario`).

    Raises
    ------
    ScenarioError
        The file is missing, unreadable, too large, not UTF-8, or invalid.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > _MAX_BYTES:
            raise ScenarioError(
                f"{size} bytes is too large for a scenario (limit {_MAX_BYTES})", path=str(path)
            )
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ScenarioError("scenario file not found", path=str(path)) from exc
    except IsADirectoryError as exc:
        raise ScenarioError("is a directory, not a scenario file", path=str(path)) from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text ({exc.reason})", path=str(path)) from exc
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror}", path=str(path)) from exc
    return parse_scenario(text, base_dir=path.parent, source=path)


# --------------------------------------------------------------------------------------------
# Bundled scenarios.


def bundled_scenarios_dir() -> Path | None:
    """The ``sim_configs`` directory holding the bundled scenarios, or None if not found.

    Looked up, in order: ``$MISSIONCTL_SIM_CONFIGS``; ``sim_configs`` next to this package (the
    repository checkout of an editable install, or site-packages: the wheel ships the
    scenarios as package data); ``./sim_configs``.
    """
    candidates = []
    env = os.environ.get("MISSIONCTL_SIM_CONFIGS")
    if env:
        candidates.append(Path(env))
    candidates.append(Path(__file__).resolve().parent.parent / "sim_configs")
    candidates.append(Path.cwd() / "sim_configs")
    for candidate in candidates:
        if (candidate / f"{DEFAULT_SCENARIO}.yaml").is_file():
            return candidate
    return None


def bundled_scenarios() -> tuple[str, ...]:
    """Names of the bundled scenarios (``sim_configs/*.yaml``), sorted."""
    directory = bundled_scenarios_dir()
    if directory is None:
        return ()
    return tuple(sorted(p.stem for p in directory.glob("*.yaml")))


def resolve_scenario(name_or_path: str | os.PathLike | None = None) -> Path:
    """The scenario file for a path, or a bundled scenario's name (default `DEFAULT_SCENARIO`).

    Raises
    ------
    ScenarioError
        Neither an existing file nor a bundled scenario.
    """
    if name_or_path is not None:
        candidate = Path(name_or_path)
        if candidate.is_file():
            return candidate
    name = DEFAULT_SCENARIO if name_or_path is None else str(name_or_path)
    directory = bundled_scenarios_dir()
    if directory is not None:
        stem = Path(name).name.removesuffix(".yaml")
        bundled = directory / f"{stem}.yaml"
        if bundled.is_file():
            return bundled
    known = ", ".join(bundled_scenarios()) or "none found (set MISSIONCTL_SIM_CONFIGS)"
    raise ScenarioError(
        f"no such scenario file or bundled scenario; bundled scenarios: {known}", path=name
    )
