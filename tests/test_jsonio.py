"""``isac_cosim/jsonio.py``: every file the project writes is strict JSON, an undefined metric null at any depth."""

from __future__ import annotations

import json
import math

import numpy as np

from isac_cosim.jsonio import json_safe, json_text


def test_non_finite_values_become_null_at_any_depth_and_the_rest_is_unchanged():
    data = {"ttc": math.nan, "crb": np.float64(np.inf), "n": 3, "ok": True, "name": "voi",
            "per_rsu": [1.5, -math.inf, {"x": math.nan}], "pair": (0.25, math.nan)}
    text = json_text(data)
    assert json.loads(text) == {"ttc": None, "crb": None, "n": 3, "ok": True, "name": "voi",
                                "per_rsu": [1.5, None, {"x": None}], "pair": [0.25, None]}
    assert json.dumps(json_safe(data), allow_nan=False) == text
    assert json_text({"a": 1.0, "p": np.int64(2)}) == '{"a": 1.0, "p": "2"}', "an unknown type becomes its str"
