"""Errors raised by `missions`.

Tree::

    MissionError
    ├── MissionFileError(ValueError)     a file is malformed: names file and line or JSON pointer
    │   ├── ScenarioError                a scenario YAML is malformed: names file, line and key path
    │   └── SiteFileError                a site file (GeoJSON / KML footprints, no-fly zones) is
    │                                    malformed: names file, line or pointer, and the feature
    ├── SiteEndpointError(ValueError)    a lat/lon start or goal lies in (or off) the site: names
    │                                    the footprint or no-fly zone
    ├── MissionValueError(ValueError)    a value is out of range (coordinates, NaN altitude, ...)
    ├── MissionTypeError(TypeError)      a value of the wrong type (a string where a number goes)
    └── GeoReferenceError(ValueError)    bad origin / rotation / resolution
"""

from __future__ import annotations

__all__ = [
    "GeoReferenceError",
    "MissionError",
    "MissionFileError",
    "MissionTypeError",
    "MissionValueError",
    "ScenarioError",
    "SiteEndpointError",
    "SiteFileError",
]


class MissionError(Exception):
    """Root of every error `missions` raises."""


class MissionFileError(MissionError, ValueError):
    """A mission file is malformed.

    Attributes
    ----------
    path : str or None
    line : int or None
        1-based line (text formats).
    pointer : str or None
        JSON pointer (``/mission/items/3/params``) for JSON formats.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        pointer: str | None = None,
    ) -> None:
        self.path = path
        self.line = line
        self.pointer = pointer
        where = path or "<mission>"
        if line is not None:
            where += f":{line}"
        if pointer is not None:
            where += f" at {pointer}"
        super().__init__(f"{where}: {message}")


class ScenarioError(MissionFileError):
    """A scenario file is malformed or names something that does not exist.

    Attributes
    ----------
    key : str or None
        Dotted key path at fault (``drone.radius_m``, ``goals[1]``), when known.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        key: str | None = None,
    ) -> None:
        self.key = key
        text = f"{key}: {message}" if key else message
        super().__init__(text, path=path, line=line)
        if path is None and line is None:
            # Not from a file (flags, values built in code): no "<mission>:" location prefix.
            Exception.__init__(self, text)


class MissionValueError(MissionError, ValueError):
    """A mission value is out of range or not a number."""


class MissionTypeError(MissionError, TypeError):
    """A mission value has the wrong type (e.g. a string for a coordinate)."""


class GeoReferenceError(MissionError, ValueError):
    """A geo-reference is invalid (latitude out of range, non-positive resolution, ...)."""


class SiteFileError(MissionFileError):
    """A site file is malformed.

    Attributes
    ----------
    feature : str or None
        The feature at fault as the user knows it (``feature 3 "Tower A" (id way/123)``).
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        pointer: str | None = None,
        feature: str | None = None,
    ) -> None:
        self.feature = feature
        text = f"{feature}: {message}" if feature else message
        super().__init__(text, path=path, line=line, pointer=pointer)


class SiteEndpointError(MissionError, ValueError):
    """A latitude/longitude endpoint cannot be used on a site.

    Attributes
    ----------
    endpoint : str
        ``start`` or ``goal 2``.
    feature : str or None
        The footprint or no-fly zone it lies in (or too close to).
    """

    def __init__(self, message: str, *, endpoint: str, feature: str | None = None) -> None:
        self.endpoint = endpoint
        self.feature = feature
        super().__init__(message)
