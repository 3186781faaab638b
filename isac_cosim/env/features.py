"""The observation features of the RL environment as data (STYLE 12; highway-env's ``observation.py``).

One table of named features (:data:`OWN`, :data:`SLOT`, :data:`LEADER`, :data:`COMPACT`, :data:`CANDIDATE`,
:data:`RSU_SLOT`, :data:`PHASE`), each with its unit, scale and range, gives

* the encoding: :meth:`Feature.encode` turns a raw value into its observation entry, y = x·gain / scale, then the
  non-finite values replaced (``nan``/``posinf``/``neginf``, where the feature names a replacement), then y clipped
  to [low, high] (where a bound is finite); the functions below compute every column through it;
* the bounds of the observation spaces: :meth:`FeatureLayout.low` / :meth:`FeatureLayout.high` (the clip bounds;
  ±inf where a feature is not clipped);
* the names: :meth:`FeatureLayout.names` (``cav_feature_names``, ``rsu_feature_names``, the table in
  ``docs/observations.md``, which a test keeps equal to :func:`markdown_table`).

The CAV observation is [own (fixed for the long-term slot), slot (each short-term slot), leader, compact₀ …
compact_{K−1}, cand₀ … cand_{C−1}]; the RSU observation is [served₀ … served_{S−1}, phase]. The encoding is a pure
function of the policy-facing views (``sim/types.py``: :class:`LongTermView`, :class:`ShortTermView`) and of the
shield's command (``control/shield.py``) and the RSUs' served lists (``env/pool.py``): what a deployed policy could
compute, with no access to the simulator (MODEL 7.3).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.shield import ResidualCommand
from isac_cosim.env.pool import SERVED_SLOTS, Served
from isac_cosim.radio.geometry import distance_and_cosine
from isac_cosim.safety import spacing_error_m
from isac_cosim.sim.types import KnownVehicles, LeaderView, LongTermView
from isac_cosim.voi import compact_state

INF = math.inf


@dataclass(frozen=True)
class Feature:
    """One observation entry: its raw quantity, how it is encoded, and its range."""

    name: str
    unit: str
    """Unit of the raw value (``1`` for flags and ratios)."""
    scale: float | str = 1.0
    """The raw value is divided by it; a string names a configuration value (``agents.residual_up_mps2``)."""
    low: float = -INF
    """Lower clip bound of the encoded value (−inf: none)."""
    high: float = INF
    """Upper clip bound of the encoded value (+inf: none)."""
    gain: float = 1.0
    """The raw value is multiplied by it (before the division by ``scale``; one of them is 1)."""
    nan: float | None = None
    """What replaces NaN after scaling (None: NaN is kept); with it, ±inf become ``posinf``/``neginf``."""
    posinf: float | None = None
    """What replaces +inf when ``nan`` is set (None: the largest finite float, which the clip then bounds)."""
    neginf: float | None = None
    """What replaces −inf when ``nan`` is set (None: the most negative finite float)."""
    doc: str = ""

    def divisor(self, config: Config | None = None) -> float:
        """The scale as a number (a configuration value where :attr:`scale` names one)."""
        if isinstance(self.scale, str):
            if config is None:
                raise ValueError(f"feature {self.name}: its scale is {self.scale}, pass the config")
            value: Any = config
            for part in self.scale.split("."):
                value = getattr(value, part)
            return value
        return self.scale

    def scaled(self, raw: np.ndarray, config: Config | None = None) -> np.ndarray:
        """The raw value scaled and its non-finite values replaced (no clip)."""
        y = raw
        if self.gain != 1.0:
            y = y * self.gain
        div = self.divisor(config)
        if div != 1.0:
            y = y / div
        if self.nan is not None:
            y = np.nan_to_num(y, nan=self.nan, posinf=self.posinf, neginf=self.neginf)
        return y

    def clip(self, y: np.ndarray) -> np.ndarray:
        """``y`` clipped to the feature's range (unchanged where it has none)."""
        lo, hi = self.low > -INF, self.high < INF
        if lo and hi:
            return np.clip(y, self.low, self.high)
        if hi:
            return np.minimum(y, self.high)
        if lo:
            return np.maximum(y, self.low)
        return y

    def encode(self, raw: np.ndarray, config: Config | None = None) -> np.ndarray:
        """The observation entries of raw values (module docstring)."""
        return self.clip(self.scaled(raw, config))

    def scale_text(self) -> str:
        """The scaling as text for the feature tables: ``×gain``, ``/divisor`` (a number or the config key that
        holds it), or ``1`` when unscaled."""
        if self.gain != 1.0:
            return f"×{self.gain:g}"
        if isinstance(self.scale, str):
            return f"/{self.scale}"
        return f"/{self.scale:g}" if self.scale != 1.0 else "1"


