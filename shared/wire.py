"""The wire codec: the base message class, its field checks and msgpack encoding.

Every message carries ``v`` (schema version), ``t`` (sim time, s) and ``seq``.
Fields are validated on creation, so a decoded message is always well formed;
any problem with a payload surfaces as one exception type, :class:`MessageError`.
"""
from __future__ import annotations

import dataclasses
import math
import operator
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import msgpack
import numpy as np

SCHEMA_VERSION = 1


class MessageError(ValueError):
    """A payload or field value that does not form a valid message."""



def wire_field(unit: str, doc: str, default: Any = dataclasses.MISSING) -> Any:
    """A message field with its unit and a one-line description (for the key table)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


def _check_float(name: str, value: Any) -> float:
    if type(value) is not float:  # the common case costs one test
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise MessageError(f"field {name!r} must be a number, got {type(value).__name__}")
        value = float(value)
    if not math.isfinite(value):
        raise MessageError(f"field {name!r} must be finite, got {value}")
    return value


def _check_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MessageError(f"field {name!r} must be an integer, got {type(value).__name__}")
    return value


def _check_points(name: str, value: Any) -> np.ndarray:
    if isinstance(value, bytes | bytearray | memoryview):
        raw = bytes(value)
        if len(raw) % 12:
            raise MessageError(f"field {name!r} holds {len(raw)} bytes, not a multiple of 12")
        return np.frombuffer(raw, dtype="<f4").reshape(-1, 3)
    if isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] == 3:
        arr = np.ascontiguousarray(value, dtype="<f4")
        arr.flags.writeable = False
        return arr
    raise MessageError(f"field {name!r} must be n*3 float32 points (bytes or (n, 3) array)")


def _check_str(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise MessageError(f"field {name!r} must be a string, got {type(value).__name__}")
    return value


def _check_bytes(name: str, value: Any) -> bytes:
    if not isinstance(value, bytes | bytearray):
        raise MessageError(f"field {name!r} must be bytes, got {type(value).__name__}")
    return bytes(value)


_CHECKS = {"float": _check_float, "int": _check_int, "str": _check_str, "bytes": _check_bytes,
           "np.ndarray": _check_points}


@dataclass(frozen=True, kw_only=True)
class Message:
    """Base of every wire message: common header fields, validation and msgpack codec."""

    t: float = wire_field("s", "sim time the data refers to")
    seq: int = wire_field("", "per-publisher sequence number", 0)
    v: int = wire_field("", "schema version", SCHEMA_VERSION)

    _checks: ClassVar[tuple[tuple[str, Any], ...]]
    _other_checks: ClassVar[tuple[tuple[str, Any], ...]]
    _floats: ClassVar[Any]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._checks = ()

    def __post_init__(self) -> None:
        checks = self._checks or self._field_checks()
        floats = self._floats(self)
        if all(type(v) is float for v in floats) and math.isfinite(sum(floats)):
            checks = self._other_checks  # every float field is a finite float already
        for name, check in checks:
            object.__setattr__(self, name, check(name, getattr(self, name)))
        if self.v != SCHEMA_VERSION:
            raise MessageError(f"{type(self).__name__}: schema version {self.v}, "
                               f"this build reads version {SCHEMA_VERSION}")
        self._validate()

    def _validate(self) -> None:
        """Hook for cross-field checks in subclasses."""

    @classmethod
    def _field_checks(cls) -> tuple[tuple[str, Any], ...]:
        """(field, check) pairs from the type hints, worked out once per class."""
        hints = typing.get_type_hints(cls)
        cls._checks = tuple(
            (f.name, _CHECKS["np.ndarray" if hints[f.name] is np.ndarray
                             else hints[f.name].__name__])
            for f in dataclasses.fields(cls))
        # the fast path: a sum of finite floats is finite unless it overflows (then the
        # field-by-field checks decide), so one pass clears every float field at once
        float_names = [name for name, check in cls._checks if check is _check_float]
        get = operator.attrgetter(*float_names) if float_names else (lambda _: ())
        cls._floats = staticmethod(get if len(float_names) != 1 else lambda msg: (get(msg),))
        cls._other_checks = tuple(c for c in cls._checks if c[1] is not _check_float)
        return cls._checks

    @classmethod
    def field_kinds(cls) -> dict[str, str]:
        """Field name -> wire kind (float, int, str, bytes or np.ndarray)."""
        kind_of = {check: kind for kind, check in _CHECKS.items()}
        return {name: kind_of[check] for name, check in (cls._checks or cls._field_checks())}

    def to_dict(self) -> dict[str, Any]:
        """Plain field map as sent on the wire (points as little-endian float32 bytes)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = value.tobytes() if isinstance(value, np.ndarray) else value
        return out

    def to_bytes(self, seq: int | None = None) -> bytes:
        """Encode as a msgpack map with string field names (``seq`` overrides the field)."""
        fields = self.to_dict()
        if seq is not None:
            fields["seq"] = seq
        return msgpack.packb(fields, use_bin_type=True)

    @classmethod
    def from_bytes(cls, payload: bytes) -> Self:
        """Decode a msgpack payload; raises :class:`MessageError` on any defect."""
        try:
            data = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        except (ValueError, TypeError, msgpack.UnpackException) as exc:
            raise MessageError(f"{cls.__name__}: payload is not valid msgpack ({exc})") from exc
        if not isinstance(data, dict):
            raise MessageError(f"{cls.__name__}: payload must be a map, "
                               f"got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        # fields with a default (seq, v, and fields added to a message later) may be absent
        required = [f.name for f in dataclasses.fields(cls)
                    if f.default is dataclasses.MISSING]
        missing = [n for n in required if n not in data]
        if missing:
            raise MessageError(f"{cls.__name__}: missing field(s) {', '.join(missing)}")
        try:
            return cls(**{n: data[n] for n in names if n in data})
        except TypeError as exc:
            raise MessageError(f"{cls.__name__}: {exc}") from exc

    @classmethod
    def describe(cls) -> list[tuple[str, str, str]]:
        """(name, unit, description) of each field beyond the common header."""
        common = {f.name for f in dataclasses.fields(Message)}
        return [(f.name, f.metadata.get("unit", ""), f.metadata.get("doc", ""))
                for f in dataclasses.fields(cls) if f.name not in common]


@dataclass(frozen=True, kw_only=True, eq=False)
class ArrayMessage(Message):
    """A message holding arrays: equal when its wire form is equal."""

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
