"""Strict JSON text for the log's JSON channels and MCAP metadata (whose values are strings).

* :func:`json_text`: strict JSON; non-finite floats become ``null`` (as in ``metrics.json``), unknown objects
  their ``str``;
* :func:`json_values`: one metadata entry per top-level key, the value as JSON (manifest, metrics);
* :func:`flatten` / :func:`unflatten`: nested mappings ↔ dotted keys with JSON values (the config metadata).
"""

from __future__ import annotations

import json
import math
from typing import Mapping


def json_text(value: object) -> str:
    """Strict JSON (non-finite floats become null, as in metrics.json); anything else unknown becomes a string."""
    try:
        return json.dumps(value, allow_nan=False, default=str)
    except ValueError:
        return json.dumps(_finite(value), allow_nan=False, default=str)


def _finite(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_values(data: Mapping[str, object]) -> dict[str, str]:
    """One metadata entry per top-level key, the value as JSON (manifest, metrics)."""
    return {str(k): json_text(v) for k, v in data.items()}


def flatten(prefix: str, value: object, out: dict[str, str]) -> dict[str, str]:
    """Flatten nested mappings to dotted keys with JSON values (the config; its keys hold no dots)."""
    if isinstance(value, Mapping) and value:
        for k, v in value.items():
            flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = json_text(value)
    return out


def unflatten(data: Mapping[str, str]) -> dict:
    """Inverse of :func:`flatten` (values parsed as JSON)."""
    out: dict = {}
    for key, text in data.items():
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                nxt = node[p] = {}
            node = nxt
        try:
            node[parts[-1]] = json.loads(text)
        except ValueError:
            node[parts[-1]] = text
    return out