def _group(*features: Feature) -> tuple[Feature, ...]:
    names = [f.name for f in features]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate feature names in {names}")
    return features


OWN = _group(
    Feature("speed", "m/s", 40.0, doc="own speed along the lane"),
    Feature("accel", "m/s²", 5.0, doc="own acceleration (as SUMO realised it)"),
    Feature("lateral_offset", "m", 2.0, doc="offset from the lane centre"),
    Feature("heading_rel", "rad", gain=10.0, doc="heading relative to the lane"),
    Feature("free_speed", "m/s", 40.0, doc="the speed it would drive freely (lane limit × speed factor)"),
    Feature("spacing_error", "m", 20.0, -5.0, 5.0, doc="spacing error to the believed leader (0 without one)"),
    Feature("velocity_error", "m/s", 10.0, -5.0, 5.0, doc="own speed − the leader's estimated speed"),
    Feature("u_ctrl", "m/s²", 5.0, -2.0, 2.0, doc="the base controller's command"),
    Feature("emergency", "1", doc="the emergency rule fired"),
    Feature("shield_bound", "m/s²", "agents.residual_up_mps2", doc="the shield's bound on a positive Δ, share of Δ⁺"),
)
"""The CAV's own state and its controller's command, fixed for the long-term slot (from its own view)."""

SLOT = _group(
    Feature("last_rate", "log10(1 + bit/s)", 9.0, doc="rate it got in the last short-term slot"),
    Feature("pending_items", "1", 4.0, doc="V2X items queued for it this slot"),
    Feature("phase_long", "1", doc="this step is the first short-term slot of a long-term slot"),
    Feature("slot_fraction", "1", doc="t / T"),
)
"""The CAV entries that change every short-term slot."""

LEADER = _group(
    Feature("known", "1", low=-10.0, high=10.0, doc="it believes in a leader"),
    Feature("gap", "m", 100.0, -10.0, 10.0, nan=0.0, doc="estimated gap to it"),
    Feature("gap_std", "m", 10.0, -10.0, 10.0, nan=0.0, posinf=10.0, doc="its standard deviation"),
    Feature("speed", "m/s", 40.0, -10.0, 10.0, nan=0.0, doc="its estimated speed along the lane"),
    Feature("speed_std", "m/s", 5.0, -10.0, 10.0, nan=0.0, posinf=10.0, doc="its standard deviation"),
    Feature("accel_known", "1", low=-10.0, high=10.0, doc="its acceleration is estimated"),
    Feature("accel", "m/s²", 5.0, -10.0, 10.0, nan=0.0, doc="its estimated acceleration"),
    Feature("age", "s", low=-10.0, high=1.0, doc="age of the newest information about it"),
)
"""What the CAV believes about its predecessor (``LeaderView``), prefixed ``leader_``."""

