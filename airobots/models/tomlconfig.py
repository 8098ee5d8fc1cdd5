"""TOML files <-> frozen dataclasses, shared by the vehicle and scene files.

A file is merged key by key over the shipped default (tables merge, arrays
of tables replace the default's list) and then built into typed frozen
dataclasses. Every field declares its unit and constraints with `spec`;
unknown keys, wrong types or shapes and out-of-range values are a
`ConfigError` that names the dotted key and the file.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from airobots.codecs.packets import INT32_MAX
from airobots.errors import ConfigError


def toml_loads(text: str) -> dict[str, Any]:
    """`tomllib.loads` with the garbage collector paused: a deeply nested file is refused by
    the RecursionError tomllib meets, and a collection at that depth runs finalizers (an
    earlier reader's buffers) that fail there too and print a stray "Exception ignored"
    line beside the one error line."""
    paused = gc.isenabled()
    gc.disable()
    try:
        return tomllib.loads(text)
    finally:
        if paused:
            gc.enable()


T = TypeVar("T")

# POSE, WAYPOINTS and the others carry positions as int32 at 1e-6 m: a position past
# this cannot cross the wire, so a file that puts something there cannot fly
WIRE_POSITION_MAX_M = INT32_MAX * 1e-6
# a TOML value nested deeper than this is no configuration (and would overflow the stack)
MAX_DEPTH = 32


class Invalid(ConfigError):
    """Raised by a dataclass's `__post_init__`: `key` (relative) and what is wrong;
    `others`, the keys it is checked against.

    The loader re-raises it with the full dotted key, its value and the file's name,
    blaming the first of `key`, `others` that the file gives (the one the user wrote).
    """

    def __init__(self, key: str, message: str, others: tuple[str, ...] = ()) -> None:
        super().__init__(f"'{key}' {message}")
        self.key = key
        self.message = message
        self.others = others


def given_keys(data: Mapping[str, Any], where: str = "") -> frozenset[str]:
    """The dotted keys a parsed file (or overrides) sets: `{"body": {"mass_kg": 2}}` ->
    {"body", "body.mass_kg"}; an array of tables is its key."""
    out: set[str] = set()
    for key, value in data.items():
        dotted = _join(where, key)
        out.add(dotted)
        if isinstance(value, Mapping):
            out |= given_keys(value, dotted)
    return frozenset(out)


def spec(
    doc: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    n: int | None = None,
    choices: tuple[Any, ...] | None = None,
    wire: bool = False,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its unit/doc and constraints.

    `gt`/`ge`/`le` bound numbers (every element of a vector); `n` fixes a
    vector's length; `choices` lists the allowed values; `wire` (a position in m)
    keeps it within the wire's int32 range at 1e-6 m (`WIRE_POSITION_MAX_M`).
    """
    meta = {"doc": doc, "gt": gt, "ge": ge, "le": le, "n": n, "choices": choices, "wire": wire}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    if isinstance(default, list | dict):
        raise TypeError("mutable default")
    return dataclasses.field(default=default, metadata=meta)


def read_toml(path: Path, missing: str = "no such file") -> dict[str, Any]:
    """Parse a TOML file; unreadable or malformed files are a ConfigError.

    `missing` starts the message when the file does not exist (`"{missing}: {path}"`).
    """
    try:
        with path.open("rb") as fh:
            data = toml_loads(fh.read().decode("utf-8"))
    except FileNotFoundError as err:
        raise ConfigError(f"{missing}: {path}") from err
    except OSError as err:
        raise ConfigError(f"cannot read {path}: {err}") from err
    except UnicodeDecodeError as err:
        # tomllib decodes the bytes itself; random or binary data fails there, before parsing
        raise ConfigError(
            f"{path} is not valid TOML: not UTF-8 text (byte {err.start}: {err.reason})"
        ) from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path} is not valid TOML: {err}") from err
    except RecursionError as err:  # tomllib parses nested arrays and tables recursively
        raise ConfigError(f"{path} is not a configuration: values nested too deep") from err
    check_depth(data, str(path))
    return data


def check_depth(data: Any, source: str, limit: int = MAX_DEPTH) -> None:
    """ConfigError when arrays or tables nest deeper than `limit` (no recursion used)."""
    stack: list[tuple[Any, int]] = [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            raise ConfigError(f"{source} is not a configuration: values nested over {limit} deep")
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node)


