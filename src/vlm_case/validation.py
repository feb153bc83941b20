"""Boundary validation shared by every layer: field checks and strict config loading.

Parameters in vlm-case are frozen dataclasses that validate themselves on construction, so a
bad value is reported with the name of the field that holds it. A settings class is declared
with :func:`settings`; a field's own range is declared with it (``speed_mps: float =
positive(20.0)``) and checked by :func:`check_fields` before the class's own
``__post_init__``, which holds the checks across fields.
:func:`from_mapping` builds such a dataclass (recursively) from a plain mapping, the shape
YAML gives, and rejects unknown keys instead of ignoring them: a typo in a config file is an
error, never a silently used default.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import reprlib
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar, dataclass_transform

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value or file is invalid; the message names the offending field."""


class InvalidInputError(ValueError):
    """A run-time input (a state, an action, an observation) is invalid; names the field."""


class UnavailableError(RuntimeError):
    """A facility the request needs is missing on this machine (e.g. an OpenGL context)."""


class WriteFaultError(RuntimeError):
    """What the tool writes could not be written (a full disk, a read-only folder, a folder
    gone): a fault of the machine, not of the input. The message says what was kept."""


def write_failure(what: str, error: OSError, kept: str) -> WriteFaultError:
    """A :class:`WriteFaultError` for ``error`` while writing ``what``, saying what was kept."""
    reason = error.strerror or type(error).__name__
    return WriteFaultError(f"{what}: cannot be written ({reason}); {kept}")


_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxtuple, _BRIEF.maxdict = 2, 4, 4, 4
_BRIEF.maxstring, _BRIEF.maxlong, _BRIEF.maxother = 60, 40, 60


