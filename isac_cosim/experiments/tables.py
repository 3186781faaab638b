"""The runs table as a pandas DataFrame: one row per run (a sweep point in one of its studies, or an evaluation's
(policy, seed)) with its policy, seed, axis values and metrics, as :mod:`isac_cosim.experiments.results` reads and
writes it.

* :func:`column_kind`, :func:`typed_column`, :func:`typed`, :func:`arrow_schema`: the type of each column in
  ``results.parquet`` (int, float or text, inferred from its values unless given) and the column converted to it;
* :func:`runs_frame`, :func:`column`, :func:`numbers`: rows as a DataFrame, a column that may be absent, and a
  column as float64 with NaN for anything that is not a finite number (what the statistics use);
* :func:`one_per_key`, :func:`where_mask`: the selections of :mod:`isac_cosim.experiments.compare` and
  :mod:`isac_cosim.experiments.tradeoff`.

Kept apart from ``results.py`` so that a sweep point's process (which imports ``results.py`` to write its point
file) does not import pandas.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from pandas.api.types import infer_dtype, is_bool_dtype, is_numeric_dtype

ARROW_TYPES = {"int": pa.int64(), "float": pa.float64(), "str": pa.string()}
"""The parquet type of each column kind of :func:`column_kind`."""
NUMERIC_KINDS = {"integer": "int", "floating": "float", "mixed-integer-float": "float", "boolean": "float",
                 "empty": "float"}
"""pandas' inferred type of a column's values (nulls skipped) → its kind; any other (text, mixed) is "str"."""


def column_kind(values: pd.Series) -> str:
    """int, float or str: the kind of a column holding ``values`` (None or NaN missing): int when every value is an
    integer, float when every value is a number (or none is given), else str (e.g. an axis with numbers and names
    such as ``auto``)."""
    return NUMERIC_KINDS.get(infer_dtype(values, skipna=True), "str")


def typed_column(values: pd.Series, kind: str) -> pd.Series:
    """``values`` (an object column) as a column of ``kind``: nullable int64, float64 with ±inf as missing, or text
    (lists and mappings as JSON, other values as their ``str``); None and NaN are missing."""
    if kind == "int":
        return values.astype("Int64")
    if kind == "float":
        x = values.astype("float64")
        return x.where(np.isfinite(x))
    return values.map(_text).astype(object)


def _text(v: Any) -> str | None:
    if v is None or v is pd.NA or (isinstance(v, float) and not math.isfinite(v)):
        return None
    return v if isinstance(v, str) else json.dumps(v) if isinstance(v, (list, dict)) else str(v)


def typed(rows: pd.DataFrame | Iterable[Mapping], columns: Sequence[str],
          kinds: Mapping[str, str] | None = None) -> pd.DataFrame:
    """``rows`` restricted to ``columns`` in this order (a column they lack is missing), each column converted to
    its kind (given in ``kinds``, else :func:`column_kind`; :func:`typed_column`; idempotent). Rows given as dicts
    keep their Python values until then, so an integer column with a missing value stays integer."""
    frame = (rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows), dtype=object))
    frame = frame.reindex(columns=list(columns))
    kinds = kinds or {}

    def convert(values: pd.Series, kind: str | None) -> pd.Series:
        if values.dtype == "Int64" and kind in (None, "int"):
            return values
        if values.dtype == "float64" and kind in (None, "float"):
            return typed_column(values, "float")
        values = values.astype(object)
        return typed_column(values, kind or column_kind(values))

    return pd.DataFrame({c: convert(frame[c], kinds.get(c)) for c in columns}, index=frame.index)


def arrow_schema(table: pd.DataFrame) -> pa.Schema:
    """The parquet schema of a :func:`typed` table (int64, float64 or string per column)."""
    kinds = {"Int64": "int", "float64": "float"}
    return pa.schema([(c, ARROW_TYPES[kinds.get(str(table[c].dtype), "str")]) for c in table.columns])


def runs_frame(rows: pd.DataFrame | Iterable[Mapping]) -> pd.DataFrame:
    """Rows (as :func:`~isac_cosim.experiments.results.read_results` gives them, or any dicts with the same keys)
    as a DataFrame with inferred column types; a DataFrame as is."""
    return rows if isinstance(rows, pd.DataFrame) else pd.DataFrame.from_records(list(rows))


def column(frame: pd.DataFrame, name: str) -> pd.Series:
    """The column ``name`` of ``frame``; all missing (None) when it has none."""
    return frame[name] if name in frame else pd.Series(None, index=frame.index, dtype=object)


def numbers(values: pd.Series) -> pd.Series:
    """``values`` as float64, NaN where a value is not a finite number (missing, ±inf, text or a bool)."""
    if is_bool_dtype(values):
        return pd.Series(math.nan, index=values.index)
    if is_numeric_dtype(values):
        x = values.astype("float64")
        return x.where(np.isfinite(x))
    return values.map(lambda v: float(v) if _finite(v) else math.nan).astype("float64")


def _finite(v: Any) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
            and math.isfinite(v))


def where_mask(frame: pd.DataFrame, where: Mapping[str, Any]) -> pd.Series:
    """The rows of ``frame`` whose value in each column of ``where`` equals the given value (numbers: within a
    relative 10⁻⁹, as :func:`math.isclose`; text only equals text; None matches a missing value)."""
    mask = pd.Series(True, index=frame.index)
    for name, value in where.items():
        col = column(frame, name)
        if value is None:
            mask &= col.isna()
            continue
        same = col.eq(value).fillna(False).astype(bool)
        if _finite(value):
            x = numbers(col)
            same |= ((x - value).abs() <= 1e-9 * np.maximum(x.abs(), abs(value))).fillna(False)
        mask &= same
    return mask


def one_per_key(frame: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """One row per value of ``keys``: the last row holding it, at the place where the value first appears (what a
    dict {key: row} built from the rows in order holds). Missing key values form a key of their own."""
    if frame.empty:
        return frame
    first = frame.groupby(list(keys), sort=False, dropna=False).ngroup()
    last = ~frame.duplicated(list(keys), keep="last")
    return frame[last].iloc[np.argsort(first[last].to_numpy(), kind="stable")]


__all__ = ["ARROW_TYPES", "arrow_schema", "column", "column_kind", "numbers", "one_per_key", "runs_frame", "typed",
           "typed_column", "where_mask"]
