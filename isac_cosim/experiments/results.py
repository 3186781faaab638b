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

import csv
import json
import math
import os
import secrets
from pathlib import Path
from typing import Any, Iterable, Sequence

FIXED_COLUMNS = ("study", "policy", "seed", "status", "error", "run_dir", "point_id", "wall_s")
SKIPPED_METRICS = ("policy", "seed", "interrupted")
"""Keys of metrics.json that are not metrics (the row holds policy and seed already)."""
META_KEY = b"isac_cosim.sweep"


def json_safe(d: dict) -> dict:
    """NaN and ±inf as null (JSON has no NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _write_atomic(path: Path, write) -> None:  # noqa: ANN001
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, payload: Any) -> None:
    _write_atomic(path, lambda p: p.write_text(json.dumps(payload, indent=2, default=str)))


def point_file(out: Path, point_id: str) -> Path:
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
               axis_names: Sequence[str]) -> tuple[list[dict], list[str]]:
    """One row per (study, point) with a result; returns (rows, metric columns).

    ``metrics``: the sweep's named metrics, or None for every numeric metric found in the results (in the order
    first seen)."""
    if metrics is None:
        names: list[str] = []
        for p in points:
            for k, v in results.get(p.point_id, {}).get("metrics", {}).items():
                if k not in names and k not in SKIPPED_METRICS and _numeric(v):
                    names.append(k)
        metric_cols = names
    else:
        metric_cols = list(metrics)
    rows = []
    for p in points:
        r = results.get(p.point_id)
        if r is None:
            continue
        run_dir = Path(p.run_dir)
        try:
            run_dir = run_dir.resolve().relative_to(out.resolve())
        except ValueError:
            pass
        for study, axis_vals in p.memberships:
            row: dict[str, Any] = {"study": study}
            row.update({a: None for a in axis_names})
            row.update(dict(axis_vals))
            row.update(policy=p.policy, seed=p.seed, status=r["status"], error=r.get("error"), run_dir=str(run_dir),
                       point_id=p.point_id, wall_s=r.get("wall_s"))
            m = r.get("metrics") or {}
            for k in metric_cols:
                row[k] = m.get(k)
            rows.append(row)
    return rows, metric_cols


def _numeric(v: Any) -> bool:
    """A metric value that belongs in a numeric column (null is a missing number, e.g. a NaN CRB)."""
    return v is None or isinstance(v, (int, float))


def _column_kind(values: Iterable[Any]) -> str:
    """int, float or str: the parquet type of a column holding these values (None is missing)."""
    vals = [v for v in values if v is not None]
    if not all(isinstance(v, (int, float)) for v in vals):
        return "str"
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return "int"
    return "float"


def write_tables(out: Path, rows: list[dict], columns: list[str], meta: dict) -> None:
    """Write results.parquet and results.csv atomically (all rows, these columns in this order)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    kinds = {c: ("int" if c == "seed" else "float" if c == "wall_s" else "str" if c in FIXED_COLUMNS
                 else _column_kind(r.get(c) for r in rows)) for c in columns}
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string()}

    def cast(v: Any, kind: str) -> Any:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return None
        if kind == "float":
            return float(v)
        if kind == "int":
            return int(v)
        return v if isinstance(v, str) else json.dumps(v) if isinstance(v, (list, dict)) else str(v)

    schema = pa.schema([(c, types[kinds[c]]) for c in columns], metadata={META_KEY: json.dumps(meta).encode()})
    table = pa.Table.from_pylist([{c: cast(r.get(c), kinds[c]) for c in columns} for r in rows], schema=schema)
    _write_atomic(out / "results.parquet", lambda p: pq.write_table(table, p))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            for r in rows:
                w.writerow(["" if (v := cast(r.get(c), kinds[c])) is None else repr(v) if isinstance(v, float) else v
                            for c in columns])

    _write_atomic(out / "results.csv", write_csv)


def read_results(path: str | Path) -> tuple[list[dict], dict | None]:
    """(rows, sweep metadata or None) from a sweep folder, a results.parquet or a results.csv.

    The parquet file is preferred; the CSV is read with numbers converted back. The metadata comes from
    ``sweep.json`` beside the table, else from the parquet schema."""
    from isac_cosim.errors import UserError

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
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(table_path)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise UserError(f"{table_path}: not a readable parquet file ({exc})") from None
        if meta is None and table.schema.metadata and META_KEY in table.schema.metadata:
            meta = json.loads(table.schema.metadata[META_KEY])
        return table.to_pylist(), meta
    if table_path.suffix != ".csv":
        raise UserError(f"{table_path}: expected results.parquet or results.csv")
    with open(table_path, newline="") as f:
        rows = [{k: _from_text(k, v) for k, v in r.items()} for r in csv.DictReader(f)]
    return rows, meta


def _from_text(column: str, text: str | None) -> Any:
    if text is None or text == "":
        return None
    if column in ("study", "policy", "status", "error", "run_dir", "point_id"):
        return text
    try:
        v = float(text)
    except ValueError:
        return text
    return int(v) if column == "seed" else v
