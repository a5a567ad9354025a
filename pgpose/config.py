"""Self-documenting dataclass configs and string overrides.

Every registered component takes one config dataclass. Each field has a default and a help
string (``cfg_field(default, "help")``); :func:`describe` lists them for the CLI, and
:func:`from_dict` builds configs from JSON or ``key=value`` strings (:func:`parse_override`,
:func:`set_dotted`) with type coercion and clear errors for unknown fields.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import types
import typing
from typing import Any, TypeVar

from pgpose.errors import ConfigError

T = TypeVar("T")


def cfg_field(default: Any, help: str, **kwargs: Any) -> Any:
    """A dataclass field with a default and a one-line help string.

    Mutable defaults (lists, dicts, nested config dataclasses) get a default factory that
    copies them, so instances never share state.
    """
    meta = {"help": help}
    if isinstance(default, (list, dict, set)) or (dataclasses.is_dataclass(default) and not isinstance(default, type)):
        return dataclasses.field(default_factory=lambda d=default: copy.deepcopy(d), metadata=meta, **kwargs)
    return dataclasses.field(default=default, metadata=meta, **kwargs)


def _field_types(cls: type) -> dict[str, Any]:
    """The fields' resolved types; a field whose annotation cannot be resolved (a name imported
    under ``TYPE_CHECKING`` in a module with postponed annotations) keeps its string, which
    :func:`_coerce` reports, while the other fields still resolve."""
    try:
        return {f.name: t for f, t in zip(dataclasses.fields(cls), _hints(cls))}
    except Exception:
        pass
    import sys

    module = vars(sys.modules.get(cls.__module__)) if cls.__module__ in sys.modules else {}
    out = {}
    for f in dataclasses.fields(cls):
        t = f.type
        if isinstance(t, str):
            try:
                t = eval(t, dict(module), dict(vars(typing)))  # noqa: S307 - the class's own annotation
            except Exception:
                pass
        out[f.name] = t
    return out


def _hints(cls: type) -> list[Any]:
    hints = typing.get_type_hints(cls)
    return [hints.get(f.name, f.type) for f in dataclasses.fields(cls)]


def _coerce(value: Any, typ: Any, where: str) -> Any:
    """Convert ``value`` (often a string from the command line) to ``typ``."""
    if isinstance(typ, str):
        raise ConfigError(f"{where}: the config's type annotation {typ!r} cannot be resolved, so the value cannot be "
                          "converted (import the type at module level, not under TYPE_CHECKING)")
    origin = typing.get_origin(typ)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(typ) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        errors = []
        for a in args:
            try:
                return _coerce(value, a, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(f"{where}: cannot read {value!r} as {typ}")
    if typ is Any:
        return value
    if dataclasses.is_dataclass(typ):
        if isinstance(value, typ):
            return value
        if isinstance(value, dict):
            return from_dict(typ, value, where=where)
        raise ConfigError(f"{where}: expected a mapping for {typ.__name__}, got {value!r}")
    if typ is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, (int, float)) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if typ in (int, float):
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected {typ.__name__}, got {value!r}")
        try:
            if typ is int:
                f = float(value)
                if not f.is_integer():  # 1000.9 is not an iteration count; 1e3 and 1000.0 are
                    raise ValueError
                return int(f)
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected {typ.__name__}, got {value!r}") from None
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            try:
                value = json.loads(value) if value.strip().startswith("[") else value.split(",")
            except json.JSONDecodeError:
                raise ConfigError(f"{where}: expected a list like [1,2] or 1,2, got {value!r}") from None
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(typ)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, where) for v, a in zip(value, args))
        inner = args[0] if args else Any
        out = [_coerce(v, inner, where) for v in value]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if isinstance(value, str):
            try:
                value = json.loads(value)
            except json.JSONDecodeError:
                raise ConfigError(f"{where}: expected a JSON object, got {value!r}") from None
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if origin is typing.Literal:
        allowed = typing.get_args(typ)
        if value not in allowed:
            raise ConfigError(f"{where}: expected one of {list(allowed)}, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: dict[str, Any] | None, *, where: str | None = None) -> T:
    """Build config ``cls`` from a (possibly partial) mapping, filling in defaults.

    Raises:
        ConfigError: a key is not a field of ``cls`` (the known fields are listed), or a value
            cannot be converted to the field's type.
    """
    where = where or cls.__name__
    data = dict(data or {})
    ftypes = _field_types(cls)
    unknown = sorted(set(data) - set(ftypes))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; known fields: {sorted(ftypes)}")
    defaults = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {k: _coerce(_over_default(v, defaults[k]), ftypes[k], f"{where}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def _over_default(value: Any, field: dataclasses.Field) -> Any:
    """A partial mapping for a nested config field, laid over that field's own default.

    A nested field's default may differ from its class's defaults (planar GS's ``planes`` is
    :data:`~pgpose.representations.pgs.FACE_PLANE_DETECTION`, not ``PlaneDetectionConfig()``),
    so ``planes.seed=1`` must keep every other field of that default, not reset them to the
    class's.
    """
    if not isinstance(value, dict):
        return value
    if field.default is not dataclasses.MISSING:
        default = field.default
    elif field.default_factory is not dataclasses.MISSING:
        default = field.default_factory()
    else:
        return value
    if not dataclasses.is_dataclass(default) or isinstance(default, type):
        return value
    return _merge(to_dict(default), value)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_dict(cfg: Any) -> dict[str, Any]:
    """JSON-friendly dict of a config dataclass (tuples become lists)."""
    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {str(k): conv(x) for k, x in v.items()}
        return v
    return conv(cfg)


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c = value`` inside nested dicts, creating levels as needed."""
    parts = key.split(".")
    cur = data
    for p in parts[:-1]:
        nxt = cur.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            cur[p] = nxt
        cur = nxt
    cur[parts[-1]] = value


def parse_override(text: str) -> tuple[str, str]:
    """Split ``"key.path=value"`` into its key and (string) value.

    Raises:
        ConfigError: the text has no ``=`` or an empty key.
    """
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, e.g. representation.coplanarity_weight=0")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"override {text!r}: empty key")
    return key, value.strip()


def describe(cls: type) -> list[tuple[str, str, Any, str]]:
    """``(name, type, default, help)`` for every field of config ``cls``."""
    out = []
    ftypes = _field_types(cls)
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        t = ftypes[f.name]
        tname = getattr(t, "__name__", None) or str(t).replace("typing.", "")
        out.append((f.name, tname, default, f.metadata.get("help", "")))
    return out