COMPACT = _group(
    Feature("mask", "1", doc="the slot holds a candidate"),
    Feature("along", "m", 100.0, nan=0.0, posinf=1.0, neginf=-1.0, doc="its offset along the CAV's lane"),
    Feature("lateral", "m", 10.0, nan=0.0, posinf=1.0, neginf=-1.0, doc="its offset across the lane"),
    Feature("speed", "m/s", 40.0, nan=0.0, posinf=1.0, neginf=-1.0, doc="its speed along the lane"),
    Feature("age", "s", high=1.0, nan=0.0, posinf=1.0, neginf=-1.0, doc="age of the CAV's information"),
    Feature("voi", "bit", 10.0, nan=0.0, posinf=0.0, neginf=0.0, doc="its VoI (0 where not estimated)"),
)
"""MODEL 8's compact augmented state: one slot per VoI-selected candidate, from the CAV's own knowledge, prefixed
``compact{k}_``."""

CANDIDATE = _group(
    Feature("valid", "1", doc="the candidate slot holds an HDV"),
    Feature("distance", "m", 100.0, doc="gap along the CAV's lane (0 where empty)"),
    Feature("ahead", "1", doc="it is ahead, not alongside"),
    Feature("age", "s", high=1.0, doc="age of the CAV's information about it"),
    Feature("voi", "bit", 10.0, nan=0.0, posinf=0.0, neginf=0.0, doc="its VoI (0 where not estimated)"),
)
"""The candidate set of MODEL 8 (``Candidates``), prefixed ``cand{c}_``."""

RSU_SLOT = _group(
    Feature("mask", "1", doc="the slot holds a vehicle the RSU served in the last short-term slot"),
    Feature("u_pred", "1", doc="direction cosine toward its predicted position"),
    Feature("distance", "m", 500.0, doc="distance to its predicted position"),
    Feature("is_cav", "1", doc="it is a CAV"),
    Feature("last_sinr", "dB", 40.0, doc="its mean SINR per RU in the last slot"),
    Feature("rus", "RU", "radio.n_resource_units", doc="RUs it got in the last slot, share of K"),
)
"""One served vehicle of an RSU, prefixed ``served{s}_``."""

PHASE = _group(
    Feature("phase_long", "1", doc="this step is the first short-term slot of a long-term slot"),
    Feature("slot_fraction", "1", doc="t / T"),
)
"""The RSU observation's phase entries."""

OWN_FEATURES = tuple(f.name for f in OWN + SLOT)
LEADER_FEATURES = tuple(f.name for f in LEADER)
COMPACT_FEATURES = tuple(f.name for f in COMPACT)
CANDIDATE_FEATURES = tuple(f.name for f in CANDIDATE)
RSU_SLOT_FEATURES = tuple(f.name for f in RSU_SLOT)


@dataclass(frozen=True)
class Block:
    """A group of features, ``repeat`` times, each copy's names prefixed ``prefix`` (``{i}`` the copy)."""

    name: str
    features: tuple[Feature, ...]
    prefix: str = ""
    repeat: int = 1

    @property
    def width(self) -> int:
        """The columns of the block: its features × ``repeat``."""
        return len(self.features) * self.repeat

    def names(self) -> list[str]:
        """The full column names, copy by copy (``cand0_voi``, ``cand0_age``, …, ``cand1_voi``, …)."""
        return [f"{self.prefix.format(i=i)}{f.name}" for i in range(self.repeat) for f in self.features]


@dataclass(frozen=True)
class FeatureLayout:
    """The columns of one observation vector: its blocks, in order."""

    blocks: tuple[Block, ...]

    @property
    def width(self) -> int:
        """d, the length of the observation vector."""
        return sum(b.width for b in self.blocks)

    def names(self) -> list[str]:
        """The d column names in order (:meth:`Block.names` of each block)."""
        return [n for b in self.blocks for n in b.names()]

    def features(self) -> list[Feature]:
        """The d features in column order (a repeated block's features once per copy)."""
        return [f for b in self.blocks for _ in range(b.repeat) for f in b.features]

    def low(self) -> np.ndarray:
        """(d,) float32 lower bounds of the observation space."""
        return np.array([f.low for f in self.features()], np.float32)

    def high(self) -> np.ndarray:
        """(d,) float32 upper bounds of the observation space."""
        return np.array([f.high for f in self.features()], np.float32)

    def span(self, block: str) -> slice:
        """The columns of a block."""
        start = 0
        for b in self.blocks:
            if b.name == block:
                return slice(start, start + b.width)
            start += b.width
        raise KeyError(f"no block {block!r} in {[b.name for b in self.blocks]}")

    def column(self, name: str) -> int:
        """The column of a feature by its full name (``leader_gap``, ``cand3_voi``, ``served0_rus``)."""
        return self.names().index(name)


