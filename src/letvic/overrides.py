"""``--set key=value`` overrides of nested frozen dataclass configs, parsed by the field's type.

``apply_overrides(cfg, ["encoder.num_layers=2", "encoder.cec=predicted", "vehicle_pillars.pillar_size=0.4,0.4"])``
returns a new config; a wrong key names the valid keys at that level, a wrong value names the
expected type (or the enum's choices); a float that is NaN or infinite is refused. Supported field types: int, float, bool, str, enums and
tuples of those.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import typing
from collections.abc import Iterable
from typing import Any

from letvic.errors import ConfigError

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _parse(text: str, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        parts = [p.strip() for p in text.strip("()[] ").split(",") if p.strip()]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_parse(p, args[0], key) for p in parts)
        if len(parts) != len(args):
            raise ConfigError(f"--set {key}: expected {len(args)} comma-separated values, got {text!r}")
        return tuple(_parse(p, a, key) for p, a in zip(parts, args))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if text.lower() == "none" and len(args) < len(typing.get_args(tp)):
            return None
        return _parse(text, args[0], key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if text in (member.value, member.name, member.name.lower()):
                return member
        raise ConfigError(f"--set {key}: {text!r} is not one of {[m.value for m in tp]}")
    if tp is bool:
        if text.lower() in _TRUE:
            return True
        if text.lower() in _FALSE:
            return False
        raise ConfigError(f"--set {key}: expected a boolean (true/false), got {text!r}")
    if tp in (int, float, str):
        try:
            value = tp(text)
        except ValueError:
            raise ConfigError(f"--set {key}: expected {tp.__name__}, got {text!r}") from None
        if tp is float and not math.isfinite(value):
            raise ConfigError(f"--set {key}: expected a finite number, got {text!r}")
        return value
    raise ConfigError(f"--set {key}: fields of type {tp} cannot be set from the command line")


def _set(cfg: Any, path: list[str], text: str, full_key: str) -> Any:
    hints = typing.get_type_hints(type(cfg))
    names = [f.name for f in dataclasses.fields(cfg)]
    name = path[0]
    if name not in names:
        raise ConfigError(f"--set {full_key}: unknown key {name!r}; expected one of {names}")
    current = getattr(cfg, name)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"--set {full_key}: {name!r} is a value, not a section")
        return dataclasses.replace(cfg, **{name: _set(current, path[1:], text, full_key)})
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"--set {full_key}: {name!r} is a section; set one of its keys ({name}.<key>)")
    return dataclasses.replace(cfg, **{name: _parse(text, hints[name], full_key)})


def apply_overrides(cfg: Any, overrides: Iterable[str]) -> Any:
    """A copy of the dataclass ``cfg`` with each ``dotted.key=value`` applied in order."""
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {item!r}")
        cfg = _set(cfg, key.strip().split("."), value.strip(), key.strip())
    return cfg


def to_dict(cfg: Any) -> Any:
    """JSON-ready nested dict of a dataclass config (enums as their values, tuples as lists)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, enum.Enum):
        return cfg.value
    if isinstance(cfg, (tuple, list)):
        return [to_dict(v) for v in cfg]
    return cfg


def _scalar_fits(value: Any, tp: Any) -> bool:
    """Whether a JSON scalar ``value`` may stand for a field of type ``tp`` (an int for a float field too;
    floats finite). Types other than bool / int / float / str / None and their unions are not checked here."""
    if typing.get_origin(tp) in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return any(_scalar_fits(value, a) for a in typing.get_args(tp))
    if tp is type(None):
        return value is None
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if tp is str:
        return isinstance(value, str)
    return True


def from_dict(cls: type, data: dict) -> Any:
    """Inverse of :func:`to_dict` for a dataclass type ``cls``.

    Raises:
        ConfigError: ``data`` is not a JSON object, has unknown keys, or a scalar of the wrong type
            (``None`` for an int, a string for a float, a NaN) - naming the class and the key.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{cls.__name__}: unknown keys {unknown}; expected some of {sorted(names)}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise ConfigError(f"{cls.__name__}.{name}: expected a JSON object ({tp.__name__}), got {value!r}")
            kwargs[name] = from_dict(tp, value)
        elif isinstance(value, list):
            kwargs[name] = _parse(",".join(str(v) for v in value), tp, name) if value else ()
        elif isinstance(tp, type) and issubclass(tp, enum.Enum):
            kwargs[name] = tp(value)
        else:
            if not isinstance(value, (dict, list)) and not _scalar_fits(value, tp):
                raise ConfigError(f"{cls.__name__}.{name}: expected {getattr(tp, '__name__', tp)}, got {value!r}")
            kwargs[name] = value
    return cls(**kwargs)
