"""Regenerate the urban_4lane scenario (MODEL 13): a 1 km, 4-lane-per-direction urban arterial where knowledge beyond
a CAV's own sensors matters.

Run from anywhere: ``python sumo_scenarios/urban_4lane/generate.py``. It writes the plain node, edge and connection
files, builds ``urban_4lane.net.xml`` with netconvert (found through ``sumolib.checkBinary``), the bus stops
(``stops.add.xml``), the RSUs (``rsus.add.xml``) and every demand file.

Geometry (network coordinates, metres): the arterial runs along y = 0 from x = 0 to x = 1000, four 4 m lanes per
direction (paper Table I: 4 lanes, lane width 4 m, 50 km/h). Side streets (one 3.5 m lane per direction, 150 m)
cross it at x = 250, 500 and 750: the middle junction has an actuated traffic light and is where side-street
traffic enters; at the outer two the arterial has priority; traffic leaves there (right turns, from lane 0) and
enters from one side street into an acceleration lane (the merges below).

What MODEL 13 asks for, with every parameter below:

* **heavy vehicles**: about 10 % of the HDVs are trucks (12 m) and articulated buses (18 m); they hide what is
  ahead of them;
* **assertive lane changing**: HDVs use SL2015 with ``lcAssertive`` 2, ``lcCooperative`` 0.3, ``lcSpeedGain`` 2,
  ``lcImpatience`` 0.5 and ``maxSpeedLat`` 1.2 m/s, and a spread of desired speeds, so cut-ins happen;
* **on-ramp merges**: in each direction, side-street traffic entering at the first junction turns into an
  acceleration lane of its own that ends 150 m later, where it merges into the right lane;
* **a bus stop in the right lane** of each direction, served by a bus line (20 s dwell);
* the signalised middle junction and the side streets.

CAVs drive straight through on lanes 1–3 (the right lane has the merges, the bus stop and the turns), so they never
need a lane change of SUMO's: every lateral motion of theirs is their own command (MODEL 7.2). CAVs and HDVs carry
the vType parameter ``isac.role``, so the scenario needs no configured CAV share.

Demand files:

* ``demand_{low,medium,high}.rou.xml``: about 60, 160 and 300 vehicles in the network at steady state;
  ``demand_high_hdv{0.2,0.5,0.8}.rou.xml``: the high density with other HDV shares of the through traffic;
* ``demand_v100.rou.xml`` / ``demand_v1000.rou.xml``: about 100 and 1000 vehicles (scaling benchmark; v1000 crawls);
* ``demand_cav{N}_hdv{M}.rou.xml``: about N CAVs and M HDVs (nominal), the axes of the paper's Fig. 2 (a-d)
  (``sweeps/fig2.yaml``);
* ``demand_calm_high.rou.xml`` (and ``_low``, ``_medium``): the previous, calm demand for comparison: passenger cars
  only, SUMO's default (polite) lane changing, no ramp or bus traffic; CAVs and HDVs drawn from one mix.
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
ACCEL_LANE_M = 150.0
"""Length of the acceleration lane after the first junction of each direction before it ends (the merge)."""
BUS_STOP_AFTER_M = 100.0
"""The bus stop lies this far after the middle junction, in the right lane, in each direction."""
BUS_DWELL_S = 20
SIM_END_S = 900.0

THROUGH_VEH_PER_H = {"low": 1300, "medium": 3300, "high": 6000, "v100": 2100, "v1000": 15000}
"""Through traffic per direction (CAVs and HDVs)."""
CAV_SHARE_OF_THROUGH = 0.5
TURN_SHARE = 0.05
"""Share of the through volume that turns right at each junction (HDVs, from lane 0)."""
SIDE_VEH_PER_H = {"low": 60, "medium": 120, "high": 180, "v100": 90, "v1000": 180}
RAMP_VEH_PER_H = {"low": 150, "medium": 300, "high": 450, "v100": 200, "v1000": 450}
HEAVY_SHARE = 0.10
"""Share of HDVs that are trucks or articulated buses (MODEL 13: about 10 %)."""
BUS_PERIOD_S = 90
V1000_MAX_SPEED_MPS = 1.0

CALM_DENSITY_VEH_PER_H = {"low": 1500, "medium": 3800, "high": 7000}
"""Per-direction volume of the calm demand (the scenario's earlier demand, kept for comparison)."""


def _edge(eid: str, a: str, b: str, lanes: int, width: float, priority: int, **extra: str) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in extra.items())
    return (f'    <edge id="{eid}" from="{a}" to="{b}" numLanes="{lanes}" width="{width}" speed="{SPEED_MPS}" '
            f'priority="{priority}" {attrs}/>')


