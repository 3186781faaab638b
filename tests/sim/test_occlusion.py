"""On-board perception (MODEL 7.3, 10): field of view, occlusion, the visible-fraction threshold, confirmation and
noise, on hand-made scenes, and the compiled sweep against a plain reference (dense bearing sampling)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.sim.perception import occlusion
from isac_cosim.sim.perception.occlusion import visible_fractions
from isac_cosim.sim.perception.onboard import OnboardSensors
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle

CFG = load_config().perception
FOV = dict(fov_long_rad=math.radians(CFG.fov_long_half_deg), range_long_m=CFG.range_long_m,
           fov_short_rad=math.radians(CFG.fov_short_half_deg), range_short_m=CFG.range_short_m)


def rectangles_view(view_xy, view_heading, xy, heading, length, width, **fov):
    """One viewer: visible fraction and range of every other rectangle."""
    n = xy.shape[0]
    offsets = np.array([0, n])
    return visible_fractions(offsets, np.arange(n), np.asarray(view_xy, float)[None], np.array([view_heading]),
                             np.asarray(xy, float), np.asarray(heading, float), np.asarray(length, float),
                             np.asarray(width, float), **(fov or FOV))


def reference_fraction(view_xy, view_heading, xy, heading, length, width, j, samples=20001, **fov):
    """Plain reference of the MODEL 7.3 definition: sample the bearings of rectangle j; a bearing counts when it is in
    the field of view at j's range and no nearer rectangle (by range to its nearest point) spans it."""
    fov = fov or FOV
    vx, vy = view_xy
    ch, sh = math.cos(view_heading), math.sin(view_heading)

    def interval_and_range(k):
        c, s = math.cos(heading[k]), math.sin(heading[k])
        angles = []
        for a in (-1, 1):
            for b in (-1, 1):
                px = xy[k][0] + a * length[k] / 2 * c - b * width[k] / 2 * s - vx
                py = xy[k][1] + a * length[k] / 2 * s + b * width[k] / 2 * c - vy
                angles.append(math.atan2(ch * py - sh * px, ch * px + sh * py))
        dx, dy = vx - xy[k][0], vy - xy[k][1]
        lx, ly = dx * c + dy * s, -dx * s + dy * c
        rng = math.hypot(max(abs(lx) - length[k] / 2, 0), max(abs(ly) - width[k] / 2, 0))
        return min(angles), max(angles), rng

    spans = [interval_and_range(k) for k in range(len(xy))]
    lo, hi, rng = spans[j]
    if hi - lo >= math.pi:
        return 0.0  # behind the viewpoint
    if rng <= fov["range_short_m"] and rng <= fov["range_long_m"]:
        limit = max(fov["fov_short_rad"], fov["fov_long_rad"])
    elif rng <= fov["range_short_m"]:
        limit = fov["fov_short_rad"]
    elif rng <= fov["range_long_m"]:
        limit = fov["fov_long_rad"]
    else:
        return 0.0
    theta = np.linspace(lo, hi, samples)
    ok = np.abs(theta) <= limit
    for k, (lo_k, hi_k, rng_k) in enumerate(spans):
        if k != j and rng_k < rng and hi_k - lo_k < math.pi:
            ok &= ~((theta >= lo_k) & (theta <= hi_k))
    return float(ok.mean())


def car(x, y, heading=0.0, length=4.5, width=1.8):
    return (x, y, heading, length, width)


def scene(*cars):
    a = np.array(cars, float)
    return a[:, :2], a[:, 2], a[:, 3], a[:, 4]


def test_a_target_outside_the_field_of_view_is_not_seen():
    """Viewpoint at the origin looking along +x: ahead at 100 m inside ±10°; at 100 m but 30° off (outside the long
    sector, beyond the short one's 40 m); behind; beside (90°); at 30 m and 40° off (inside the short sector)."""
    xy, h, length, width = scene(car(100, 0), car(100 * math.cos(0.52), 100 * math.sin(0.52)), car(-20, 0),
                                 car(0, 8), car(30 * math.cos(0.7), 30 * math.sin(0.7)))
    fraction, _ = rectangles_view((0, 0), 0.0, xy, h, length, width)
    assert fraction[0] == pytest.approx(1.0)
    assert fraction[1] == 0.0 and fraction[2] == 0.0 and fraction[3] == 0.0
    assert fraction[4] == pytest.approx(1.0)


