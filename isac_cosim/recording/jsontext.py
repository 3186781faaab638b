"""Strict JSON text for the log's JSON channels and MCAP metadata (whose values are strings).

* :func:`json_text` (:mod:`isac_cosim.jsonio`'s): strict JSON; non-finite floats become ``null`` (as in
  ``metrics.json``), unknown objects their ``str``;
* :func:`json_values`: one metadata entry per top-level key, the value as JSON (manifest, metrics);
* :func:`flatten` / :func:`unflatten`: nested mappings ↔ dotted keys with JSON values (the config metadata).
"""

from __future__ import annotations

import json
from collections.abc import Mapping

from isac_cosim.jsonio import json_text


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
