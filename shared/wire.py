"""The wire codec: the base message class, its field checks and msgpack encoding.

Every message carries ``v`` (schema version), ``t`` (sim time, s) and ``seq``.
Every field declares its valid range next to its type and unit; fields are
validated on creation, so a decoded message is always well formed and in range.
Any problem with a payload (a wrong type, NaN, a value outside its range)
surfaces as one exception type, :class:`MessageError`.
"""
from __future__ import annotations

import dataclasses
import sys
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import msgpack
import numpy as np

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024  # a 16,000-point scan is 192 kB; nothing near 4 MiB
INT64_MAX = 2**63 - 1
TIME_MAX_S = 1e9           # about 32 years of sim time; a Unix time stamp (1.7e9) is refused
POSITION_MAX_M = 1000.0    # |x|, |y| of any position or point the robot can see or be at
SPEED_MAX_MPS = 10.0       # linear speeds: the base's limit is 1.5 m/s
YAW_RATE_MAX_RADPS = 20.0  # yaw rates: the base's limit is 4 rad/s
NAME_MAX_CHARS = 256       # names, ids and labels
FLOAT_MAX = sys.float_info.max
POINTS_MAX = MAX_PAYLOAD_BYTES // 12  # rows of an n*3 float32 array that fit in a payload


class MessageError(ValueError):
    """A payload or field value that does not form a valid message."""


def wire_field(unit: str, doc: str, default: Any = dataclasses.MISSING, *,
               lo: float | None = None, hi: float | None = None,
               max_len: int | None = None) -> Any:
    """A message field: its unit, a one-line description and its valid range.

    Numbers take ``lo`` and ``hi`` (inclusive; without them a float may be any finite
    value and an int any 64-bit one); strings, bytes and arrays take ``max_len``
    (characters, bytes or rows) and arrays ``hi``, the largest magnitude of a value.
    Every field of the key table declares its range (a test holds it to that).
    """
    return field(default=default, metadata={"unit": unit, "doc": doc, "lo": lo, "hi": hi,
                                            "max_len": max_len})


def _float_check(lo: float, hi: float) -> Any:
    def check(name: str, value: Any) -> float:
        if type(value) is not float:  # the common case costs one test
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise MessageError(f"field {name!r} must be a number, "
                                   f"got {type(value).__name__}")
            try:
                value = float(value)
            except OverflowError as exc:
                raise MessageError(f"field {name!r} is an integer too large for a "
                                   "float") from exc
        if not lo <= value <= hi:  # also refuses NaN and the infinities
            raise MessageError(f"field {name!r} = {value} is outside [{lo:g}, {hi:g}]")
        return value
    return check


def _int_check(lo: int, hi: int) -> Any:
    def check(name: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MessageError(f"field {name!r} must be an integer, got {type(value).__name__}")
        if not lo <= value <= hi:
            raise MessageError(f"field {name!r} = {value} is outside [{lo}, {hi}]")
        return value
    return check


def _points_check(max_rows: int, max_abs: float) -> Any:
    def check(name: str, value: Any) -> np.ndarray:
        if isinstance(value, bytes | bytearray | memoryview):
            raw = bytes(value)
            if len(raw) % 12:
                raise MessageError(f"field {name!r} holds {len(raw)} bytes, not a multiple "
                                   "of 12")
            arr = np.frombuffer(raw, dtype="<f4").reshape(-1, 3)
        elif isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] == 3:
            arr = np.ascontiguousarray(value, dtype="<f4")
            arr.flags.writeable = False
        else:
            raise MessageError(f"field {name!r} must be n*3 float32 points (bytes or (n, 3) "
                               "array)")
        if len(arr) > max_rows:
            raise MessageError(f"field {name!r} holds {len(arr)} rows, at most {max_rows}")
        if arr.size and not float(np.abs(arr).max()) <= max_abs:  # NaN fails too
            raise MessageError(f"field {name!r} holds a value beyond ±{max_abs:g} (or NaN)")
        return arr
    return check


def _str_check(max_chars: int) -> Any:
    def check(name: str, value: Any) -> str:
        if not isinstance(value, str):
            raise MessageError(f"field {name!r} must be a string, got {type(value).__name__}")
        if len(value) > max_chars:
            raise MessageError(f"field {name!r} is {len(value)} characters long, at most "
                               f"{max_chars}")
        return value
    return check


def _bytes_check(max_bytes: int) -> Any:
    def check(name: str, value: Any) -> bytes:
        if not isinstance(value, bytes | bytearray):
            raise MessageError(f"field {name!r} must be bytes, got {type(value).__name__}")
        if len(value) > max_bytes:
            raise MessageError(f"field {name!r} holds {len(value)} bytes, at most {max_bytes}")
        return bytes(value)
    return check


def _kind(hint: Any) -> str:
    return "np.ndarray" if hint is np.ndarray else hint.__name__


@dataclass(frozen=True)
class FieldSpec:
    """One field's wire kind and effective valid range (what the checks enforce)."""

    kind: str               # float, int, str, bytes or np.ndarray
    lo: float | None        # numbers: the smallest valid value
    hi: float | None        # numbers: the largest; arrays: the largest magnitude
    max_len: int | None     # strings, bytes, arrays: characters, bytes or rows at most
    declared: bool          # False: a float field that gave no range (any finite value)


