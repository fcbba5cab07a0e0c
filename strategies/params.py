"""Strategy parameters: frozen dataclasses with defaults, saved to and loaded from JSON.

A parameter file names the strategy it is for, so that parameters fitted from human logs later drive
the same classes:

    {"strategy": "adaptive-switch", "params": {"K": 150, "gamma": 0.5, ...}}

Unknown fields, a file for another strategy, values of the wrong type or out of the class's range, and a
file that cannot be read as JSON text are refused with a message that names the file (and the field).
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

P = TypeVar("P")


def check_fields(params: Any, owner: str, names: Iterable[str], ok: Callable[[Any], bool], rule: str) -> None:
    """A range check for a parameter class's `__post_init__`: for the first of `names` whose value is not
    `ok`, `ValueError("<owner>.<name> must be <rule>, got <value>")`."""
    for name in names:
        value = getattr(params, name)
        if not ok(value):
            raise ValueError(f"{owner}.{name} must be {rule}, got {value!r}")


def params_to_dict(params: Any) -> dict[str, Any]:
    return {f.name: _plain(getattr(params, f.name)) for f in dataclasses.fields(params)}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def params_from_dict(cls: type[P], data: dict[str, Any], source: str = "<params>") -> P:
    """Build `cls` from a mapping, checking names and types against the dataclass fields."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: params must be an object, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(
            f"{source}: unknown parameter(s) {unknown} for {cls.__name__}; expected some of {sorted(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, f"{source}: {name}")
    try:
        return cls(**kwargs)
    except ValueError as exc:  # a range check of the class (`__post_init__`): say which file
        raise ValueError(f"{source}: {exc}") from None


def _coerce(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ValueError(f"{where}: must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where) for v in value)
        if len(value) != len(args):
            raise ValueError(f"{where}: must have {len(args)} items, got {value!r}")
        return tuple(_coerce(a, v, where) for a, v in zip(args, value, strict=True))
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(hint):
            return None
        for arg in typing.get_args(hint):
            if arg is not type(None):
                return _coerce(arg, value, where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{where}: must be a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: must be a string, got {value!r}")
        return value
    return value


def save_params(strategy_name: str, params: Any, path: str | Path) -> None:
    Path(path).write_text(
        json.dumps({"strategy": strategy_name, "params": params_to_dict(params)}, indent=1) + "\n"
    )


def load_params(strategy_name: str, cls: type[P], path: str | Path) -> P:
    source = str(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{source}: no such parameter file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{source}: not UTF-8 text (a parameter file is JSON)") from None
    except OSError as exc:
        raise ValueError(f"{source}: cannot read the parameter file ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: line {exc.lineno}: invalid JSON: {exc.msg}") from None
    return params_from_document(strategy_name, cls, data, source)


def params_from_document(strategy_name: str, cls: type[P], data: Any, source: str = "<params>") -> P:
    """The parameters in a parsed parameter file (`{"strategy": NAME, "params": {...}}`), checked. A fit's
    report whose writer refused to put parameters in it says why under "params_refused"; that is the error."""
    if isinstance(data, dict) and "params" not in data and isinstance(data.get("params_refused"), str):
        raise ValueError(f"{source}: holds no parameters: {data['params_refused']}")
    if not isinstance(data, dict) or "params" not in data:
        raise ValueError(f'{source}: expected {{"strategy": ..., "params": {{...}}}}')
    if data.get("strategy") != strategy_name:
        raise ValueError(
            f"{source}: these parameters are for {data.get('strategy')!r}, not {strategy_name!r}"
        )
    return params_from_dict(cls, data["params"], source)
