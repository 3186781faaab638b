"""Regenerate the urban_4lane scenario: a 1 km, 4-lane-per-direction urban arterial with three junctions.

Run from anywhere: ``python sumo_scenarios/urban_4lane/generate.py``. It writes the plain node/edge files,
builds ``urban_4lane.net.xml`` with netconvert (found through ``sumolib.checkBinary``), and writes the demand
files: ``demand_{low,medium,high}.rou.xml`` (HDV share 0.5; about 60, 160 and 310 vehicles in the network at
steady state), ``demand_high_hdv{0.2,0.5,0.8}.rou.xml``, and for the scaling benchmark ``demand_v100.rou.xml``
(about 100 vehicles) and ``demand_v1000.rou.xml`` (about 1000, dense crawling traffic).
Every demand uses flows with a vTypeDistribution of the vTypes ``cav`` and ``hdv``, which carry the vType
parameter ``isac.role`` (CAV / HDV), so the scenario needs no configured CAV share.

Geometry (network coordinates, metres): the arterial runs along y = 0 from x = 0 to x = 1000, four 4 m lanes per
direction (paper Table I: 4 lanes, lane width 4 m, speed limit 50 km/h). Side streets (one 3.5 m lane per
direction, 150 m long) cross it at x = 250, 500 and 750. The middle junction has an actuated traffic light and is where side-street
traffic enters; at the outer two the arterial has priority and traffic only leaves. All turns are right turns
(no left turns across eight lanes). Four RSUs (``rsus.add.xml``, POIs of type ``rsu``) stand at x = 125, 375, 625, 875,
alternating between the north and south kerbs, 15 m high, their ULA axes along the road.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import sumolib

HERE = Path(__file__).resolve().parent
LANES = 4
LANE_WIDTH_M = 4.0
SPEED_MPS = 13.89
JUNCTIONS_X_M = (250.0, 500.0, 750.0)
SIDE_LEN_M = 150.0
SIM_END_S = 900.0

# total vehicles per hour entering per arterial direction, by density
DENSITY_VEH_PER_H = {"low": 1500, "medium": 3800, "high": 7000, "v100": 2400, "v1000": 16000}
SIDE_VEH_PER_H = {"low": 60, "medium": 120, "high": 180, "v100": 90, "v1000": 180}
V1000_MAX_SPEED_MPS = 1.0
"""The ~1000-vehicle benchmark demand crawls at this speed; its flows enter on every arterial edge at random
positions, so the network fills within a minute (dense, slow traffic packs the arterial)."""


def write_network() -> None:
    nodes = ['<nodes>', '    <node id="W" x="0" y="0" type="priority"/>',
             '    <node id="E" x="1000" y="0" type="priority"/>']
    edges = ['<edges>']
    xs = ["W"] + [f"J{i}" for i in range(1, 4)] + ["E"]
    for i, x in enumerate(JUNCTIONS_X_M, start=1):
        kind = "traffic_light" if i == 2 else "priority"
        nodes.append(f'    <node id="J{i}" x="{x:.0f}" y="0" type="{kind}"/>')
        nodes.append(f'    <node id="N{i}" x="{x:.0f}" y="{SIDE_LEN_M:.0f}" type="priority"/>')
        nodes.append(f'    <node id="S{i}" x="{x:.0f}" y="{-SIDE_LEN_M:.0f}" type="priority"/>')
        for a, b in ((f"N{i}", f"J{i}"), (f"J{i}", f"N{i}"), (f"S{i}", f"J{i}"), (f"J{i}", f"S{i}")):
            edges.append(f'    <edge id="{a}{b}" from="{a}" to="{b}" numLanes="1" width="3.5" '
                         f'speed="{SPEED_MPS}" priority="1"/>')
    for a, b in zip(xs[:-1], xs[1:]):
        for u, v in ((a, b), (b, a)):
            edges.append(f'    <edge id="{u}{v}" from="{u}" to="{v}" numLanes="{LANES}" width="{LANE_WIDTH_M}" '
                         f'speed="{SPEED_MPS}" priority="3"/>')
    nodes.append('</nodes>')
    edges.append('</edges>')
    (HERE / "urban_4lane.nod.xml").write_text("\n".join(nodes) + "\n")
    (HERE / "urban_4lane.edg.xml").write_text("\n".join(edges) + "\n")
    subprocess.run([sumolib.checkBinary("netconvert"), "--node-files", "urban_4lane.nod.xml",
                    "--edge-files", "urban_4lane.edg.xml", "--output-file", "urban_4lane.net.xml",
                    "--no-turnarounds", "true", "--offset.disable-normalization", "true", "--tls.default-type", "actuated",
                    "--junctions.corner-detail", "5", "--no-warnings", "true"],
                   cwd=HERE, check=True)


VTYPES = """    <vType id="cav" vClass="passenger" length="4.0" width="1.8" accel="2.6" decel="4.5" sigma="0.0"
           tau="1.0" maxSpeed="40" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5"
           tau="1.0" maxSpeed="40" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
