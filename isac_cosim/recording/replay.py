"""The run summary recomputed from a log alone (``isac-cosim replay``; issue 5).

The summary of :meth:`isac_cosim.sim.loop.CoSimulation.summary` (:func:`isac_cosim.sim.records.run_summary`)
is rebuilt from

* ``/safety/metrics`` (one message per long-term slot): for each of its short-term slots, in order, the
  ground-truth and own-view :class:`~isac_cosim.safety.SlotSafety` rows and the CAV count, fed to two
  :class:`~isac_cosim.safety.SafetyAccumulator` exactly as the run does, and the
  :class:`~isac_cosim.sim.records.RunStats` increments, summed into a fresh ``RunStats``;
* ``/vehicles/registry``: the vehicles seen in a snapshot and their roles (role "?" rows — indices the run
  handed out for vehicles it never saw — do not count);
* the number of complete long-term slots (T safety messages each) × Δ, and the RSUs of the ``manifest``;
* ``/voi/scores``: the VoI of the selected candidates, for the distribution keys ``voi_selected_*_bits``
  (NaN when the log has no such channel).

Radio channels are not used, so a log recorded with ``--record-radio none`` replays too. On a complete log the
result equals ``metrics.json`` except ``wall_seconds`` (tested); policy and seed come from the manifest, and
``interrupted`` is true when the run said so or never closed its log (a crashed run, a recovered file).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from isac_cosim.recording.reader import LogError, RunLog
from isac_cosim.safety import SafetyAccumulator, SlotSafety
from isac_cosim.sim.records import RunStats, run_summary


def summarize(log: RunLog) -> dict:
    """The run summary (the keys of ``metrics.json`` but ``wall_seconds``) from ``log``."""
    rec = log.metadata.get("recording")
    manifest = log.metadata.get("manifest", {})
    if not rec or "long_slot_s" not in rec or "short_slots" not in rec:
        raise LogError(f"{log.path}: the log has no 'recording' metadata (long_slot_s, short_slots)")
    long_slot_s = float(rec["long_slot_s"])
    n_short = int(rec["short_slots"])
    short_slot_s = long_slot_s / n_short
    truth = SafetyAccumulator(short_slot_s)
    own = SafetyAccumulator(short_slot_s)
    stats = RunStats()
    known: dict[str, type] = {f.name: type(f.default) for f in dataclasses.fields(RunStats)}
    slots_per_long: dict[int, int] = {}
    for _, m in log.messages("/safety/metrics"):
        subs = np.array(m.slot_sub_slot, np.int64)
        views = {view: _rows(SlotSafety, m, view, subs) for view in ("truth", "own")}
        counters = {name: np.array(getattr(m, f"stats_{name}")) for name in known
                    if hasattr(m, f"stats_{name}") and len(getattr(m, f"stats_{name}")) == subs.size}
        for k, n_cavs in enumerate(m.slot_n_cavs):
            truth.add(views["truth"][k], n_cavs)
            own.add(views["own"][k], n_cavs)
            stats.add({name: known[name](col[k]) for name, col in counters.items()})
        slots_per_long[m.long_slot] = slots_per_long.get(m.long_slot, 0) + subs.size
    if "/voi/scores" in log.channels:
        for _, v in log.messages("/voi/scores"):
            bits = np.asarray(v.candidate_voi_bits, np.float32)
            stats.add_voi(bits[np.asarray(v.candidate_selected, bool)], count=False)
    roles: dict[int, str] = {}
    for _, reg in log.messages("/vehicles/registry"):
        for index, role in zip(reg["index"], reg["role"]):
            if role in ("CAV", "HDV", "other"):
                roles.setdefault(int(index), role)
    n_long = sum(1 for n in slots_per_long.values() if n == n_short)
    out = run_summary(truth, own, stats, list(roles.values()), n_long * long_slot_s, len(manifest.get("rsus", [])))
    metrics = log.metadata.get("metrics", {})
    out["interrupted"] = (bool(metrics.get("interrupted", True)) if metrics else True) or not log.complete
    for key in ("policy", "seed"):
        if key in manifest:
            out[key] = manifest[key]
    return out


def _rows(cls, m, view: str, subs: np.ndarray) -> list:
    """One SlotSafety per short-term slot of a /safety/metrics message (TTC float32 as logged, errors float64)."""
    tag = np.array(getattr(m, f"{view}_sub_slot"), np.int64)
    if tag.size and np.any(tag[1:] < tag[:-1]):
        raise LogError(f"/safety/metrics: {view} rows of long-term slot {m.long_slot} are not in slot order")
    cols = {"ttc_s": np.array(getattr(m, f"{view}_ttc_s"), np.float32),
            "threshold_s": np.array(getattr(m, f"{view}_threshold_s"), np.float32),
            "risky": np.array(getattr(m, f"{view}_risky"), bool),
            "spacing_error_m": np.array(getattr(m, f"{view}_spacing_error_m"), np.float64),
            "velocity_error_mps": np.array(getattr(m, f"{view}_velocity_error_mps"), np.float64)}
    lo = np.searchsorted(tag, subs, side="left")
    hi = np.searchsorted(tag, subs, side="right")
    return [cls(**{k: v[a:b] for k, v in cols.items()}) for a, b in zip(lo.tolist(), hi.tolist())]
