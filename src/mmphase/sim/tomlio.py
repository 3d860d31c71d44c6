"""A small TOML writer for scenario files (Python reads TOML with :mod:`tomllib` only),
and the bounded read of a scenario file's text (:func:`read_scenario_text`).

Supports what scenarios use: strings, booleans, integers, floats (written with
``repr`` so they read back bit-exactly), lists of those (nested lists too), tables and
arrays of tables.

Examples
--------
>>> import tomllib
>>> doc = {"name": "x", "radar": {"loops": 4, "tx_order": [0, 2]}, "a": [{"b": 1.5}]}
>>> tomllib.loads(dumps(doc)) == doc
True
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from typing import Any

from mmphase.errors import ConfigError
from mmphase.files.reading import MAX_CONFIG_BYTES, read_bounded_text


def read_scenario_text(path: str | os.PathLike[str]) -> str:
    """The UTF-8 text of a scenario file: a regular file of at most
    :data:`~mmphase.files.reading.MAX_CONFIG_BYTES`; ConfigError naming it otherwise."""
    return read_bounded_text(path, "scenario file", MAX_CONFIG_BYTES, ConfigError)


def _key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key):
        return key
    return json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, list | tuple)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def _emit(table: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    scalars = [
        (k, v)
        for k, v in table.items()
        if v is not None and not isinstance(v, Mapping) and not _is_table_array(v)
    ]
    for k, v in scalars:
        out.append(f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, Mapping):
            out.append("")
            out.append(f"[{name}]")
            _emit(v, name, out)
        elif _is_table_array(v):
            for item in v:
                out.append("")
                out.append(f"[[{name}]]")
                _emit(item, name, out)


def dumps(document: Mapping[str, Any], header: str | None = None) -> str:
    """TOML text of ``document`` (keys whose value is None are left out)."""
    out: list[str] = []
    if header:
        out += [f"# {line}" if line else "#" for line in header.splitlines()]
        out.append("")
    _emit(document, "", out)
    return "\n".join(out).strip("\n") + "\n"