"""


def write_demand(name: str, density: str, hdv_share: float, max_speed_mps: float | None = None) -> None:
    main = DENSITY_VEH_PER_H[density]
    side = SIDE_VEH_PER_H[density]
    vtypes = VTYPES if max_speed_mps is None else VTYPES.replace('maxSpeed="40"', f'maxSpeed="{max_speed_mps:g}"')
    lines = ['<routes>', vtypes.rstrip("\n"),
             f'    <vTypeDistribution id="mix" vTypes="cav hdv" probabilities="{1 - hdv_share:.2f} {hdv_share:.2f}"/>']
    flows = [("WJ1", "J3E", 0.85 * main), ("EJ3", "J1W", 0.85 * main)]
    for i in range(1, 4):
        flows += [("WJ1", f"J{i}S{i}", 0.05 * main), ("EJ3", f"J{i}N{i}", 0.05 * main),
                  ] + ([(f"N{i}J{i}", "J1W", side), (f"S{i}J{i}", "J3E", side)] if i == 2 else [])
    if density == "v1000":
        east, west = ["WJ1", "J1J2", "J2J3", "J3E"], ["EJ3", "J3J2", "J2J1", "J1W"]
        flows = [(e, "J3E", main / 4) for e in east] + [(e, "J1W", main / 4) for e in west]
    for k, (a, b, vph) in enumerate(flows):
        lines.append(f'    <flow id="f{k}_{a}_{b}" type="mix" begin="0" end="{SIM_END_S:.0f}" from="{a}" to="{b}" '
                     f'vehsPerHour="{vph:.0f}" departLane="{"random" if density == "v1000" else "best"}" departSpeed="max" '
                     f'departPos="{"random_free" if density == "v1000" else "base"}"/>')
    lines.append('</routes>')
    (HERE / name).write_text("\n".join(lines) + "\n")


def write_rsus() -> None:
    lines = ['<additional>']
    half_road_m = LANES * LANE_WIDTH_M
    for r, x in enumerate((125.0, 375.0, 625.0, 875.0)):
        y = (half_road_m + 4.0) * (1 if r % 2 == 0 else -1)
        lines.append(f'    <poi id="rsu_{r}" type="rsu" x="{x:.1f}" y="{y:.1f}" color="255,0,0">')
        lines.append('        <param key="isac.axis_deg" value="0"/>')
        lines.append('        <param key="isac.height_m" value="15"/>')
        lines.append('    </poi>')
    lines.append('</additional>')
    (HERE / "rsus.add.xml").write_text("\n".join(lines) + "\n")


def write_config() -> None:
    (HERE / "urban_4lane.sumocfg").write_text(f"""<configuration>
    <input>
        <net-file value="urban_4lane.net.xml"/>
        <route-files value="demand_high.rou.xml"/>
        <additional-files value="rsus.add.xml"/>
    </input>
    <time>
        <begin value="0"/>
        <end value="{SIM_END_S:.0f}"/>
        <step-length value="0.1"/>
    </time>
</configuration>
""")


def main() -> None:
    write_network()
    for density in DENSITY_VEH_PER_H:
        write_demand(f"demand_{density}.rou.xml", density, 0.5)
    for share in (0.2, 0.5, 0.8):
        write_demand(f"demand_high_hdv{share:.1f}.rou.xml", "high", share)
    write_demand("demand_v100.rou.xml", "v100", 0.5)
    write_demand("demand_v1000.rou.xml", "v1000", 0.5, max_speed_mps=V1000_MAX_SPEED_MPS)
    write_rsus()
    write_config()


if __name__ == "__main__":
    main()