def write_network() -> None:
    """Nodes, edges and the lane connections of the merges; netconvert builds the rest.

    The merges: side-street traffic entering the arterial at the first junction of its direction (S1 → east at J1,
    N3 → west at J3) turns into an acceleration lane of its own (lane 0 of a 5-lane edge) that ends
    ``ACCEL_LANE_M`` later, where it must merge into the right lane."""
    j1, j2, j3 = JUNCTIONS_X_M
    m_e, m_w = j1 + ACCEL_LANE_M, j3 - ACCEL_LANE_M
    nodes = {"W": (0, 0, "priority"), "E": (1000, 0, "priority"), "J1": (j1, 0, "priority"),
             "J2": (j2, 0, "traffic_light"), "J3": (j3, 0, "priority"), "ME": (m_e, 0, "priority"),
             "MW": (m_w, 0, "priority")}
    for i, x in enumerate(JUNCTIONS_X_M, start=1):
        nodes[f"N{i}"] = (x, SIDE_LEN_M, "priority")
        nodes[f"S{i}"] = (x, -SIDE_LEN_M, "priority")
    lines = ["<nodes>"] + [f'    <node id="{k}" x="{x:.0f}" y="{y:.0f}" type="{t}"/>' for k, (x, y, t) in nodes.items()]
    lines.append("</nodes>")
    (HERE / "urban_4lane.nod.xml").write_text("\n".join(lines) + "\n")
    w = LANE_WIDTH_M
    edges = ["<edges>"]
    for i in range(1, 4):
        for a, b in ((f"N{i}", f"J{i}"), (f"J{i}", f"N{i}"), (f"S{i}", f"J{i}"), (f"J{i}", f"S{i}")):
            edges.append(_edge(f"{a}{b}", a, b, 1, 3.5, 1))
    east = [("WJ1", "W", "J1", LANES), ("J1ME", "J1", "ME", LANES + 1), ("MEJ2", "ME", "J2", LANES),
            ("J2J3", "J2", "J3", LANES), ("J3E", "J3", "E", LANES)]
    west = [("EJ3", "E", "J3", LANES), ("J3MW", "J3", "MW", LANES + 1), ("MWJ2", "MW", "J2", LANES),
            ("J2J1", "J2", "J1", LANES), ("J1W", "J1", "W", LANES)]
    for eid, a, b, n in east + west:
        edges.append(_edge(eid, a, b, n, w, 3))
    edges.append("</edges>")
    (HERE / "urban_4lane.edg.xml").write_text("\n".join(edges) + "\n")
    cons = ["<connections>"]
    for up, side, acc, down, turn in (("WJ1", "S1J1", "J1ME", "MEJ2", "J1S1"), ("EJ3", "N3J3", "J3MW", "MWJ2", "J3N3")):
        cons += [f'    <connection from="{up}" to="{acc}" fromLane="{i}" toLane="{i + 1}"/>' for i in range(LANES)]
        cons.append(f'    <connection from="{up}" to="{turn}" fromLane="0" toLane="0"/>')
        cons.append(f'    <connection from="{side}" to="{acc}" fromLane="0" toLane="0"/>')
        cons += [f'    <connection from="{acc}" to="{down}" fromLane="{i + 1}" toLane="{i}"/>' for i in range(LANES)]
    cons.append("</connections>")
    (HERE / "urban_4lane.con.xml").write_text("\n".join(cons) + "\n")
    subprocess.run([sumolib.checkBinary("netconvert"), "--node-files", "urban_4lane.nod.xml",
                    "--edge-files", "urban_4lane.edg.xml", "--connection-files", "urban_4lane.con.xml",
                    "--output-file", "urban_4lane.net.xml", "--no-turnarounds", "true",
                    "--offset.disable-normalization", "true", "--tls.default-type", "actuated",
                    "--junctions.corner-detail", "5", "--no-warnings", "true"], cwd=HERE, check=True)


def write_stops() -> None:
    lines = ["<additional>"]
    for sid, edge in (("stop_east", "J2J3"), ("stop_west", "J2J1")):
        lines.append(f'    <busStop id="{sid}" lane="{edge}_0" startPos="{BUS_STOP_AFTER_M - 15:.0f}" '
                     f'endPos="{BUS_STOP_AFTER_M + 15:.0f}" friendlyPos="true"/>')
    lines.append("</additional>")
    (HERE / "stops.add.xml").write_text("\n".join(lines) + "\n")


ROLE = '        <param key="isac.role" value="{role}"/>\n'
ASSERTIVE = ('laneChangeModel="SL2015" lcAssertive="2.0" lcCooperative="0.3" lcSpeedGain="2.0" lcImpatience="0.5" '
             'lcKeepRight="0.5" maxSpeedLat="1.2"')
