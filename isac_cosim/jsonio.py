"""Strict JSON for everything the project writes (bottom layer: imports nothing from ``isac_cosim``).

JSON has no NaN or infinity; a metric that is not defined (no selections, no deliveries) is NaN in memory and
``null`` in every file: ``metrics.json``, a sweep's point files, the log's JSON channels and metadata, the
training curves' MCAP log.

* :func:`finite`: a value with every non-finite float replaced by None, at any depth (mappings become dicts,
  lists and tuples lists);
* :func:`json_safe`: :func:`finite` of one mapping (a run's metrics);
* :func:`json_text`: strict JSON text, non-finite floats as ``null``, objects JSON does not know as their ``str``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import overload


@overload
def finite(value: float) -> float | None: ...
@overload
def finite(value: Mapping) -> dict: ...
@overload
def finite(value: list | tuple) -> list: ...
@overload
def finite(value: object) -> object: ...


def finite(value: object) -> object:
    """``value`` with NaN and ±inf floats (NumPy's float64 included) as None, inside mappings, lists and tuples."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def json_safe(data: Mapping) -> dict:
    """``data`` ready for ``json.dumps`` without NaN: every non-finite float, at any depth, as None."""
    return {k: finite(v) for k, v in data.items()}


def json_text(value: object) -> str:
    """Strict JSON (non-finite floats become null); anything else JSON does not know becomes its ``str``."""
    try:
        return json.dumps(value, allow_nan=False, default=str)
    except ValueError:
        return json.dumps(finite(value), allow_nan=False, default=str)


__all__ = ["finite", "json_safe", "json_text"]