def deep_merge(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """`top` over `base`: tables merge recursively, anything else replaces."""
    out: dict[str, Any] = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def undot(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Turn `{"body.mass_kg": 2.0}` into `{"body": {"mass_kg": 2.0}}` (nested keys stay)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r} crosses a non-table value")
        leaf = parts[-1]
        if isinstance(value, Mapping):
            value = undot(value)
        if isinstance(node.get(leaf), dict) and isinstance(value, dict):
            node[leaf] = deep_merge(node[leaf], value)
        else:
            node[leaf] = value
    return out


def layer(
    data: dict[str, Any],
    source: str,
    path: Path | str | None,
    overrides: Mapping[str, Any] | None,
) -> tuple[dict[str, Any], str]:
    """`data` (read from `source`), then the file `path` over it, then `overrides` (dotted
    keys or nested tables); returns the merged table and the name to blame in errors."""
    file = Path(path) if path is not None else None
    if file is not None:
        data = deep_merge(data, read_toml(file))
        source = str(file)
    if overrides:
        data = deep_merge(data, undot(overrides))
        source = "overrides" if file is None else f"{file} + overrides"
    return data, source


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return f"an array of length {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _check_number(x: float, meta: Mapping[str, Any], key: str, source: str) -> None:
    if not math.isfinite(x):
        raise ConfigError(f"'{key}' in {source} must be finite, got {x!r}")
    if meta.get("gt") is not None and not x > meta["gt"]:
        raise ConfigError(f"'{key}' in {source} must be > {meta['gt']}, got {x!r}")
    if meta.get("ge") is not None and not x >= meta["ge"]:
        raise ConfigError(f"'{key}' in {source} must be >= {meta['ge']}, got {x!r}")
    if meta.get("le") is not None and not x <= meta["le"]:
        raise ConfigError(f"'{key}' in {source} must be <= {meta['le']}, got {x!r}")
    if meta.get("wire") and abs(x) > WIRE_POSITION_MAX_M:
        raise ConfigError(
            f"'{key}' in {source} must be within +-{WIRE_POSITION_MAX_M:.6f} m "
            f"(int32 at 1e-6 m on the wire), got {x!r}"
        )


def _scalar(tp: Any, value: Any, meta: Mapping[str, Any], key: str, source: str) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"'{key}' in {source} must be a number, got {_type_name(value)}")
        out: Any = float(value)
        _check_number(out, meta, key, source)
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' in {source} must be an integer, got {_type_name(value)}")
        out = value
        _check_number(float(out), meta, key, source)
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' in {source} must be true or false, got {_type_name(value)}")
        out = value
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' in {source} must be a string, got {_type_name(value)}")
        out = value
    else:  # pragma: no cover - a schema bug, not a user error
        raise TypeError(f"unsupported field type {tp!r} for {key}")
    if meta.get("choices") is not None and out not in meta["choices"]:
        allowed = ", ".join(repr(c) for c in meta["choices"])
        raise ConfigError(f"'{key}' in {source} must be one of {allowed}, got {out!r}")
    return out


def _value(
    tp: Any,
    value: Any,
    meta: Mapping[str, Any],
    key: str,
    source: str,
    given: frozenset[str] = frozenset(),
) -> Any:
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"'{key}' in {source} must be a table, got {_type_name(value)}")
        return build(tp, value, source, key, given)
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        elem = args[0]
        n = meta.get("n") if args[-1] is Ellipsis else len(args)
        if not isinstance(value, list):
            raise ConfigError(f"'{key}' in {source} must be an array, got {_type_name(value)}")
        if n is not None and len(value) != n:
            raise ConfigError(f"'{key}' in {source} must have {n} elements, got {len(value)}")
        if dataclasses.is_dataclass(elem):
            return tuple(
                _value(elem, item, meta, f"{key}[{i}]", source, given)
                for i, item in enumerate(value)
            )
        return tuple(
            _scalar(elem, item, meta, f"{key}[{i}]", source) for i, item in enumerate(value)
        )
    if origin in (types.UnionType, typing.Union):  # pragma: no cover - not used by schemas
        raise TypeError(f"unions are not supported ({key})")
    return _scalar(tp, value, meta, key, source)


def build(
    cls: type[T],
    data: Mapping[str, Any],
    source: str,
    where: str = "",
    given: frozenset[str] = frozenset(),
) -> T:
    """Build dataclass `cls` from a TOML table; `where` is the dotted path so far;
    `given` the dotted keys the user's file sets (`given_keys`), to blame in a check
    between keys.

    Missing keys take the field's default, or are an error if it has none.
    """
    if not dataclasses.is_dataclass(cls):  # pragma: no cover - schema bug
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            kind = "table" if isinstance(data[key], Mapping) else "key"
            raise ConfigError(f"unknown {kind} '{_join(where, key)}' in {source}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = _join(where, name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"missing key '{key}' in {source}")
            continue
        kwargs[name] = _value(hints[name], data[name], f.metadata, key, source, given)
    try:
        return cls(**kwargs)
    except Invalid as err:
        raise ConfigError(_invalid_text(err, data, source, where, given)) from err


def _invalid_text(
    err: Invalid, data: Mapping[str, Any], source: str, where: str, given: frozenset[str]
) -> str:
    """A check between keys, blamed on the key the file gives, with the values involved."""
    keys = (err.key, *err.others)
    blamed = next((k for k in keys if _join(where, k) in given), err.key)

    def value(k: str) -> str:
        return repr(data[k]) if k in data else "its default"

    if blamed == err.key:
        text = f"'{_join(where, err.key)}' in {source} {err.message}, got {value(err.key)}"
    else:
        text = (
            f"'{_join(where, blamed)}' in {source} is out of range, got {value(blamed)}: "
            f"{err.key} {err.message}"
        )
    rest = [f"{k} = {value(k)}" for k in keys if k != blamed]
    return text + (f" ({', '.join(rest)})" if rest else "")


# --- writing ---------------------------------------------------------------


def _toml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_scalar(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _is_table(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, tuple) and len(value) > 0 and all(_is_table(v) for v in value)


def _emit(obj: Any, where: str, lines: list[str], array: bool = False) -> None:
    fields = [f for f in dataclasses.fields(obj) if f.init]
    if where:
        lines.append("")
        lines.append(f"[[{where}]]" if array else f"[{where}]")
    nested: list[tuple[str, Any]] = []
    for f in fields:
        value = getattr(obj, f.name)
        if _is_table(value) or _is_table_array(value):
            nested.append((f.name, value))
            continue
        doc = f.metadata.get("doc", "")
        text = f"{f.name} = {_toml_scalar(value)}"
        lines.append(f"{text}  # {doc}" if doc else text)
    for name, value in nested:
        if _is_table(value):
            _emit(value, _join(where, name), lines)
        else:
            for item in value:
                _emit(item, _join(where, name), lines, array=True)


def to_toml(obj: Any, header: str = "") -> str:
    """The TOML text of a dataclass tree (fields in declaration order, docs as comments)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _emit(obj, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"
