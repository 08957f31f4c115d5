"""Configuration arguments shared by the Python front end: a TOML path and overrides."""

from __future__ import annotations

import json
import os
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

Overrides = Union[None, Mapping[str, Any], Sequence[str]]

DRIVERS = ("structured", "mpc", "joint")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"override value {v!r} is not a bool, number, string or list")


def override_list(overrides: Overrides) -> list[str]:
    """`key=value` strings (TOML values) from a mapping or a sequence of such strings."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={_toml_value(v)}" for k, v in overrides.items()]
    if isinstance(overrides, str):
        raise ValueError("overrides must be a mapping or a list of 'key=value' strings, not a str")
    out = []
    for o in overrides:
        if not isinstance(o, str) or "=" not in o:
            raise ValueError(f"override {o!r} must look like 'key.path=value'")
        out.append(o)
    return out


def config_path(config: Optional[Union[str, os.PathLike]]) -> Optional[str]:
    """The TOML path, checked to exist."""
    if config is None:
        return None
    p = os.fspath(config)
    if not os.path.isfile(p):
        raise ValueError(f"config file {p!r} does not exist")
    return p


def with_driver(overrides: Iterable[str], driver: Optional[str]) -> list[str]:
    """Appends `env.driver=...` for a driver name."""
    out = list(overrides)
    if driver is not None:
        if driver not in DRIVERS:
            raise ValueError(f"driver must be one of {DRIVERS}, got {driver!r}")
        out.append(f'env.driver="{driver}"')
    return out
