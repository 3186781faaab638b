"""Sweep files: a grid of runs declared in YAML, validated before anything runs, expanded into points.

A sweep file names a base scenario and configuration, the axes, the policies, the seeds and the metrics::

    name: fig3                         # optional (default: the file's stem)
    title: "Fig. 3: antennas and transmit power"
    scenario: ../urban_4lane.sumocfg   # required; paths are relative to the sweep file
    config: ../paper.yaml              # optional YAML configuration
    route_files: [../demand_high.rou.xml]   # optional: replace the .sumocfg's demand
    set: {time.duration_s: 60}         # optional dotted-key overrides for every point
    seeds: 5                           # 0 … 4; or a list [0, 3, 7]; or {first: 10, count: 5}
    policies: [none, nearest, voi, {name: "ckpt:../../runs/train/policy.pt", optional: true}]
    metrics: [ttc_mean_s, cr_ratio]    # optional: columns of results.* (default: every numeric metric)
    plot: [ttc_mean_s]                 # optional: what `isac-cosim figures` draws (default: metrics)
    record: false                      # optional: also write each point's run.mcap
    studies:                           # or a single `axes:` at the top level (one study, "main")
      antennas:
        title: "(a, b) antennas per RSU"
        axes:
          radio.n_antennas: [8, 16, 32, 64]               # a config key and its values
      power:
        axes:
          radio.rsu_power_dbm: {label: "RSU transmit power [dBm]", values: [10, 23, 30]}
      demand:
        axes:
          route_files: [../demand_low.rou.xml, ../demand_high.rou.xml]   # demand files (a file or a list each)
      cavs:
        axes:
          n_cav:                       # a named axis whose values set several keys at once
            label: "CAVs in the network"
            values:
              - {value: 30, set: {route_files: [../demand_low.rou.xml], traffic.cav_share: 0.5}}

Within a study the axes form a grid (their Cartesian product) × policies × seeds; a file holds one study per
figure panel group (the paper's Fig. 2 varies CAVs, HDVs and RSUs one at a time: three studies). A point is one
run; identical points of different studies (same resolved configuration, scenario, policy and seed) run once.

:func:`load_sweep` checks everything a point needs before any point runs: every key and value against the
configuration schema (``isac_cosim.config``), every file, every policy name (``agents.policy.make_policy``) and
the scenario of every distinct configuration (``runner.prepare``). Errors are one line naming the file and the
entry, e.g. ``fig3.yaml: studies.antennas.axes.radio.n_antenas: unknown key (known keys here: ...)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from isac_cosim.config import Config, load_config, to_dict
from isac_cosim.errors import ConfigError, ScenarioError, UserError
from isac_cosim.experiments.labels import key_label

if TYPE_CHECKING:
    from isac_cosim.sim.types import Policy

TOP_KEYS = ("name", "title", "scenario", "config", "route_files", "set", "seeds", "policies", "metrics", "plot",
            "record", "axes", "studies")
STUDY_KEYS = ("title", "axes")
AXIS_KEYS = ("label", "values")
VALUE_KEYS = ("value", "label", "set")
ROUTE_FILES = "route_files"
MAIN_STUDY = "main"


@dataclass(frozen=True)
class AxisValue:
    """One value of an axis: what the results table shows (``value``, a number or a string) and what it sets
    (dotted config keys and ``route_files``)."""

    value: float | int | str
    sets: dict[str, Any]


@dataclass(frozen=True)
class Axis:
    """One swept quantity of a study: its ``name`` (a results column), its ``label`` (for the figures) and its
    values, in the order of the sweep file."""

    name: str
    label: str
    values: tuple[AxisValue, ...]

    @property
    def numeric(self) -> bool:
        """Every value is a number (not a bool): the figures put the axis on a numeric x-axis."""
        return all(isinstance(v.value, (int, float)) and not isinstance(v.value, bool) for v in self.values)


@dataclass(frozen=True)
class Study:
    """A named group of axes of a sweep (its figures: one per axis); a sweep with top-level ``axes`` has one study,
    :data:`MAIN_STUDY`. Its points are the grid of its axes' values × policies × seeds."""

    name: str
    title: str
    axes: tuple[Axis, ...]