def brief(value: Any) -> str:
    """A short ``repr`` of a value for a message: bounded whatever the value (a long string,
    a huge integer, a deeply nested or shared structure)."""
    return _BRIEF.repr(value)


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise :class:`ConfigError` if it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name}: expected a number, got {type(value).__name__} {brief(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise ConfigError(f"{name}: {brief(value)} is too large for a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{name}: must be finite, got {brief(value)}")
    return number


SEED_MAX = 2**63 - 1
"""The largest seed: a run's seed is stored as a signed 64-bit integer."""


def check_seeds(name: str, seeds: typing.Iterable[Any]) -> tuple[int, ...]:
    """``seeds`` as integers in 0..:data:`SEED_MAX`, or :class:`InvalidInputError` naming
    the first that is not (checked before anything runs, so none is stored half)."""
    checked = []
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
            raise InvalidInputError(
                f"{name}: must be an integer from 0 to 2**63 - 1, got {brief(seed)}"
            )
        checked.append(seed)
    return tuple(checked)


def require_positive(name: str, value: float) -> float:
    """Return ``value`` if it is a finite number > 0."""
    number = require_finite(name, value)
    if number <= 0.0:
        raise ConfigError(f"{name}: must be > 0, got {brief(value)}")
    return number


def require_negative(name: str, value: float) -> float:
    """Return ``value`` if it is a finite number < 0."""
    number = require_finite(name, value)
    if number >= 0.0:
        raise ConfigError(f"{name}: must be < 0, got {brief(value)}")
    return number


def require_non_negative(name: str, value: float) -> float:
    """Return ``value`` if it is a finite number >= 0."""
    number = require_finite(name, value)
    if number < 0.0:
        raise ConfigError(f"{name}: must be >= 0, got {brief(value)}")
    return number


def require_in_range(
    name: str,
    value: float,
    low: float,
    high: float,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    """Return ``value`` if it lies in the interval between ``low`` and ``high``."""
    number = require_finite(name, value)
    above = number >= low if low_inclusive else number > low
    below = number <= high if high_inclusive else number < high
    if not (above and below):
        left = "[" if low_inclusive else "("
        right = "]" if high_inclusive else ")"
        raise ConfigError(f"{name}: must be in {left}{low}, {high}{right}, got {brief(value)}")
    return number


FieldCheck = Callable[[str, Any], Any]
"""A field's check: called with the field's name and value, raises :class:`ConfigError`."""


def _checked(default: Any, check: FieldCheck) -> Any:
    """A dataclass field with ``default`` whose value :func:`check_fields` checks."""
    return dataclasses.field(default=default, metadata={"check": check})


def positive(default: float) -> Any:
    """A field that must hold a finite number > 0."""
    return _checked(default, require_positive)


def negative(default: float) -> Any:
    """A field that must hold a finite number < 0 (a deceleration limit, signed)."""
    return _checked(default, require_negative)


def non_negative(default: float) -> Any:
    """A field that must hold a finite number >= 0."""
    return _checked(default, require_non_negative)


def finite(default: float) -> Any:
    """A field that must hold a finite number."""
    return _checked(default, require_finite)


def within(
    default: float,
    low: float,
    high: float,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> Any:
    """A field that must hold a number between ``low`` and ``high`` (ends as given)."""

    def check(name: str, value: Any) -> float:
        return require_in_range(
            name, value, low, high, low_inclusive=low_inclusive, high_inclusive=high_inclusive
        )

    return _checked(default, check)


def require_flag(name: str, value: Any) -> bool:
    """Return ``value`` if it is a bool (YAML's true or false)."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name}: expected true or false, got {brief(value)}")
    return value


def flag(default: bool) -> Any:
    """A field that must hold true or false."""
    return _checked(default, require_flag)


def count(default: int, low: int, high: int | None = None) -> Any:
    """A field that must hold an integer (not a bool) of at least ``low`` (and at most
    ``high``)."""

    def check(name: str, value: Any) -> int:
        integer = isinstance(value, int) and not isinstance(value, bool)
        if not integer or value < low or (high is not None and value > high):
            span = f">= {low}" if high is None else f"in {low}..{high}"
            raise ConfigError(f"{name}: expected an integer {span}, got {brief(value)}")
        return int(value)

    return _checked(default, check)


def check_fields(instance: Any) -> None:
    """Check every field of a dataclass declared with a check (:func:`positive`,
    :func:`within`, ...), in declaration order; the first bad one raises, naming it."""
    for item in dataclasses.fields(instance):
        check = item.metadata.get("check")
        if check is not None:
            check(item.name, getattr(instance, item.name))


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field,))
def settings(cls: type[T]) -> type[T]:
    """A settings class: a frozen, slotted dataclass whose fields' declared ranges
    (:func:`positive`, :func:`within`, ...) are checked on construction, in declaration order,
    before the class's own ``__post_init__`` (the checks across fields) runs."""
    own = cls.__dict__.get("__post_init__")

    def post_init(self: Any) -> None:
        check_fields(self)
        if own is not None:
            own(self)

    post_init.__name__ = post_init.__qualname__ = "__post_init__"
    post_init.__doc__ = own.__doc__ if own is not None else None
    cls.__post_init__ = post_init  # type: ignore[attr-defined]
    return dataclasses.dataclass(frozen=True, slots=True)(cls)


def from_mapping(cls: type[T], data: Any, *, path: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a mapping, rejecting unknown keys.

    Missing keys take the dataclass defaults. Nested dataclass fields are built from nested
    mappings, enum fields from their values, and numbers are checked by the dataclass's own
    validation. Errors are :class:`ConfigError` naming the dotted path of the bad key.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    where = path or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(str(key) for key in data if key not in fields)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(fields))}"
        )
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        field_path = f"{path}.{key}" if path else str(key)
        kwargs[key] = _convert(hints[key], value, field_path)
    try:
        return cls(**kwargs)
    except ConfigError as error:
        raise ConfigError(f"{path}.{error}" if path else str(error)) from None


def _convert(annotation: Any, value: Any, path: str) -> Any:
    """Convert one YAML value to the annotated field type (dataclass, enum, tuple, scalar)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        if value is None:
            return None
        if len(options) == 1:
            return _convert(options[0], value, path)
        return value
    if origin is tuple:
        return _convert_tuple(typing.get_args(annotation), value, path)
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return from_mapping(annotation, value, path=path)
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        try:
            return annotation(value)
        except ValueError:
            allowed = ", ".join(str(member.value) for member in annotation)
            raise ConfigError(f"{path}: {brief(value)} is not one of {allowed}") from None
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {brief(value)}")
        return value
    if annotation is float:
        return require_finite(path, value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {brief(value)}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {brief(value)}")
        return value
    return value


def _convert_tuple(items: tuple[Any, ...], value: Any, path: str) -> tuple[Any, ...]:
    """A YAML list as ``tuple[X, ...]`` (any length) or ``tuple[A, B]`` (that many)."""
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{path}: expected a list, got {type(value).__name__} {brief(value)}")
    if len(items) == 2 and items[1] is Ellipsis:
        kinds = [items[0]] * len(value)
    else:
        kinds = list(items)
        if len(value) != len(kinds):
            raise ConfigError(f"{path}: expected {len(kinds)} values, got {len(value)}")
    return tuple(
        _convert(kind, item, f"{path}[{index}]")
        for index, (kind, item) in enumerate(zip(kinds, value, strict=True))
    )


def to_plain(value: Any) -> Any:
    """Turn a (nested) dataclass of parameters into plain YAML/JSON-ready data."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [to_plain(item) for item in value]
    return value


def json_safe(value: Any) -> Any:
    """Replace non-finite floats (which JSON cannot hold) by None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(item) for item in value]
    return value
