"""TOML configuration loaded into frozen dataclasses, validated strictly.

Every service config is a dataclass tree. ``load_dataclass`` rejects missing
keys, unknown keys and wrong types with one line naming the file, the dotted
key and the expected type, e.g.::

    ConfigError: services/sim/config.toml: key 'loop.rate_hz': expected float, got str ('fast')

Defaults declared on the dataclass make a key optional.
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


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _loc(file: str, key: str) -> str:
    return f"{file}: key '{key}'"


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
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{file}: {exc}") from None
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
    source = str(path)
    if overrides:
        table = _merge(table, overrides)
        # an error may come from the command line, not the file: say which keys were overridden
        source = f"{path} with --set {', '.join(_flat_keys(overrides))}"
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
