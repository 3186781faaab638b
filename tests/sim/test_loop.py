"""The co-simulation on the SUMO-free fake backend: scripted metrics, perception, deliveries, errors."""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import Nearest
from isac_cosim.config import load_config
from isac_cosim.errors import ConfigError, NumericalError
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.perception import leader_view, relative_to
from isac_cosim.sim.types import SOURCE_ISAC, Controls, Observers, RadioPlan
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.rsus import RsuSite


def rsus(*xs):
    return [RsuSite(f"rsu_{i}", np.array([x, 12.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test") for i, x in enumerate(xs)]


class Coast:
    """u = α = 0, no requests, no radio."""

    name = "coast"

    def reset(self, seed):
        pass

    def long_term(self, view):
        n = view.cav_rows.size
        return Controls(np.zeros(n), np.zeros(n))

    def requests(self, view):
        return np.zeros(view.candidates.rows.shape, bool)

    def radio_plan(self, view, requests):
        n = view.snapshot.n_vehicles
        return RadioPlan(np.zeros(n, np.int64), np.zeros(n))


def test_scripted_metrics_equal_hand_computed_values():
    """CAV at 15 m/s, HDV ahead at 10 m/s, 50.5 m gap (HDV rear at 54.5 m, CAV front at 4 m):
    Δq(τ, t) = 50.5 − 5(τΔ + tδ); Ξ = Δq/5; Ξ_th = 1 + 15/3 = 6 s; 40 long-term slots × T = 10."""
    cfg = load_config(None, ["radio.n_resource_units=8"])
    vehicles = [FakeVehicle("hdv", False, x_m=54.5, speed_mps=10.0, length_m=4.5, speed_profile=lambda t: 10.0),
                FakeVehicle("cav", True, x_m=0.0, speed_mps=15.0, length_m=4.0)]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), rsus(100.0), cfg, Coast())
    sim.start()
    m = sim.run(4.0)
    taus = np.arange(40)[:, None] * 0.1 + np.arange(10)[None, :] * 0.01
    gap = 50.5 - 5.0 * taus
    ttc = gap / 5.0
    assert m["instances"] == 400 and m["closing_instances"] == 400
    assert m["cr_ratio"] == pytest.approx(np.mean(ttc < 6.0))
    assert m["ttc_mean_s"] == pytest.approx(ttc.mean(), rel=1e-6)
    assert m["ttc_p05_s"] == pytest.approx(np.percentile(ttc, 5), rel=1e-6)
    assert m["tet_s_per_veh_h"] == pytest.approx(np.sum(ttc < 6.0) * 0.01 / (400 * 0.01 / 3600))
    assert m["velocity_error_mean_mps"] == pytest.approx(5.0)
    assert m["vehicles_seen"] == 2 and m["cavs_seen"] == 1 and m["sim_seconds"] == pytest.approx(4.0)


def far_pair(cfg):
    vehicles = [FakeVehicle("hdv", False, x_m=175.0, speed_mps=10.0, speed_profile=lambda t: 10.0),
                FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0)]
    return CoSimulation(FakeBackend(vehicles, road_m=10_000), rsus(60.0, 180.0), cfg, Nearest(cfg))


def leader_source(sim):
    """What the CAVs believe about their predecessors now (their tracks; the loop's leader view of this snapshot)."""
    snap = sim.snapshot
    rows = np.flatnonzero(snap.is_cav)
    known = sim.perception.known(snap, rows, sim.registry.indices(snap.ids.tolist()))
    obs = Observers.of(snap, rows, np.zeros(rows.size))
    return leader_view(known, relative_to(known, obs), obs, rows.size)


def test_hdv_beyond_sensor_range_is_known_only_after_a_delivered_report():
    cfg = load_config(None, ["radio.n_resource_units=8", "perception.share_range_m=200"])
    sim = far_pair(cfg)
    sim.start()
    before = leader_source(sim)
    assert np.isnan(before.gap_m[0]), "171 m ahead: beyond the 150 m on-board range"
    sim.run(0.5)
    after = leader_source(sim)
    assert sim.stats.hdv_estimates_delivered > 0
    assert after.source[0] & SOURCE_ISAC
    assert np.isfinite(after.gap_m[0]) and np.isfinite(after.gap_var_m2[0]), "the leader is known now"
    truth = sim.snapshot.gap_m[np.flatnonzero(sim.snapshot.is_cav)[0]]
    assert 150.0 < truth < 200.0, "still beyond the on-board range: the estimate comes from the report"
    assert abs(after.gap_m[0] - truth) < 5 * np.sqrt(after.gap_var_m2[0]) + 1.0


def test_delivery_fails_when_the_rate_cannot_carry_the_items():
    cfg = load_config(None, ["radio.n_resource_units=8", "perception.share_range_m=200", "radio.bsm_bytes=10000000"])
    sim = far_pair(cfg)
    sim.start()
    m = sim.run(0.5)
    assert m["items_requested"] > 0 and m["items_delivered"] == 0 and m["rate_outage"] == 1.0
    assert np.isnan(leader_source(sim).gap_m[0]), "nothing delivered, still unknown"


class NanPolicy(Coast):
    def long_term(self, view):
        n = view.cav_rows.size
        return Controls(np.full(n, np.nan), np.zeros(n))


def test_nan_is_caught_with_vehicle_id_and_time():
    cfg = load_config(None, ["radio.n_resource_units=8"])
    vehicles = [FakeVehicle("hdv", False, x_m=50.0), FakeVehicle("cav_7", True)]
    sim = CoSimulation(FakeBackend(vehicles), rsus(50.0), cfg, NanPolicy())
    sim.start()
    with pytest.raises(NumericalError, match=r"vehicle 'cav_7' at t = 0.000 s: policy coast returned a non-finite"):
        sim.step()
    bad = [FakeVehicle("h_bad", False, x_m=50.0, speed_profile=lambda t: np.nan), FakeVehicle("c", True)]
    sim = CoSimulation(FakeBackend(bad), rsus(50.0), cfg, Coast())
    sim.start()
    with pytest.raises(NumericalError, match=r"vehicle 'h_bad' at t = 0.100 s: non-finite"):
        sim.step()


@pytest.mark.parametrize("override, key", [("voi.threshold_bits=-0.5", "voi.threshold_bits"),
                                           ("time.short_slots=0", "time.short_slots"),
                                           ("radio.cluster_size=0", "radio.cluster_size")])
def test_bad_values_rejected_at_config_time(override, key):
    with pytest.raises(ConfigError, match=key):
        load_config(None, [override])


def test_other_traffic_is_counted_apart_from_cavs_and_hdvs():
    """A bicycle is not a road vehicle (traffic/roles.py): neither CAV nor HDV, counted as other traffic."""
    cfg = load_config(None, ["radio.n_resource_units=8"])
    vehicles = [FakeVehicle("cav", True, x_m=0.0), FakeVehicle("car", False, x_m=40.0, speed_profile=lambda t: 10.0),
                FakeVehicle("bike", False, lane=1, x_m=20.0, speed_mps=5.0, vclass="bicycle",
                            speed_profile=lambda t: 5.0)]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), rsus(100.0), cfg, Coast())
    sim.start()
    m = sim.run(1.0)
    assert (m["vehicles_seen"], m["cavs_seen"], m["hdvs_seen"], m["others_seen"]) == (3, 1, 1, 1)
    assert (m["vehicles_mean"], m["cavs_mean"], m["hdvs_mean"]) == pytest.approx((3.0, 1.0, 1.0))
    assert m["cav_speed_mean_mps"] == pytest.approx(10.0), "the coasting CAV keeps its 10 m/s"