def test_a_car_behind_a_truck_is_hidden_and_a_car_beside_it_is_not():
    truck = car(25, 0, length=16.0, width=2.6)
    hidden = car(50, 0)
    beside = car(50, 3.5)
    xy, h, length, width = scene(truck, hidden, beside)
    fraction, rng = rectangles_view((0, 0), 0.0, xy, h, length, width)
    assert fraction[0] == pytest.approx(1.0) and fraction[1] == 0.0
    assert fraction[2] > 0.3
    assert rng[0] == pytest.approx(25 - 8.0)


@pytest.mark.parametrize("offset_m, visible", [(1.45, False), (1.6, True), (1.9, True)])
def test_a_half_hidden_target_is_seen_iff_its_visible_fraction_reaches_the_threshold(offset_m, visible):
    """A car at 60 m partly behind another at 30 m, shifted sideways: its visible fraction crosses 30 %."""
    xy, h, length, width = scene(car(30, 0), car(60, offset_m))
    fraction, _ = rectangles_view((0, 0), 0.0, xy, h, length, width)
    ref = reference_fraction((0, 0), 0.0, xy, h, length, width, 1)
    assert fraction[1] == pytest.approx(ref, abs=2e-3)
    assert 0.1 < fraction[1] < 0.6
    assert (fraction[1] >= CFG.visible_fraction) == visible


WIDE = dict(FOV, fov_short_rad=math.radians(150.0))
"""A short-range sector reaching behind the viewpoint (the sweep's shortcut for targets behind is then off)."""


@pytest.mark.parametrize("fov", [FOV, WIDE], ids=["default", "wide"])
@pytest.mark.parametrize("seed", range(6))
def test_the_sweep_equals_the_plain_reference_on_random_traffic(seed, fov):
    rng = np.random.default_rng(seed)
    n = 40
    lanes = rng.integers(-2, 3, n) * 3.5
    xy = np.stack([rng.uniform(-30, 160, n), lanes + rng.normal(0, 0.3, n)], axis=1)
    heading = rng.normal(0, 0.05, n) + np.where(rng.random(n) < 0.1, np.pi, 0.0)
    length = np.where(rng.random(n) < 0.15, rng.uniform(10, 18, n), rng.uniform(3.8, 5.0, n))
    width = np.where(length > 9, 2.6, 1.8)
    keep = (np.abs(xy[:, 0]) > 4) | (np.abs(xy[:, 1]) > 2.5)
    xy, heading, length, width = xy[keep], heading[keep], length[keep], width[keep]
    fraction, range_m = rectangles_view((0, 0), 0.02, xy, heading, length, width, **fov)
    for j in range(xy.shape[0]):
        ref = reference_fraction((0, 0), 0.02, xy, heading, length, width, j, samples=4001, **fov)
        assert fraction[j] == pytest.approx(ref, abs=3e-3), j
    c, s = np.cos(heading), np.sin(heading)
    lx, ly = -xy[:, 0] * c - xy[:, 1] * s, xy[:, 0] * s - xy[:, 1] * c
    np.testing.assert_allclose(range_m, np.hypot(np.maximum(np.abs(lx) - length / 2, 0),
                                                 np.maximum(np.abs(ly) - width / 2, 0)), atol=1e-9)



