"""Validating access to parsed JSON: every failure is a `MissionFileError` with a JSON pointer."""

from __future__ import annotations

import json
import math
from typing import Any

from missions.errors import MissionFileError
from missions.formats._common import decode_text

__all__ = ["MISSING", "JsonReader", "dump_json", "json_float"]


class _Missing:
    """The sentinel `JsonReader.member` returns for an absent optional key."""

    def __repr__(self) -> str:
        return "MISSING"


MISSING = _Missing()


def _escape(token: str) -> str:
    return token.replace("~", "~0").replace("/", "~1")


class JsonReader:
    """Typed getters over one parsed document, naming the file and the JSON pointer."""

    def __init__(self, data: bytes | str, source: str | None) -> None:
        self.source = source
        text = decode_text(data, source)
        try:
            self.root = json.loads(text, parse_constant=self._reject_constant)
        except json.JSONDecodeError as exc:
            raise MissionFileError(
                f"invalid JSON: {exc.msg}", path=source, line=exc.lineno
            ) from exc
        except RecursionError as exc:
            raise MissionFileError("JSON nested too deeply", path=source) from exc
        except ValueError as exc:  # the constant hook, huge integers
            raise MissionFileError(f"invalid JSON: {exc}", path=source) from exc

    @staticmethod
    def _reject_constant(name: str) -> Any:
        # NaN / Infinity are not JSON; QGC writes null for NaN.
        raise ValueError(f"{name} is not a JSON value (write null)")

    def fail(self, pointer: str, message: str) -> MissionFileError:
        return MissionFileError(message, path=self.source, pointer=pointer or "/")

    @staticmethod
    def child(pointer: str, key: str | int) -> str:
        return f"{pointer}/{_escape(str(key))}"

    def member(self, obj: dict, pointer: str, key: str, *, required: bool = True) -> Any:
        value = obj.get(key, MISSING)
        if value is MISSING:
            if required:
                raise self.fail(pointer, f"missing key {key!r}")
            return MISSING
        return value

    def obj(self, value: Any, pointer: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(pointer, f"expected an object, got {_kind(value)}")
        return value

    def array(self, value: Any, pointer: str, *, length: int | None = None) -> list:
        if not isinstance(value, list):
            raise self.fail(pointer, f"expected an array, got {_kind(value)}")
        if length is not None and len(value) != length:
            raise self.fail(pointer, f"expected {length} values, got {len(value)}")
        return value

    def integer(self, value: Any, pointer: str, low: int, high: int) -> int:
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(pointer, f"expected an integer, got {_kind(value)}")
        if not low <= value <= high:
            raise self.fail(pointer, f"{value} is outside [{low}, {high}]")
        return value

    def number(self, value: Any, pointer: str, *, nullable: bool = False) -> float:
        """A finite number; null gives NaN when `nullable`."""
        if value is None and nullable:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(pointer, f"expected a number, got {_kind(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise self.fail(pointer, "number too large") from None
        if not math.isfinite(value):
            raise self.fail(pointer, f"{value} is not a finite number")
        return value

    def boolean(self, value: Any, pointer: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(pointer, f"expected true or false, got {_kind(value)}")
        return value

    def string(self, value: Any, pointer: str) -> str:
        if not isinstance(value, str):
            raise self.fail(pointer, f"expected a string, got {_kind(value)}")
        return value

    def latitude(self, value: Any, pointer: str) -> float:
        lat = self.number(value, pointer)
        if not -90.0 <= lat <= 90.0:
            raise self.fail(pointer, f"latitude {lat} is outside [-90, 90]")
        return lat

    def longitude(self, value: Any, pointer: str) -> float:
        lon = self.number(value, pointer)
        if not -180.0 <= lon <= 180.0:
            raise self.fail(pointer, f"longitude {lon} is outside [-180, 180]")
        return lon

    def altitude(self, value: Any, pointer: str) -> float:
        if value is None:
            raise self.fail(pointer, "altitude is null (NaN): an altitude must be a number")
        return self.number(value, pointer)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def json_float(value: float) -> float | None:
    """JSON has no NaN: null stands for it (as QGC writes)."""
    return None if math.isnan(value) else value


def dump_json(document: Any) -> str:
    """Indented, key-sorted (as QGC's QJsonDocument writes), strict JSON text."""
    return json.dumps(document, indent=4, sort_keys=True, allow_nan=False) + "\n"