@dataclass(frozen=True)
class Point:
    """One run: a policy and a seed on one resolved configuration. ``point_id`` hashes everything that can change
    its metrics, so a finished point of an earlier run of the sweep is recognised on ``--resume``
    (:func:`~isac_cosim.experiments.executor.finished_result`). ``isac-cosim evaluate`` runs points too: one per
    (policy, seed), without axes."""

    point_id: str
    scenario: str
    route_files: tuple[str, ...] | None
    config: dict
    policy: str
    seed: int
    run_dir: str
    memberships: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    """(study, ((axis, value), ...)) of every study this point belongs to."""
    duration_s: float | None = None
    """Simulated seconds after warm-up overriding ``config`` (``evaluate --duration``); None: the configuration's
    ``time.duration_s``, else the scenario's end (``runner.prepare``)."""


@dataclass
class Sweep:
    """A validated sweep: its studies and the points they expand to."""

    path: Path
    name: str
    title: str
    scenario: Path
    policies: tuple[str, ...]
    seeds: tuple[int, ...]
    metrics: tuple[str, ...] | None
    plot: tuple[str, ...] | None
    record: bool
    studies: tuple[Study, ...]
    points: list[Point] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def meta(self) -> dict:
        """What ``figures`` needs to draw the results (written to ``sweep.json`` and the parquet metadata)."""
        return {"name": self.name, "title": self.title, "source": str(self.path), "scenario": str(self.scenario),
                "policies": list(self.policies), "seeds": list(self.seeds),
                "metrics": list(self.metrics) if self.metrics else None,
                "plot": list(self.plot) if self.plot else None,
                "studies": [{"name": s.name, "title": s.title,
                             "axes": [{"name": a.name, "label": a.label, "numeric": a.numeric,
                                       "values": [v.value for v in a.values]} for a in s.axes]}
                            for s in self.studies],
                "points": len(self.points)}