def cav_layout(n_slots: int, n_candidates: int) -> FeatureLayout:
    """The CAV observation's columns for K = ``n_slots`` compact slots and C = ``n_candidates`` candidates."""
    return FeatureLayout((Block("own", OWN), Block("slot", SLOT), Block("leader", LEADER, "leader_"),
                   Block("compact", COMPACT, "compact{i}_", n_slots),
                   Block("candidates", CANDIDATE, "cand{i}_", n_candidates)))


def rsu_layout() -> FeatureLayout:
    """The RSU observation's columns (S = :data:`SERVED_SLOTS` served vehicles, then the phase)."""
    return FeatureLayout((Block("served", RSU_SLOT, "served{i}_", SERVED_SLOTS), Block("phase", PHASE)))


def cav_feature_names(n_slots: int, n_candidates: int) -> list[str]:
    """The column names of the CAV observation (:func:`cav_layout`; its length is ``cav_obs_dim``)."""
    return cav_layout(n_slots, n_candidates).names()


def rsu_feature_names() -> list[str]:
    """The column names of the RSU observation (:func:`rsu_layout`; its length is ``rsu_obs_dim``)."""
    return rsu_layout().names()


def _stack(features: tuple[Feature, ...], raw: list, axis: int, config: Config | None = None) -> np.ndarray:
    """The encoded columns of a group, stacked along ``axis``: each raw column scaled, then the stack clipped per
    column (so flags and floats stack as they are)."""
    out = np.stack([f.scaled(x, config) for f, x in zip(features, raw)], axis=axis)
    for j, f in enumerate(features):
        if f.low > -INF or f.high < INF:
            idx = (slice(None),) * axis + (j,)
            out[idx] = f.clip(out[idx])
    return out


def _feature(group: tuple[Feature, ...], name: str) -> Feature:
    return next(f for f in group if f.name == name)


def voi_feature(bits: np.ndarray) -> np.ndarray:
    """VoI in an observation (:data:`CANDIDATE` ``voi``): bits / 10, 0 where not estimated (NaN). The MODEL 8
    estimator is bounded (a few tens of bits at most), so no squashing is needed."""
    return _feature(CANDIDATE, "voi").encode(np.asarray(bits, float))


# ---------------------------------------------------------------------------------------------- CAV features
def own_features(view: LongTermView, shield: ResidualCommand, config: Config) -> np.ndarray:
    """(n_cav, |OWN|) the CAVs' own state, from the view, and the shield's command of the base's controls."""
    snap, rows = view.snapshot, view.cav_rows
    lead = view.leader
    known = np.isfinite(lead.gap_m)
    own_speed = snap.speed_mps[rows]
    e = np.where(known, spacing_error_m(lead.gap_m, own_speed, config.safety), 0.0)
    ev = np.where(np.isfinite(lead.speed_mps), own_speed - lead.speed_mps, 0.0)
    free = np.nan_to_num(snap.allowed_speed_mps[rows], nan=own_speed)
    raw = [own_speed, snap.accel_mps2[rows], snap.lateral_offset_m[rows], view.heading_rel_rad, free, e, ev,
           shield.u_ctrl_mps2, shield.emergency, shield.bound_mps2]
    return _stack(OWN, raw, 1, config)


