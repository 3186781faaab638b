"""The results of a sweep: one JSON file per finished point, and the tables built from them.

Layout of a sweep's output folder::

    OUT/sweep.json              the validated sweep (studies, axes with labels, policies, seeds, metrics)
    OUT/points/<point_id>.json  one finished point: status (ok | failed), error, metrics, wall seconds
    OUT/runs/<study>/<cell>/<policy>-seed<k>/   the usual run directory of each point (config.yaml,
                                manifest.json, metrics.json, sumo.log; point.log / error.txt for failures)
    OUT/results.parquet, OUT/results.csv   one row per (study, point): study, every axis, policy, seed, status,
                                error, run_dir, point_id, wall_s, then the metrics
    OUT/wall_time.json          wall seconds of every call that ran points (a resumed sweep adds to it)

Every file is written to a temporary name and renamed (atomic on POSIX), so a sweep killed at any moment leaves
complete point files and complete tables; ``--resume`` reads the point files.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from isac_cosim.files import write_atomic
from isac_cosim.jsonio import json_safe  # noqa: F401 - point.py and executor.py import it from here

if TYPE_CHECKING:
    import pandas as pd

FIXED_COLUMNS = ("study", "policy", "seed", "status", "error", "run_dir", "point_id", "wall_s")
SKIPPED_METRICS = ("policy", "seed", "interrupted")
"""Keys of metrics.json that are not metrics (the row holds policy and seed already)."""
META_KEY = b"isac_cosim.sweep"
"""Key of the sweep's metadata (JSON) in the schema of results.parquet."""
TEXT_COLUMNS = ("study", "policy", "status", "error", "run_dir", "point_id")
FIXED_KINDS = {**{c: "str" for c in TEXT_COLUMNS}, "seed": "int", "wall_s": "float"}
"""Kind of each of :data:`FIXED_COLUMNS` in the tables, whatever it holds (a point id may be all digits); the kind
of an axis or a metric column is inferred from its values (:func:`~isac_cosim.experiments.tables.column_kind`)."""


def write_json_atomic(path: Path, payload: Any) -> None:
    """``payload`` as indented JSON at ``path``, written atomically (``files.write_atomic``: a reader or a kill never
    sees half a file)."""
    write_atomic(path, lambda p: p.write_text(json.dumps(payload, indent=2, default=str)))


def point_file(out: Path, point_id: str) -> Path:
    """Where the result of point ``point_id`` of the sweep (or evaluation) in ``out`` is recorded."""
    return out / "points" / f"{point_id}.json"


def load_point_results(out: Path) -> dict[str, dict]:
    """{point_id: result} of every readable point file (a damaged one is ignored: that point runs again)."""
    results = {}
    for p in sorted((out / "points").glob("*.json")):
        try:
            r = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(r, dict) and "point_id" in r and "status" in r:
            results[r["point_id"]] = r
    return results


def build_rows(points: Sequence, results: dict[str, dict], out: Path, metrics: Sequence[str] | None,
               axis_names: Sequence[str]) -> tuple[pd.DataFrame, list[str]]:
    """The runs table: one row per (study, point) with a result, in the points' order; returns (table, metric
    columns).

    Columns: study, every axis (null where the row's study has no such axis), policy, seed, status, error, run_dir
    (relative to ``out`` where it lies below it), point_id, wall_s, then the metrics, each with its type in
    ``results.parquet`` (:func:`~isac_cosim.experiments.tables.typed`). ``metrics``: the sweep's named metrics, or
    None for every numeric metric found in the results (in the order first seen; a null counts as a missing
    number)."""
    from isac_cosim.experiments.tables import typed

    if metrics is None:
        metric_cols = list(dict.fromkeys(k for p in points for k, v in _metrics(results.get(p.point_id)).items()
                                         if k not in SKIPPED_METRICS and _numeric(v)))
    else:
        metric_cols = list(metrics)
    root = out.resolve()
    records = [{"study": study, **dict(axis_vals), "policy": p.policy, "seed": p.seed, "status": r["status"],
                "error": r.get("error"), "run_dir": _relative(p.run_dir, root), "point_id": p.point_id,
                "wall_s": r.get("wall_s"), **{k: _metrics(r).get(k) for k in metric_cols}}
               for p in points if (r := results.get(p.point_id)) is not None for study, axis_vals in p.memberships]
    return typed(records, ["study", *axis_names, *FIXED_COLUMNS[1:], *metric_cols], FIXED_KINDS), metric_cols