"""HDV lane-change parameters (MODEL 13: assertive, so that cut-ins happen)."""


def vtypes(max_speed_mps: float = 40.0) -> str:
    ms = f'maxSpeed="{max_speed_mps:g}"'
    return "\n".join([
        '    <vType id="cav" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.0" '
        f'tau="1.0" {ms} color="0,160,255">\n' + ROLE.format(role="CAV") + "    </vType>",
        '    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5" '
        f'tau="1.0" speedFactor="normc(1.0,0.12,0.8,1.3)" {ms} {ASSERTIVE} color="255,140,0">\n'
        + ROLE.format(role="HDV") + "    </vType>",
        f'    <vType id="truck" vClass="truck" length="12.0" width="2.5" accel="1.3" decel="4.0" sigma="0.5" tau="1.5" '
        f'speedFactor="normc(0.9,0.05,0.8,1.0)" {ms} {ASSERTIVE} color="120,120,120">\n' + ROLE.format(role="HDV")
        + "    </vType>",
        f'    <vType id="artbus" vClass="bus" length="18.0" width="2.55" accel="1.2" decel="4.0" sigma="0.5" tau="1.5" '
        f'speedFactor="normc(0.9,0.05,0.8,1.0)" {ms} {ASSERTIVE} color="200,60,60">\n' + ROLE.format(role="HDV")
        + "    </vType>",
        f'    <vType id="bus" vClass="bus" length="12.0" width="2.55" accel="1.2" decel="4.0" sigma="0.3" tau="1.5" '
        f'{ms} {ASSERTIVE} color="255,220,0">\n' + ROLE.format(role="HDV") + "    </vType>",
        f'    <vTypeDistribution id="hdv_mix" vTypes="hdv truck artbus" probabilities="{1 - HEAVY_SHARE:.2f} '
        f'{0.6 * HEAVY_SHARE:.3f} {0.4 * HEAVY_SHARE:.3f}"/>'])


def _flow(fid: str, vtype: str, a: str, b: str, vph: float, lane: str, extra: str = "", pos: str = "base") -> str:
    return (f'    <flow id="{fid}" type="{vtype}" begin="0" end="{SIM_END_S:.0f}" from="{a}" to="{b}" '
            f'vehsPerHour="{vph:.0f}" departLane="{lane}" departSpeed="max" departPos="{pos}"{extra}/>')


def write_demand(name: str, density: str, hdv_share: float = 1.0 - CAV_SHARE_OF_THROUGH,
                 max_speed_mps: float | None = None) -> None:
    through = THROUGH_VEH_PER_H[density]
    lines = ["<routes>", vtypes(max_speed_mps or 40.0)]
    k = 0
    dense = density == "v1000"
    for a, b, turns, ramp, side_out in (("WJ1", "J3E", ("J1S1", "J2S2", "J3S3"), ("S1J1", "J3E"), "S"),
                                        ("EJ3", "J1W", ("J3N3", "J2N2", "J1N1"), ("N3J3", "J1W"), "N")):
        starts = ([a, "J1ME", "MEJ2", "J2J3"] if a == "WJ1" else [a, "J3MW", "MWJ2", "J2J1"]) if dense else [a]
        for start in starts:
            scale = 1.0 / len(starts)
            for lane in (1, 2, 3):
                lines.append(_flow(f"f{k}_cav_{start}_l{lane}", "cav", start, b,
                                   scale * through * (1 - hdv_share) / 3, str(lane),
                                   pos="random_free" if dense else "base"))
                k += 1
            lines.append(_flow(f"f{k}_hdv_{start}", "hdv_mix", start, b, scale * through * hdv_share, "random",
                               pos="random_free" if dense else "base"))
            k += 1
        for turn in turns:
            lines.append(_flow(f"f{k}_turn_{turn}", "hdv_mix", a, turn, TURN_SHARE * through, "0"))
            k += 1
        lines.append(_flow(f"f{k}_ramp_{ramp[0]}", "hdv_mix", ramp[0], ramp[1], RAMP_VEH_PER_H[density], "0"))
        k += 1
        side = f"{side_out}2J2"
        lines.append(_flow(f"f{k}_side_{side}", "hdv_mix", side, b, SIDE_VEH_PER_H[density], "0"))
        k += 1
    for stop, a, b in (("stop_east", "WJ1", "J3E"), ("stop_west", "EJ3", "J1W")):
        lines.append(f'    <flow id="bus_{stop}" type="bus" begin="0" end="{SIM_END_S:.0f}" from="{a}" to="{b}" '
                     f'period="{BUS_PERIOD_S}" departLane="0" departSpeed="max">')
        lines.append(f'        <stop busStop="{stop}" duration="{BUS_DWELL_S}"/>')
        lines.append("    </flow>")
    lines.append("</routes>")
    (HERE / name).write_text("\n".join(lines) + "\n")


