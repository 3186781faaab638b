"""The run summary recomputed from a log alone (``isac-cosim replay``; issue 5).

The summary of :meth:`isac_cosim.cosim.CoSimulation.summary` is rebuilt from

* ``/safety/metrics``: per short-term slot the ground-truth and own-view :class:`~isac_cosim.safety.SlotSafety`
  arrays and the CAV count, fed to two :class:`~isac_cosim.safety.SafetyAccumulator` exactly as the run does,
  and the :class:`~isac_cosim.cosim.RunStats` increments, summed into a fresh ``RunStats``;
* ``/vehicles/registry``: the vehicles seen and their roles;
* the number of complete long-term slots (T safety messages each) × Δ, and the RSUs of the ``manifest``.

Radio channels are not used, so a log recorded with ``--record-radio none`` replays too. On a complete log the
result equals ``metrics.json`` except ``wall_seconds`` (tested); policy and seed come from the manifest, and
``interrupted`` is true when the run said so or never closed its log (a crashed run, a recovered file).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from isac_cosim.recording.reader import LogError, RunLog


def summarize(log: RunLog) -> dict:
    """The run summary (the keys of ``metrics.json`` but ``wall_seconds``) from ``log``."""
    from isac_cosim.cosim import RunStats
    from isac_cosim.safety import SafetyAccumulator, SlotSafety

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
    known = {f.name: type(f.default) for f in dataclasses.fields(RunStats)}
    slots_per_long: dict[int, int] = {}
    for _, m in log.messages("/safety/metrics"):
        truth.add(_slot(SlotSafety, m, "truth"), m.n_cavs)
        own.add(_slot(SlotSafety, m, "own"), m.n_cavs)
        delta = {}
        for fd in m.stats.DESCRIPTOR.fields:
            if fd.name in known:
                delta[fd.name] = known[fd.name](getattr(m.stats, fd.name))
        stats.add(delta)
        slots_per_long[m.long_slot] = slots_per_long.get(m.long_slot, 0) + 1
    roles: dict[int, bool] = {}
    for _, reg in log.messages("/vehicles/registry"):
        for index, role in zip(reg["index"], reg["role"]):
            roles.setdefault(int(index), role == "CAV")
    n_long = sum(1 for n in slots_per_long.values() if n == n_short)
    out = {**truth.summary(), **own.summary("view_"), **stats.summary()}
    n_cav = sum(roles.values())
    out.update(vehicles_seen=len(roles), cavs_seen=n_cav, hdvs_seen=len(roles) - n_cav,
               sim_seconds=round(n_long * long_slot_s, 9), rsus=len(manifest.get("rsus", [])))
    metrics = log.metadata.get("metrics", {})
    out["interrupted"] = bool(metrics.get("interrupted", True)) if metrics else True
    for key in ("policy", "seed"):
        if key in manifest:
            out[key] = manifest[key]
    return out


def _slot(cls, m, view: str):  # noqa: ANN001, ANN202
    """A SlotSafety from the columns of one /safety/metrics message (TTC float32 as logged, errors float64)."""
    return cls(ttc_s=np.array(getattr(m, f"{view}_ttc_s"), np.float32),
               threshold_s=np.array(getattr(m, f"{view}_threshold_s"), np.float32),
               risky=np.array(getattr(m, f"{view}_risky"), bool),
               spacing_error_m=np.array(getattr(m, f"{view}_spacing_error_m"), np.float64),
               velocity_error_mps=np.array(getattr(m, f"{view}_velocity_error_mps"), np.float64))