def _metrics(result: dict | None) -> dict:
    return (result or {}).get("metrics") or {}


def _relative(run_dir: str, root: Path) -> str:
    """``run_dir`` relative to the resolved folder ``root`` where it lies below it, else as given."""
    try:
        return str(Path(run_dir).resolve().relative_to(root))
    except ValueError:
        return str(Path(run_dir))


def _numeric(v: Any) -> bool:
    """A metric value that belongs in a numeric column (null is a missing number, e.g. a NaN CRB)."""
    return v is None or isinstance(v, (int, float))


def write_tables(out: Path, rows: pd.DataFrame | Iterable[dict], columns: Sequence[str], meta: dict) -> None:
    """Write results.parquet (the sweep's metadata in its schema under :data:`META_KEY`) and results.csv atomically:
    every row of the runs table ``rows`` (:func:`build_rows`), these columns in this order, each of the type
    :func:`~isac_cosim.experiments.tables.typed` gives it (a column the rows lack is null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from isac_cosim.experiments.tables import arrow_schema, typed

    table = typed(rows, columns, FIXED_KINDS)
    arrow = pa.Table.from_pandas(table, schema=arrow_schema(table), preserve_index=False)
    arrow = arrow.replace_schema_metadata({META_KEY: json.dumps(meta).encode()})
    write_atomic(out / "results.parquet", lambda p: pq.write_table(arrow, p))
    write_atomic(out / "results.csv", lambda p: table.to_csv(p, index=False, lineterminator="\r\n"))


def read_results(path: str | Path) -> tuple[list[dict], dict | None]:
    """(rows, sweep metadata or None) from a sweep folder, a results.parquet or a results.csv.

    The parquet file is preferred. The CSV is read by Arrow with the fixed columns of their kind
    (:data:`FIXED_KINDS`); every other column is inferred, so an axis or a metric comes back with the type the
    parquet file gives it (integer, number, or text when it mixes numbers and names). Missing values are None. The
    metadata comes from ``sweep.json`` beside the table, else from the parquet schema."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    from isac_cosim.errors import UserError
    from isac_cosim.experiments.tables import ARROW_TYPES

    p = Path(path)
    folder = p if p.is_dir() else p.parent
    table_path = None
    if p.is_dir():
        for name in ("results.parquet", "results.csv"):
            if (p / name).is_file():
                table_path = p / name
                break
    elif p.is_file():
        table_path = p
    if table_path is None:
        raise UserError(f"{p}: no results.parquet or results.csv here")
    meta = None
    if (folder / "sweep.json").is_file():
        try:
            meta = json.loads((folder / "sweep.json").read_text())
        except ValueError:
            meta = None
    if table_path.suffix == ".parquet":
        try:
            table = pq.read_table(table_path)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise UserError(f"{table_path}: not a readable parquet file ({exc})") from None
        if meta is None and table.schema.metadata and META_KEY in table.schema.metadata:
            meta = json.loads(table.schema.metadata[META_KEY])
        return table.to_pylist(), meta
    if table_path.suffix != ".csv":
        raise UserError(f"{table_path}: expected results.parquet or results.csv")
    types = {c: ARROW_TYPES[kind] for c, kind in FIXED_KINDS.items()}
    try:
        table = pa_csv.read_csv(table_path, parse_options=pa_csv.ParseOptions(newlines_in_values=True),
                                convert_options=pa_csv.ConvertOptions(column_types=types, null_values=[""],
                                                                      strings_can_be_null=True))
    except pa.ArrowInvalid as exc:
        raise UserError(f"{table_path}: not a readable CSV results table ({exc})") from None
    return table.to_pylist(), meta