CALM_VTYPES = """    <vType id="cav" vClass="passenger" length="4.0" width="1.8" accel="2.6" decel="4.5" sigma="0.0"
           tau="1.0" maxSpeed="40" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5"
           tau="1.0" maxSpeed="40" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
"""


def write_calm_demand(name: str, density: str, hdv_share: float = 0.5) -> None:
    """The scenario's earlier demand (passenger cars, default lane changing, one CAV/HDV mix), on today's network."""
    main = CALM_DENSITY_VEH_PER_H[density]
    side = SIDE_VEH_PER_H[density]
    lines = ["<routes>", CALM_VTYPES.rstrip("\n"),
             f'    <vTypeDistribution id="mix" vTypes="cav hdv" probabilities="{1 - hdv_share:.2f} {hdv_share:.2f}"/>']
    flows = [("WJ1", "J3E", 0.85 * main), ("EJ3", "J1W", 0.85 * main)]
    for i in range(1, 4):
        flows += [("WJ1", f"J{i}S{i}", 0.05 * main), ("EJ3", f"J{i}N{i}", 0.05 * main)]
    flows += [("N2J2", "J1W", side), ("S2J2", "J3E", side)]
    for k, (a, b, vph) in enumerate(flows):
        lines.append(_flow(f"f{k}_{a}_{b}", "mix", a, b, vph, "best"))
    lines.append("</routes>")
    (HERE / name).write_text("\n".join(lines) + "\n")


def write_rsus() -> None:
    lines = ["<additional>"]
    half_road_m = LANES * LANE_WIDTH_M
    for r, x in enumerate((125.0, 375.0, 625.0, 875.0)):
        y = (half_road_m + 4.0) * (1 if r % 2 == 0 else -1)
        lines.append(f'    <poi id="rsu_{r}" type="rsu" x="{x:.1f}" y="{y:.1f}" color="255,0,0">')
        lines.append('        <param key="isac.axis_deg" value="0"/>')
        lines.append('        <param key="isac.height_m" value="15"/>')
        lines.append("    </poi>")
    lines.append("</additional>")
    (HERE / "rsus.add.xml").write_text("\n".join(lines) + "\n")


def write_config() -> None:
    (HERE / "urban_4lane.sumocfg").write_text(f"""<configuration>
    <input>
        <net-file value="urban_4lane.net.xml"/>
        <route-files value="demand_high.rou.xml"/>
        <additional-files value="rsus.add.xml,stops.add.xml"/>
    </input>
    <time>
        <begin value="0"/>
        <end value="{SIM_END_S:.0f}"/>
        <step-length value="0.1"/>
    </time>
</configuration>
""")


PAPER_FIG2_DEMANDS = (
    # (file, density, HDV share of the through traffic): about N CAVs and M HDVs in the network (nominal; the
    # turning, merging, side-street and bus traffic is HDV whatever the share). Paper Fig. 2 (a-d).
    ("demand_cav30_hdv30.rou.xml", "low", 0.5),
    ("demand_cav70_hdv30.rou.xml", "v100", 0.3),
    ("demand_cav130_hdv30.rou.xml", "medium", 30 / 160),
    ("demand_cav280_hdv30.rou.xml", "high", 30 / 310),
    ("demand_cav30_hdv70.rou.xml", "v100", 0.7),
    ("demand_cav30_hdv130.rou.xml", "medium", 130 / 160),
    ("demand_cav30_hdv280.rou.xml", "high", 280 / 310),
)


def main() -> None:
    write_network()
    write_stops()
    for density in ("low", "medium", "high"):
        write_demand(f"demand_{density}.rou.xml", density)
        write_calm_demand(f"demand_calm_{density}.rou.xml", density)
    for share in (0.2, 0.5, 0.8):
        write_demand(f"demand_high_hdv{share:.1f}.rou.xml", "high", share)
    for name, density, hdv_share in PAPER_FIG2_DEMANDS:
        write_demand(name, density, hdv_share)
    write_demand("demand_v100.rou.xml", "v100")
    write_demand("demand_v1000.rou.xml", "v1000", max_speed_mps=V1000_MAX_SPEED_MPS)
    write_rsus()
    write_config()


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog="Takes no arguments; writes next to itself."
                            ).parse_args()
    main()
