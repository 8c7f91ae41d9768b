"""Errors raised by the planner.

Tree::

    PlannerError
    ├── PlannerArgumentError(ValueError) an argument outside its domain (shape, mode, range)
    ├── PlannerTypeError(TypeError)     an argument of the wrong type
    ├── MapFormatError(ValueError)      malformed map file: names the file and line or field
    ├── MapTooLargeError(ValueError)    refused before allocating: more cells than the limit
    ├── DroneSpecError(ValueError)      negative or non-finite radius / margin
    ├── EndpointError(ValueError)       start or goal outside the map, blocked, or too tight
    └── NoPathError                     no route; says whether the safety margin is the cause
"""

from __future__ import annotations

__all__ = [
    "DroneSpecError",
    "EndpointError",
    "MapFormatError",
    "MapTooLargeError",
    "NoPathError",
    "PlannerArgumentError",
    "PlannerError",
    "PlannerTypeError",
]


class PlannerError(Exception):
    """Root of every error the planner raises."""


class PlannerArgumentError(PlannerError, ValueError):
    """A planner function was given a value outside its domain: an array of the wrong shape
    or dtype, an unknown mode or edge rule, a negative or non-finite number. Still a
    ValueError, so callers that caught one keep working."""


class PlannerTypeError(PlannerError, TypeError):
    """A planner function was given an argument of the wrong type (a TypeError too)."""


class MapFormatError(PlannerError, ValueError):
    """A map file is malformed.

    Attributes
    ----------
    path : str or None
        The file.
    line : int or None
        1-based line number, where the format has lines.
    field : str or None
        The field (YAML key, header name) at fault.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.path = path
        self.line = line
        self.field = field
        where = path or "<map>"
        if line is not None:
            where += f":{line}"
        if field is not None:
            where += f" [{field}]"
        super().__init__(f"{where}: {message}")


class MapTooLargeError(PlannerError, ValueError):
    """A map has more cells than the configured limit (checked before allocating)."""

    def __init__(self, *, path: str | None, cells: int, limit: int) -> None:
        self.path = path
        self.cells = cells
        self.limit = limit
        super().__init__(
            f"{path or '<map>'}: {cells} cells exceeds the limit of {limit} cells"
        )


class DroneSpecError(PlannerError, ValueError):
    """The drone's radius or margin is negative, infinite or NaN."""


class EndpointError(PlannerError, ValueError):
    """A start or goal cell cannot be used.

    Attributes
    ----------
    which : str
        ``"start"`` or ``"goal"``.
    cell : tuple[int, int]
        The cell ``(x, y)`` as given.
    reason : str
        ``"outside"``, ``"blocked"``, ``"too_tight"`` or ``"invalid"`` (not two integers).
    clearance_m : float or None
        The cell centre's clearance, when inside the map.
    required_m : float or None
        The clearance the drone needs there (its radius).
    """

    def __init__(
        self,
        *,
        which: str,
        cell: tuple[int, int],
        reason: str,
        clearance_m: float | None = None,
        required_m: float | None = None,
        detail: str = "",
    ) -> None:
        self.which = which
        self.cell = cell
        self.reason = reason
        self.clearance_m = clearance_m
        self.required_m = required_m
        text = f"{which} cell {cell} is unusable ({reason})"
        if clearance_m is not None and required_m is not None:
            text += f": clearance {clearance_m:.3f} m, needs at least {required_m:.3f} m"
        if detail:
            text += f"; {detail}"
        super().__init__(text)


class NoPathError(PlannerError):
    """No route connects start and goal.

    Attributes
    ----------
    start, goal : tuple[int, int]
        The query.
    cause : str
        ``"disconnected"``: unreachable even with no inflation at all;
        ``"drone_too_wide"``: reachable for a point, but no passage fits the drone's body;
        ``"safety_margin"``: the drone fits, but the inflation mode closed the way.
    narrowest_passage_m : float or None
        Width of the narrowest passage on the best route for a point robot (metres),
        to compare with the drone's diameter: the true width of an axis-aligned gap, judged
        on the half-cell lattice (see `planner.plan_path`).
    drone_diameter_m : float or None
    """

    def __init__(
        self,
        message: str,
        *,
        start: tuple[int, int],
        goal: tuple[int, int],
        cause: str,
        narrowest_passage_m: float | None = None,
        drone_diameter_m: float | None = None,
    ) -> None:
        self.start = start
        self.goal = goal
        self.cause = cause
        self.narrowest_passage_m = narrowest_passage_m
        self.drone_diameter_m = drone_diameter_m
        super().__init__(message)
