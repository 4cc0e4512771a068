"""Scenario parameters from Python: nested dicts and dotted keys, as the TOML's [scenario] table."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np


def plain_value(value: Any) -> Any:
    """NumPy scalars and arrays as the Python values the TOML would hold."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain_value(item) for item in value]
    return value


def flatten_params(params: Mapping[str, Any] | None, keywords: Mapping[str, Any]) -> dict[str, Any]:
    """{"users": {"count": 40}} and {"users.count": 40} both as {"users.count": 40}.

    Dicts nest as TOML tables do; lists (of tables too) are values. A key given twice is an error.
    """
    flat: dict[str, Any] = {}

    def add(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                add(f"{prefix}.{key}" if prefix else str(key), item)
            return
        if prefix in flat:
            raise ValueError(f"make_env: scenario.{prefix} is given twice")
        flat[prefix] = plain_value(value)

    add("", dict(params or {}))
    add("", dict(keywords))
    return flat