def leader_features(lead: LeaderView) -> np.ndarray:
    """(n_cav, |LEADER|) the believed predecessor."""
    raw = [np.isfinite(lead.gap_m), lead.gap_m, np.sqrt(lead.gap_var_m2), lead.speed_mps,
           np.sqrt(lead.speed_var_m2ps2), np.isfinite(lead.accel_mps2), lead.accel_mps2, lead.age_s]
    return _stack(LEADER, raw, 1)


def candidate_features(view: LongTermView) -> np.ndarray:
    """(n_cav, C·|CANDIDATE|) the candidate set."""
    cand = view.candidates
    valid = cand.rows >= 0
    raw = [valid, np.where(valid, cand.distance_m, 0.0), cand.ahead, cand.age_s, cand.voi_bits]
    return _stack(CANDIDATE, raw, 2).reshape(valid.shape[0], valid.shape[1] * len(CANDIDATE))


def _lookup(known: KnownVehicles, cav: np.ndarray, target_index: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                           np.ndarray]:
    """(found (m,), x (m, 6), age (m,)) of the pairs (CAV position ``cav``, target ``target_index``) in the CAVs'
    live tracks at τ (``LongTermView.known``); NaN / inf where a CAV has no track of the target."""
    m = cav.size
    found = np.zeros(m, bool)
    x = np.full((m, 6), np.nan)
    age = np.full(m, np.inf)
    if known is None or known.size == 0 or m == 0:
        return found, x, age
    span = np.int64(1) << np.int64(32)
    keys = known.cav.astype(np.int64) * span + known.target_index.astype(np.int64)
    order = np.argsort(keys, kind="stable")
    want = cav.astype(np.int64) * span + target_index.astype(np.int64)
    pos = np.minimum(np.searchsorted(keys[order], want), keys.size - 1)
    found = keys[order[pos]] == want
    at = order[pos[found]]
    x[found] = known.x[at]
    age[found] = known.age_s[at]
    return found, x, age


def compact_features(view: LongTermView, n_slots: int) -> np.ndarray:
    """(n_cav, K·|COMPACT|) MODEL 8's compact augmented state: the VoI-selected candidates by VoI, from what each
    CAV knows of them (its tracks at τ, ``view.known``)."""
    cand = view.candidates
    snap, rows = view.snapshot, view.cav_rows
    n, c = cand.rows.shape
    vidx = view.vehicle_index
    tgt_idx = vidx[np.maximum(cand.rows, 0)].ravel()
    _, x, age = _lookup(view.known, np.repeat(np.arange(n), c), tgt_idx)
    lane = view.observers.lane_heading_rad
    h = np.stack([np.cos(lane), np.sin(lane)], axis=1)
    rel = x[:, :2].reshape(n, c, 2) - snap.pos_m[rows, None, :2]
    along = np.einsum("ncj,nj->nc", rel, h)
    lateral = np.einsum("ncj,nj->nc", rel, np.stack([-h[:, 1], h[:, 0]], axis=1))
    speed = np.einsum("ncj,nj->nc", x[:, 2:4].reshape(n, c, 2), h)
    items = _stack(COMPACT[1:], [along, lateral, speed, age.reshape(n, c), cand.voi_bits], 2)
    score = np.where(cand.selected, np.nan_to_num(cand.voi_bits, nan=-np.inf), -np.inf)
    state, mask, _ = compact_state(score, items, cand.selected & (cand.rows >= 0), n_slots)
    out = np.concatenate([mask[..., None].astype(float), state], axis=2)
    return out.reshape(n, n_slots * len(COMPACT))


def long_term_cav_features(view: LongTermView, shield: ResidualCommand, config: Config, layout: FeatureLayout
                           ) -> np.ndarray:
    """(n_cav, d) the CAV observations at the start of long-term slot τ, one row per CAV of the view; the
    :data:`SLOT` columns are 0 (:func:`slot_features` fills them)."""
    n = view.cav_rows.size
    out = np.zeros((n, layout.width))
    out[:, layout.span("own")] = own_features(view, shield, config)
    out[:, layout.span("leader")] = leader_features(view.leader)
    out[:, layout.span("compact")] = compact_features(view, config.voi.n_slots)
    out[:, layout.span("candidates")] = candidate_features(view)
    return out