# --------------------------------------------------------------------------------------------- parsing
def read_sweep_file(path: str | Path) -> dict:
    """The sweep file as a mapping (one-line errors for a missing, unreadable or malformed file)."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: sweep file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read the sweep file ({exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise UserError(f"{p}: not valid YAML" + (f" at line {mark.line + 1}" if mark is not None else "")) from None
    if not isinstance(data, dict):
        raise UserError(f"{p}: expected a mapping (scenario, policies, seeds, axes or studies, ...)")
    return data


def load_sweep(path: str | Path, data: dict | None = None, out_dir: str | Path = "sweep", *,
               check_policies: bool = True) -> Sweep:
    """Parse and validate a sweep file (or ``data``, a mapping read from it and possibly edited, whose relative
    paths are still relative to ``path``'s folder) and expand it into points under ``out_dir/runs``.

    Raises UserError/ConfigError/ScenarioError (one line naming the file and the entry) before anything runs.
    """
    path = Path(path)
    raw = read_sweep_file(path) if data is None else data
    src = path.name
    base = path.resolve().parent
    unknown = [k for k in raw if k not in TOP_KEYS]
    if unknown:
        raise UserError(f"{src}: {unknown[0]}: unknown key (known keys: {', '.join(TOP_KEYS)})")

    scenario = _file(raw.get("scenario"), base, f"{src}: scenario", "a SUMO .sumocfg")
    config_path = _file(raw["config"], base, f"{src}: config", "a YAML configuration") if raw.get("config") else None
    routes = _route_files(raw[ROUTE_FILES], base, f"{src}: {ROUTE_FILES}") if raw.get(ROUTE_FILES) else None
    base_set = _dotted_map(raw.get("set") or {}, f"{src}: set")
    if ROUTE_FILES in base_set:
        raise UserError(f"{src}: set: {ROUTE_FILES}: give it at the top level, not under set")
    _config(config_path, base_set, f"{src}: set")
    seeds = _seeds(raw.get("seeds", 5), f"{src}: seeds")
    policies, notes = _policies(raw.get("policies"), base, f"{src}: policies")
    metrics = _names(raw.get("metrics"), f"{src}: metrics")
    plot = _names(raw.get("plot"), f"{src}: plot")
    record = raw.get("record", False)
    if not isinstance(record, bool):
        raise UserError(f"{src}: record: expected true or false, got {record!r}")
    studies = _studies(raw, base, src, config_path, base_set)
    name = str(raw.get("name") or path.stem)
    sweep = Sweep(path, name, str(raw.get("title") or name), scenario, policies, seeds, metrics, plot, record,
                  studies, notes=notes)
    sweep.points = _expand(sweep, config_path, base_set, routes, Path(out_dir))
    _check_points(sweep, src, check_policies)
    return sweep


def _file(value: Any, base: Path, where: str, what: str) -> Path:
    if value is None or value == "":
        raise UserError(f"{where}: required ({what}, relative to the sweep file)")
    if not isinstance(value, str):
        raise UserError(f"{where}: expected a file name, got {value!r}")
    p = (base / value).resolve()
    if not p.is_file():
        raise UserError(f"{where}: {value} not found ({what}; looked for {p})")
    return p


def _route_files(value: Any, base: Path, where: str) -> tuple[str, ...]:
    files = [value] if isinstance(value, str) else value
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise UserError(f"{where}: expected a demand file or a non-empty list of them, got {value!r}")
    return tuple(str(_file(f, base, where, "a SUMO demand file")) for f in files)


def _dotted_map(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise UserError(f"{where}: expected a mapping of dotted config keys to values, got {value!r}")
    for k in value:
        if not isinstance(k, str) or not k:
            raise UserError(f"{where}: expected dotted config keys (e.g. radio.n_antennas), got {k!r}")
    return dict(value)


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UserError(f"{key}: {part} is a value, not a section")
        node[parts[-1]] = value
    return out


def _config(config_path: Path | None, sets: dict[str, Any], where: str) -> Config:
    """The configuration of ``sets`` (dotted keys, ``route_files`` excluded) over the base file; errors name
    ``where`` and the key."""
    keys = {k: v for k, v in sets.items() if k != ROUTE_FILES}
    try:
        return load_config(config_path, extra=_nest(keys) if keys else None)
    except ConfigError as exc:
        text = str(exc)
        if text.startswith("config: "):
            raise ConfigError(f"{where}: {text[len('config: '):]}") from None
        raise


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    def non_negative_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    if isinstance(value, bool):
        pass
    elif isinstance(value, int):
        if value >= 1:
            return tuple(range(value))
    elif isinstance(value, list):
        if value and all(non_negative_int(v) for v in value) and len(set(value)) == len(value):
            return tuple(value)
    elif isinstance(value, dict) and set(value) == {"first", "count"}:
        first, count = value["first"], value["count"]
        if non_negative_int(first) and non_negative_int(count) and count >= 1:
            return tuple(range(first, first + count))
    raise UserError(f"{where}: expected a positive number of seeds, a non-empty list of distinct non-negative "
                    f"integers, or {{first: N, count: M}}; got {value!r}")


def _policies(value: Any, base: Path, where: str) -> tuple[tuple[str, ...], list[str]]:
    if not isinstance(value, list) or not value:
        raise UserError(f"{where}: expected a non-empty list of policy names (none, nearest, ..., ckpt:PATH)")
    names: list[str] = []
    notes: list[str] = []
    for i, entry in enumerate(value):
        optional = False
        if isinstance(entry, dict):
            extra = set(entry) - {"name", "optional"}
            if extra or not isinstance(entry.get("name"), str) or not isinstance(entry.get("optional", False), bool):
                raise UserError(f"{where}[{i}]: expected a policy name or {{name: NAME, optional: true|false}}, "
                                f"got {entry!r}")
            entry, optional = entry["name"], entry.get("optional", False)
        if not isinstance(entry, str) or not entry:
            raise UserError(f"{where}[{i}]: expected a policy name, got {entry!r}")
        if entry.startswith("ckpt:"):
            ckpt = (base / entry[len("ckpt:"):]).resolve()
            if optional and not ckpt.is_file():
                notes.append(f"optional policy {entry} skipped: {ckpt} does not exist yet")
                continue
            entry = f"ckpt:{ckpt}"
        if entry in names:
            raise UserError(f"{where}[{i}]: {entry} is listed twice")
        names.append(entry)
    if not names:
        raise UserError(f"{where}: no policy left to run (every entry is an optional checkpoint that does not exist)")
    return tuple(names), notes


def _names(value: Any, where: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise UserError(f"{where}: expected a non-empty list of metric names (keys of a run's metrics.json)")
    if len(set(value)) != len(value):
        raise UserError(f"{where}: a metric is listed twice")
    return tuple(value)


def _studies(raw: dict, base: Path, src: str, config_path: Path | None, base_set: dict) -> tuple[Study, ...]:
    if ("axes" in raw) == ("studies" in raw):
        raise UserError(f"{src}: expected either axes (one study) or studies (several), not "
                        + ("both" if "axes" in raw else "neither"))
    if "axes" in raw:
        entries = {MAIN_STUDY: {"axes": raw["axes"]}}
        prefix = ""
    else:
        entries = raw["studies"]
        if not isinstance(entries, dict) or not entries:
            raise UserError(f"{src}: studies: expected a non-empty mapping of study names to {{title, axes}}")
        prefix = "studies."
    studies = []
    for sname, sdata in entries.items():
        where = f"{src}: {prefix}{sname}" if prefix else f"{src}: "
        if not isinstance(sname, str) or not sname or not isinstance(sdata, dict):
            raise UserError(f"{src}: {prefix}{sname}: expected a mapping with axes (and a title)")
        unknown = [k for k in sdata if k not in STUDY_KEYS]
        if unknown:
            raise UserError(f"{where}.{unknown[0]}: unknown key (known keys: {', '.join(STUDY_KEYS)})")
        axes_where = f"{where}.axes" if prefix else f"{src}: axes"
        axes_raw = sdata.get("axes")
        if not isinstance(axes_raw, dict) or not axes_raw:
            raise UserError(f"{axes_where}: expected a non-empty mapping of axis names to their values")
        axes = tuple(_axis(str(aname), adata, base, f"{axes_where}.{aname}", config_path, base_set)
                     for aname, adata in axes_raw.items())
        studies.append(Study(str(sname), str(sdata.get("title") or sname), axes))
    return tuple(studies)


def _axis(name: str, data: Any, base: Path, where: str, config_path: Path | None, base_set: dict) -> Axis:
    label = key_label(name)
    if isinstance(data, dict):
        unknown = [k for k in data if k not in AXIS_KEYS]
        if unknown:
            raise UserError(f"{where}.{unknown[0]}: unknown key (known keys: {', '.join(AXIS_KEYS)})")
        label = str(data.get("label") or label)
        data = data.get("values")
    if not isinstance(data, list):
        raise UserError(f"{where}: expected a list of values (or {{label, values}}), got {data!r}")
    if not data:
        raise UserError(f"{where}: empty axis (expected at least one value)")
    values: list[AxisValue] = []
    for i, item in enumerate(data):
        at = f"{where}[{i}]"
        if isinstance(item, dict):
            unknown = [k for k in item if k not in VALUE_KEYS]
            if unknown:
                raise UserError(f"{at}.{unknown[0]}: unknown key (known keys: {', '.join(VALUE_KEYS)})")
            if "value" not in item or not isinstance(item.get("set"), dict) or not item["set"]:
                raise UserError(f"{at}: expected {{value: X, set: {{key: value, ...}}}} (what the axis shows and what "
                                f"it sets)")
            shown = item["value"]
            sets = _dotted_map(item["set"], f"{at}.set")
        else:
            if name == ROUTE_FILES:
                shown = "+".join(Path(f).name.removesuffix(".xml").removesuffix(".rou")
                                 for f in ([item] if isinstance(item, str) else item if isinstance(item, list) else []))
            else:
                shown = item
            sets = {name: item}
        if not (isinstance(shown, (int, float, str)) and not isinstance(shown, bool)):
            raise UserError(f"{at}: the value an axis shows must be a number or a string, got {shown!r}")
        if ROUTE_FILES in sets:
            sets[ROUTE_FILES] = _route_files(sets[ROUTE_FILES], base, f"{at}.{ROUTE_FILES}" if isinstance(item, dict)
                                             else at)
        _config(config_path, {**base_set, **sets}, at)
        values.append(AxisValue(shown, sets))
    shown_values = [v.value for v in values]
    if len(set(map(repr, shown_values))) != len(shown_values):
        raise UserError(f"{where}: a value is listed twice ({shown_values})")
    return Axis(name, label, tuple(values))


# --------------------------------------------------------------------------------------------- points
def point_id(scenario: str, route_files: tuple[str, ...] | None, config: dict, policy: str,
             duration_s: float | None = None) -> str:
    """A stable hash of everything that determines a point's metrics (the seed is inside ``config``; a duration
    override is hashed only when given, so the ids of sweep points, which have none, stay as they were)."""
    fields: dict[str, object] = {"scenario": scenario, "route_files": list(route_files) if route_files else None,
                                 "config": config, "policy": policy}
    if duration_s is not None:
        fields["duration_s"] = duration_s
    blob = json.dumps(fields, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=+" else "_" for c in text)[:80]


def _expand(sweep: Sweep, config_path: Path | None, base_set: dict, routes: tuple[str, ...] | None,
            out_dir: Path) -> list[Point]:
    points: dict[str, Point] = {}
    for study in sweep.studies:
        for combo in itertools.product(*(a.values for a in study.axes)):
            sets = dict(base_set)
            for v in combo:
                sets.update(v.sets)
            point_routes = sets.pop(ROUTE_FILES, None) or routes
            cfg = _config(config_path, sets, f"{sweep.path.name}: studies.{study.name}")
            axis_vals = tuple((a.name, v.value) for a, v in zip(study.axes, combo))
            cell = "_".join(_slug(f"{a.name.split('.')[-1]}={v.value}") for a, v in zip(study.axes, combo))
            for policy in sweep.policies:
                for seed in sweep.seeds:
                    config = to_dict(cfg)
                    config["seed"] = seed
                    pid = point_id(str(sweep.scenario), point_routes, config, policy)
                    membership = (study.name, axis_vals)
                    if pid in points:
                        old = points[pid]
                        if membership not in old.memberships:
                            points[pid] = dataclasses.replace(old, memberships=old.memberships + (membership,))
                        continue
                    policy_dir = _slug(policy if not policy.startswith("ckpt:") else "ckpt_" + Path(policy[5:]).stem)
                    run_dir = out_dir / "runs" / _slug(study.name) / cell / f"{policy_dir}-seed{seed}"
                    points[pid] = Point(pid, str(sweep.scenario), point_routes, config, policy, seed, str(run_dir),
                                        (membership,))
    return list(points.values())


def _check_points(sweep: Sweep, src: str, check_policies: bool) -> None:
    """Build every policy, then prepare the scenario of every distinct configuration (and build each checkpoint
    policy on it: its layout depends on the configuration), so a point that cannot start fails here, before any
    point runs."""
    from isac_cosim import runner

    build_policy: Callable[[str, Config], Policy] | None = None
    if check_policies and sweep.points:  # a parsed sweep has points: non-empty seeds, policies and axes
        from agents.policy import make_policy  # agents sits above the core (ARCHITECTURE): imported when checking

        build_policy = make_policy
        base = load_config(None, extra=sweep.points[0].config)
        for i, policy in enumerate(sweep.policies):
            try:
                build_policy(policy, base)
            except (ConfigError, UserError) as exc:
                raise UserError(f"{src}: policies[{i}]: {exc}") from None
    seen: set[str] = set()
    for p in sweep.points:
        cfg_no_seed = {k: v for k, v in p.config.items() if k != "seed"}
        key = json.dumps([p.route_files, cfg_no_seed, p.policy if p.policy.startswith("ckpt:") else ""],
                         sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)
        cfg = load_config(None, extra=p.config)
        where = f"{src}: " + ", ".join(f"study {s} ({', '.join(f'{a}={v}' for a, v in vals)})"
                                       for s, vals in p.memberships[:1])
        try:
            runner.prepare(p.scenario, cfg, list(p.route_files) if p.route_files else None, p.policy)
            if build_policy is not None and p.policy.startswith("ckpt:"):
                build_policy(p.policy, cfg)
        except (ScenarioError, ConfigError, UserError) as exc:
            raise UserError(f"{where}: {p.policy + ': ' if p.policy.startswith('ckpt:') else ''}{exc}") from None