def test_a_disk_beside_the_wedge_holds_a_rectangle_whose_bearings_miss_it():
    """The sweep's cheap skip (``_disk_misses_wedge``) is exact: wherever it holds, the four-corner interval of
    ``_rect_view`` either crosses ±π or lies wholly on one side of the wedge; and it does hold for most rectangles
    beside a narrow sector."""
    rng = np.random.default_rng(3)
    held = 0
    for half in (math.radians(10.0), math.radians(50.0)):
        for _ in range(20000):
            tx, ty = rng.uniform(-40, 160), rng.uniform(-60, 60)
            th = rng.uniform(-np.pi, np.pi)
            hl, hw = rng.uniform(1.5, 9.0), rng.uniform(0.8, 1.3)
            if not occlusion._disk_misses_wedge(tx, ty, math.hypot(hl, hw), math.cos(half), math.sin(half)):
                continue
            held += 1
            lo, hi, _, ok = occlusion._rect_view(0.0, 0.0, 1.0, 0.0, tx, ty, math.cos(th), math.sin(th), hl, hw)
            assert not ok or lo >= half or hi <= -half
    assert held > 10000

def fake_scene(vehicles, cfg_overrides=()):
    cfg = load_config(None, list(cfg_overrides)).perception
    backend = FakeBackend(vehicles, road_m=10_000, n_lanes=3, lane_width_m=3.5)
    snap = backend.start()
    return backend, snap, OnboardSensors(cfg, np.random.default_rng(0)), cfg


def test_a_new_target_is_reported_after_the_confirmation_delay():
    backend, snap, sensors, cfg = fake_scene([FakeVehicle("cav", True, x_m=0.0),
                                              FakeVehicle("a", False, x_m=40.0, speed_profile=lambda t: 10.0)])
    index = np.arange(snap.n_vehicles)
    rows = np.flatnonzero(snap.is_cav)
    first = sensors.measure(snap, rows, index)
    assert first.target.size == 0, "visible once: not yet confirmed"
    snap = backend.step()
    second = sensors.measure(snap, np.flatnonzero(snap.is_cav), np.arange(snap.n_vehicles))
    assert snap.ids[second.target].tolist() == ["a"], f"confirmed after {cfg.confirm_slots} slots"


def test_measured_noise_matches_its_sigma():
    """Many CAVs, each with cars ahead: position errors have σ = 0.2 + 0.005·r per axis, velocity errors 0.1 m/s."""
    vehicles = []
    for i in range(200):
        vehicles.append(FakeVehicle(f"c{i}", True, x_m=100.0 * i, lane=i % 3))
        vehicles.append(FakeVehicle(f"h{i}", False, x_m=100.0 * i + 30.0, lane=i % 3, speed_profile=lambda t: 10.0))
    backend, snap, sensors, cfg = fake_scene(vehicles)
    errors, verr = [], []
    for _ in range(6):
        rows = np.flatnonzero(snap.is_cav)
        m = sensors.measure(snap, rows, np.arange(snap.n_vehicles))
        errors.append((m.z[:, :2] - snap.pos_m[m.target, :2]) / m.sigma_pos_m[:, None])
        verr.append(m.z[:, 2:] - snap.velocity_mps[m.target, :2])
        np.testing.assert_allclose(m.sigma_pos_m, cfg.sigma_pos_base_m + cfg.sigma_pos_per_m * m.range_m)
        snap = backend.step()
    e, v = np.concatenate(errors), np.concatenate(verr)
    assert e.shape[0] > 500
    np.testing.assert_allclose(e.std(axis=0), 1.0, atol=0.06)
    np.testing.assert_allclose(e.mean(axis=0), 0.0, atol=0.08)
    np.testing.assert_allclose(v.std(axis=0), cfg.sigma_speed_mps, rtol=0.08)


@pytest.mark.parametrize("key, value", [("perception.fov_long_half_deg", 0), ("perception.fov_short_half_deg", 200),
                                        ("perception.visible_fraction", 0), ("perception.visible_fraction", 1.5),
                                        ("perception.range_long_m", -5), ("perception.sigma_pos_base_m", -1),
                                        ("perception.confirm_slots", 0)])
def test_bad_perception_keys_are_rejected_naming_the_key(key, value):
    from isac_cosim.errors import ConfigError

    with pytest.raises(ConfigError, match=key):
        load_config(None, [f"{key}={value}"])