def phase(t: int, n_short: int) -> np.ndarray:
    """(2,) float32 the :data:`PHASE` entries of short-term slot t of T = ``n_short``."""
    return np.array([t == 0, t / n_short], np.float32)


def slot_features(rate_bps: np.ndarray, pending_items: np.ndarray, t: int, n_short: int) -> dict[str, np.ndarray]:
    """The :data:`SLOT` entries (by name) of n CAVs: the rate each got in the last short-term slot (n,), the V2X
    items queued for it (n,), and the phase of slot t."""
    ph = phase(t, n_short)
    return {"last_rate": _feature(SLOT, "last_rate").encode(np.log10(1.0 + rate_bps)),
            "pending_items": _feature(SLOT, "pending_items").encode(np.asarray(pending_items)),
            "phase_long": ph[0], "slot_fraction": ph[1]}


# ---------------------------------------------------------------------------------------------- RSU features
def rsu_features(served: Served, n_rsu: int, predict_pos: Callable[[np.ndarray], np.ndarray], is_cav: np.ndarray,
                 rsu_pos_m: np.ndarray, rsu_axis: np.ndarray, config: Config) -> np.ndarray:
    """(R, S·|RSU_SLOT|) float32: for each RSU its served vehicles (``served``) at the positions the RSUs' trackers
    predict for them now (``predict_pos``: rows → (n, 3), ``ShortTermView.predict_pos``)."""
    out = np.zeros((n_rsu, SERVED_SLOTS, len(RSU_SLOT)), np.float32)
    if served.rows.size:
        rows, owner = served.rows, served.owner
        d, u = distance_and_cosine(predict_pos(rows) - rsu_pos_m[owner], rsu_axis[owner])
        raw = [np.ones(rows.size), u, d, is_cav[rows], served.sinr_db, served.rus]
        out[owner, served.slot] = _stack(RSU_SLOT, raw, 1, config)
    return out.reshape(n_rsu, -1)


# ---------------------------------------------------------------------------------------------- documentation
def markdown_table() -> str:
    """The feature table as Markdown (``docs/observations.md`` holds it; a test keeps the two equal)."""
    lines = ["| vector | feature | unit | scale | range | non-finite | meaning |", "|---|---|---|---|---|---|---|"]
    prefixes = {"leader": "leader_", "compact": "compact{k}_", "candidates": "cand{c}_", "served": "served{s}_"}
    for vector, layout in (("CAV", cav_layout(1, 1)), ("RSU", rsu_layout())):
        for b in layout.blocks:
            for f in b.features:
                rng = f"[{_num(f.low)}, {_num(f.high)}]"
                name = f"{prefixes.get(b.name, '')}{f.name}"
                lines.append(f"| {vector} | `{name}` | {f.unit} | {f.scale_text()} | {rng} | {_fill(f)} | {f.doc} |")
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    return "−∞" if x == -INF else "+∞" if x == INF else f"{x:g}".replace("-", "−")


def _fill(f: Feature) -> str:
    if f.nan is None:
        return ""
    big = "max"
    return (f"NaN → {_num(f.nan)}, +∞ → {big if f.posinf is None else _num(f.posinf)}, "
            f"−∞ → {'−' + big if f.neginf is None else _num(f.neginf)}")


__all__ = ["CANDIDATE", "CANDIDATE_FEATURES", "COMPACT", "COMPACT_FEATURES", "Block", "Feature", "LEADER",
           "LEADER_FEATURES", "FeatureLayout", "OWN", "OWN_FEATURES", "PHASE", "RSU_SLOT", "RSU_SLOT_FEATURES", "SLOT",
           "candidate_features", "cav_feature_names", "cav_layout", "compact_features", "leader_features",
           "long_term_cav_features", "markdown_table", "own_features", "phase", "rsu_feature_names", "rsu_features",
           "rsu_layout", "slot_features", "voi_feature"]
