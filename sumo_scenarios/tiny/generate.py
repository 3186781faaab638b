"""Regenerate the tiny CI scenario: one 300 m, two-lane, one-way road, 16 vehicles, two RSUs, 30 s.

Run from anywhere: ``python sumo_scenarios/tiny/generate.py``. It writes the plain node/edge files, builds
``tiny.net.xml`` with netconvert (through ``sumolib.checkBinary``) and writes ``tiny.rou.xml``, ``rsus.add.xml``
and ``tiny.sumocfg``. Vehicles alternate between the vTypes ``cav`` and ``hdv`` (vType parameter
``isac.role``) and depart in pairs on alternating lanes, so both lanes mix CAVs and HDVs; the first HDV is slow,
so followers close in on it and the safety metrics have something to measure.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import sumolib

HERE = Path(__file__).resolve().parent
LENGTH_M = 300.0
LANE_WIDTH_M = 3.5
N_VEHICLES = 16


def main() -> None:
    (HERE / "tiny.nod.xml").write_text(
        '<nodes>\n    <node id="A" x="0" y="0" type="priority"/>\n'
        f'    <node id="B" x="{LENGTH_M:.0f}" y="0" type="priority"/>\n</nodes>\n')
    (HERE / "tiny.edg.xml").write_text(
        f'<edges>\n    <edge id="AB" from="A" to="B" numLanes="2" width="{LANE_WIDTH_M}" speed="13.89" '
        'spreadType="center"/>\n</edges>\n')
    subprocess.run([sumolib.checkBinary("netconvert"), "--node-files", "tiny.nod.xml", "--edge-files",
                    "tiny.edg.xml", "--output-file", "tiny.net.xml", "--offset.disable-normalization", "true",
                    "--no-warnings", "true"], cwd=HERE, check=True)
    lines = ['<routes>',
             '    <vType id="cav" length="4.0" accel="2.6" decel="4.5" sigma="0.0" tau="1.0" color="0,160,255">',
             '        <param key="isac.role" value="CAV"/>', '    </vType>',
             '    <vType id="hdv" length="4.5" accel="2.6" decel="4.5" sigma="0.5" tau="1.0" color="255,140,0">',
             '        <param key="isac.role" value="HDV"/>', '    </vType>',
             '    <vType id="hdv_slow" length="4.5" accel="1.5" decel="4.5" sigma="0.5" maxSpeed="6" '
             'color="255,80,0">',
             '        <param key="isac.role" value="HDV"/>', '    </vType>',
             '    <route id="r" edges="AB"/>']
    for i in range(N_VEHICLES):
        vtype = "hdv_slow" if i == 0 else ("cav" if i % 2 else "hdv")
        lines.append(f'    <vehicle id="v{i:02d}" type="{vtype}" route="r" depart="{1.0 * i:.1f}" '
                     f'departLane="{(i // 2) % 2}" departSpeed="{6 if i == 0 else 12}"/>')
    lines.append('</routes>')
    (HERE / "tiny.rou.xml").write_text("\n".join(lines) + "\n")
    (HERE / "rsus.add.xml").write_text(
        '<additional>\n'
        '    <poi id="rsu_0" type="rsu" x="75" y="8" color="255,0,0">\n'
        '        <param key="isac.axis_deg" value="0"/>\n        <param key="isac.height_m" value="15"/>\n'
        '    </poi>\n'
        '    <poi id="rsu_1" type="rsu" x="225" y="-8" color="255,0,0">\n'
        '        <param key="isac.axis_deg" value="0"/>\n        <param key="isac.height_m" value="15"/>\n'
        '    </poi>\n</additional>\n')
    (HERE / "tiny.sumocfg").write_text("""<configuration>
    <input>
        <net-file value="tiny.net.xml"/>
        <route-files value="tiny.rou.xml"/>
        <additional-files value="rsus.add.xml"/>
    </input>
    <time>
        <begin value="0"/>
        <end value="30"/>
        <step-length value="0.1"/>
    </time>
</configuration>
""")


if __name__ == "__main__":
    main()
