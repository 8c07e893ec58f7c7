"""TOML configuration loaded into frozen dataclasses, validated strictly.

Every service config is a dataclass tree. ``load_dataclass`` rejects missing
keys, unknown keys and wrong types with one line naming the file, the dotted
key and the expected type, e.g.::

    ConfigError: services/sim/config.toml: key 'loop.rate_hz': expected float, got str ('fast')

Defaults declared on the dataclass make a key optional. Numbers are range-checked too: each
config dataclass declares ``RANGES = {field: Range(...)}`` for its numeric fields (a test keeps
that complete), and a value out of range is one line as well::

    ConfigError: --set service.gait_status_rate_hz: expected > 0, got 0

A key given with ``--set`` is named as ``--set <key>``, not as the file it overrides.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file is unreadable or does not match its schema."""


@dataclasses.dataclass(frozen=True)
class Range:
    """The values a numeric setting may take (inclusive ``ge``/``le``, exclusive ``gt``/``lt``)."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None

    def contains(self, v: float) -> bool:
        return (
            (self.gt is None or v > self.gt)
            and (self.ge is None or v >= self.ge)
            and (self.lt is None or v < self.lt)
            and (self.le is None or v <= self.le)
        )

    def describe(self) -> str:
        bounds = ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
        parts = [f"{op} {b:g}" for op, b in bounds if b is not None]
        return " and ".join(parts) or "any finite number"


POSITIVE = Range(gt=0)
NON_NEGATIVE = Range(ge=0)
FRACTION = Range(ge=0, le=1)
ANY = Range()  # any finite number (finiteness is checked for every float)


class _Source(str):
    """Where values come from: the file's name, plus the keys ``--set`` overrode."""

    overridden: frozenset[str] = frozenset()


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _loc(file: str, key: str) -> str:
    if key.split("[", 1)[0] in getattr(file, "overridden", ()):
        return f"--set {key}"
    if not key.isprintable():  # a key from hostile input may hold newlines: the error stays one line
        key = repr(key)[1:-1]
    return f"{file}: key '{key}'"


def _violation(value: Any, rng: Range, key: str) -> tuple[str, Any] | None:
    """(key, value) of the first number in ``value`` (one, or a list/tuple) outside ``rng``."""
    values = value if isinstance(value, (list, tuple)) else (value,)
    for i, v in enumerate(values):
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if number and not (math.isfinite(v) and rng.contains(v)):
            return (f"{key}[{i}]" if values is value else key), v
    return None


def _check_range(value: Any, rng: Range, file: str, key: str) -> None:
    bad = _violation(value, rng, key)
    if bad is not None:
        raise ConfigError(f"{_loc(file, bad[0])}: expected {rng.describe()}, got {bad[1]!r}")


def check_ranges(obj: Any, prefix: str = "") -> None:
    """Check a config dataclass built in code against its ``RANGES`` (the loader does this for
    values from files); ValueError naming ``<prefix><key>``."""
    for name, rng in getattr(obj, "RANGES", {}).items():
        bad = _violation(getattr(obj, name), rng, f"{prefix}{name}")
        if bad is not None:
            raise ValueError(f"{bad[0]}: expected {rng.describe()}, got {bad[1]!r}")


def ranges_missing(cls: type) -> list[str]:
    """Numeric fields (int, float, or tuples of them) of ``cls`` and its nested config
    dataclasses without a declared Range (tests keep this list empty)."""
    out: list[str] = []
    hints = typing.get_type_hints(cls)
    ranges = getattr(cls, "RANGES", {})
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        inner = [a for a in typing.get_args(tp) if a is not type(None) and a is not Ellipsis] or [tp]
        if any(dataclasses.is_dataclass(a) for a in inner):
            for a in inner:
                if dataclasses.is_dataclass(a):
                    out.extend(f"{cls.__name__}.{f.name}.{m}" for m in ranges_missing(a))
        elif any(a in (int, float) for a in inner) and f.name not in ranges:
            out.append(f"{cls.__name__}.{f.name}")
    return out


def _convert(value: Any, tp: Any, file: str, key: str) -> Any:
    """Check ``value`` against annotation ``tp``; return the converted value."""
    where = _loc(file, key)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, file, key)
            except ConfigError:
                continue
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {type(value).__name__} ({value!r})")
    if origin in (list, tuple):
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {type(value).__name__} ({value!r})")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_convert(v, a, file, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        out = [_convert(v, item, file, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected table, got {type(value).__name__}")
        _, vt = typing.get_args(tp) or (str, Any)
        return {k: _convert(v, vt, file, f"{key}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected table [{tp.__name__}], got {type(value).__name__}")
        return _build(value, tp, file, key)
    if tp is Any:
        return value
    if tp is float:
        # TOML writes 1 for 1.0; accept ints for floats, never bools.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected float, got {type(value).__name__} ({value!r})")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{where}: expected a finite float, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected int, got {type(value).__name__} ({value!r})")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected bool, got {type(value).__name__} ({value!r})")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected str, got {type(value).__name__} ({value!r})")
        return value
    if isinstance(tp, type) and issubclass(tp, Path):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected path string, got {type(value).__name__}")
        return Path(value)
    raise ConfigError(f"{where}: unsupported schema type {_type_name(tp)}")


def _build(table: dict[str, Any], cls: type[T], file: str, key_prefix: str = "") -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]

    def dotted(name: str) -> str:
        return f"{key_prefix}.{name}" if key_prefix else name

    def where(name: str) -> str:
        return _loc(file, dotted(name))

    ranges: dict[str, Range] = getattr(cls, "RANGES", {})
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(f"{where(unknown[0])}: unknown key (allowed: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, field in fields.items():
        if name not in table:
            has_default = field.default is not dataclasses.MISSING or field.default_factory is not dataclasses.MISSING
            if has_default:
                continue
            raise ConfigError(f"{where(name)}: missing, expected {_type_name(hints[name])}")
        kwargs[name] = _convert(table[name], hints[name], file, dotted(name))
        rng = ranges.get(name)
        if rng is not None:
            _check_range(kwargs[name], rng, file, dotted(name))
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            key = str(exc).split(":", 1)[0].strip()  # validate() messages start with the dotted key
            full = f"{key_prefix}.{key}" if key_prefix and not key.startswith(key_prefix) else key
            origin = "--set" if full in getattr(file, "overridden", ()) else file
            raise ConfigError(f"{origin}: {exc}") from None
    return obj


def from_dict(table: dict[str, Any], cls: type[T], source: str = "<dict>") -> T:
    """Build dataclass ``cls`` from a plain dict with the same validation."""
    return _build(table, cls, source)


def load_dataclass(path: str | Path, cls: type[T], overrides: dict[str, Any] | None = None) -> T:
    """Read TOML file ``path`` into dataclass ``cls``; ``overrides`` win over the file."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:  # tomllib decodes the bytes itself
        raise ConfigError(f"{path}: invalid TOML: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: unreadable: {exc.strerror}") from None
    source = _Source(str(path))
    if overrides:
        table = _merge(table, overrides)
        source.overridden = frozenset(_flat_keys(overrides))  # their errors name --set, not the file
    return _build(table, cls, source)


def _flat_keys(table: dict[str, Any], prefix: str = "") -> list[str]:
    out: list[str] = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        out.extend(_flat_keys(v, key + ".") if isinstance(v, dict) else [key])
    return out


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out