def field_spec(f: dataclasses.Field, kind: str) -> FieldSpec:
    """What a field's metadata declares, with the defaults filled in."""
    lo, hi, max_len = f.metadata.get("lo"), f.metadata.get("hi"), f.metadata.get("max_len")
    if kind == "float":
        declared = lo is not None and hi is not None
        return FieldSpec(kind, -FLOAT_MAX if lo is None else float(lo),
                         FLOAT_MAX if hi is None else float(hi), None, declared)
    if kind == "int":
        return FieldSpec(kind, -INT64_MAX - 1 if lo is None else int(lo),
                         INT64_MAX if hi is None else int(hi), None, True)
    default_len = {"str": NAME_MAX_CHARS, "bytes": MAX_PAYLOAD_BYTES}.get(kind, POINTS_MAX)
    bound = (POSITION_MAX_M if hi is None else hi) if kind == "np.ndarray" else None
    return FieldSpec(kind, None, bound, max_len or default_len, True)


def _make_check(spec: FieldSpec) -> Any:
    """The check of one field from its declared range."""
    if spec.kind == "float":
        return _float_check(spec.lo, spec.hi)
    if spec.kind == "int":
        return _int_check(spec.lo, spec.hi)
    if spec.kind == "str":
        return _str_check(spec.max_len)
    if spec.kind == "bytes":
        return _bytes_check(spec.max_len)
    return _points_check(spec.max_len, spec.hi)


# how each kind travels, as other languages see it (the key table's type column)
WIRE_TYPES = {"float": "float64", "int": "int64", "str": "str", "bytes": "bin",
              "np.ndarray": "bin: n*3 float32 LE"}


def _show(value: float) -> str:
    return ("2^63-1" if value == INT64_MAX else "-2^63" if value == -INT64_MAX - 1
            else f"{value:g}")


def field_range(spec: FieldSpec) -> str:
    """A field's valid range as the key table shows it, e.g. ``[-1000, 1000]``."""
    if spec.kind in ("float", "int"):
        return f"[{_show(spec.lo)}, {_show(spec.hi)}]" if spec.declared else "finite"
    if spec.kind == "str":
        return f"≤ {spec.max_len} chars"
    if spec.kind == "bytes":
        return f"≤ {spec.max_len} bytes"
    return f"≤ {spec.max_len} rows, \\|value\\| ≤ {spec.hi:g}"


@dataclass(frozen=True, kw_only=True)
class Message:
    """Base of every wire message: common header fields, validation and msgpack codec."""

    t: float = wire_field("s", "sim time the data refers to", lo=0.0, hi=TIME_MAX_S)
    seq: int = wire_field("", "per-publisher sequence number", 0, lo=0, hi=INT64_MAX)
    v: int = wire_field("", "schema version", SCHEMA_VERSION, lo=0, hi=INT64_MAX)

    _checks: ClassVar[tuple[tuple[str, Any], ...]] = ()
    _specs: ClassVar[dict[str, FieldSpec]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._checks = ()

    def __post_init__(self) -> None:
        for name, check in self._checks or self._field_checks():
            object.__setattr__(self, name, check(name, getattr(self, name)))
        if self.v != SCHEMA_VERSION:
            raise MessageError(f"{type(self).__name__}: schema version {self.v}, "
                               f"this build reads version {SCHEMA_VERSION}")
        self._validate()

    def _validate(self) -> None:
        """Hook for cross-field checks in subclasses."""

    @classmethod
    def _field_checks(cls) -> tuple[tuple[str, Any], ...]:
        """(field, check) pairs from the type hints and declared ranges, made once per class."""
        hints = typing.get_type_hints(cls)
        cls._specs = {f.name: field_spec(f, _kind(hints[f.name]))
                      for f in dataclasses.fields(cls)}
        cls._checks = tuple((name, _make_check(spec)) for name, spec in cls._specs.items())
        return cls._checks

    @classmethod
    def field_specs(cls) -> dict[str, FieldSpec]:
        """Field name -> its kind and valid range, as the checks enforce them."""
        if not cls._checks:
            cls._field_checks()
        return dict(cls._specs)

    @classmethod
    def check_field(cls, name: str, value: Any) -> Any:
        """One field's value as the wire rules take it (a float from an int, ...), or
        :class:`MessageError`: for inputs that are not msgpack, such as page messages."""
        checks = dict(cls._checks or cls._field_checks())
        return checks[name](name, value)

    @classmethod
    def field_kinds(cls) -> dict[str, str]:
        """Field name -> wire kind (float, int, str, bytes or np.ndarray)."""
        return {name: spec.kind for name, spec in cls.field_specs().items()}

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
    def describe(cls, header: bool = False) -> list[tuple[str, str, str, str, str]]:
        """(name, wire type, unit, valid range, description) of each field (beyond the
        header unless ``header``); the type says ``optional`` where a field may be left out."""
        common = () if header else {f.name for f in dataclasses.fields(Message)}
        specs = cls.field_specs()
        optional = ", optional"
        return [(f.name, WIRE_TYPES[specs[f.name].kind]
                 + (optional if f.default is not dataclasses.MISSING else ""),
                 f.metadata.get("unit", ""), field_range(specs[f.name]),
                 f.metadata.get("doc", ""))
                for f in dataclasses.fields(cls) if f.name not in common]


@dataclass(frozen=True, kw_only=True, eq=False)
class ArrayMessage(Message):
    """A message holding arrays: equal when its wire form is equal."""

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
