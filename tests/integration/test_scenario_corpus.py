"""`isac-cosim run` on the kinds of scenario people have (issue 13), each built here with SUMO's own tools.

Every scenario is generated at test time into ``tmp_path``: networks by netgenerate or netconvert, demand by
randomTrips.py and duarouter from the installed eclipse-sumo, or as short XML written below. Each runs through the
CLI for a few simulated seconds and either writes its run directory or stops with one line and exit code 2.
"""

from __future__ import annotations

import gzip
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import sumo
import sumolib

from isac_cosim.cli import main

pytestmark = pytest.mark.sumo

SUMO_TOOLS = Path(sumo.__file__).resolve().parent / "tools"


def run_cli(capsys, *args: str) -> tuple[int, str]:
    """Run ``isac-cosim ARGS`` in this process; returns (exit code, stderr)."""
    return run_cli_out(capsys, *args)[::2]


def run_cli_out(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``isac-cosim ARGS`` in this process; returns (exit code, stdout, stderr)."""
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def isac_run(capsys, cfg: Path, out: Path, *extra: str, duration: float = 6.0) -> tuple[int, str]:
    return run_cli(capsys, "run", str(cfg), "--duration", f"{duration:g}", "--out", str(out), "--quiet", *extra)


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def netgenerate_grid(net: Path, *, lanes: int = 2, number: int = 3, length_m: float = 200.0) -> Path:
    subprocess.run([sumolib.checkBinary("netgenerate"), "--grid", "--grid.number", str(number), "--grid.length",
                    str(length_m), "--default.lanenumber", str(lanes), "--no-turnarounds", "true",
                    "--output-file", str(net)], check=True, capture_output=True)
    return net


def random_trips(net: Path, out: Path, *args: str) -> Path:
    subprocess.run([sys.executable, str(SUMO_TOOLS / "randomTrips.py"), "-n", str(net), "-o", str(out),
                    "--seed", "7", *args], check=True, capture_output=True, cwd=out.parent)
    return out


def sumocfg(path: Path, body: str, *, end_s: float = 60.0, step_s: float = 0.1, extra: str = "") -> Path:
    path.write_text(f"<configuration><input>{body}</input><time><begin value=\"0\"/><end value=\"{end_s:g}\"/>"
                    f"<step-length value=\"{step_s:g}\"/></time>{extra}</configuration>")
    return path


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("isac-cosim: error: "), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# ---------------------------------------------------------------------------------------- empty network
LATE_DEMAND = """<routes>
    <vType id="car" vClass="passenger" length="4.5" maxSpeed="14"/>
    <vehicle id="a" type="car" depart="3"><route edges="{e}"/></vehicle>
    <vehicle id="b" type="car" depart="4"><route edges="{e}"/></vehicle>
    <vehicle id="c" type="car" depart="5"><route edges="{e}"/></vehicle>
    <vehicle id="d" type="car" depart="14"><route edges="{e}"/></vehicle>
</routes>"""


def late_scenario(tmp_path: Path) -> Path:
    """Empty until t = 3 s; three cars on one 100 m edge (gone by about 11 s), a quiet network, a fourth car at
    14 s (gone by about 20 s), then empty again."""
    net = netgenerate_grid(tmp_path / "grid.net.xml", length_m=100.0)
    edge = next(e.getID() for e in sumolib.net.readNet(str(net)).getEdges() if e.getLaneNumber() == 2)
    (tmp_path / "late.rou.xml").write_text(LATE_DEMAND.format(e=edge))
    return sumocfg(tmp_path / "late.sumocfg", '<net-file value="grid.net.xml"/><route-files value="late.rou.xml"/>',
                   step_s=0.5)


def comparable(metrics: dict) -> dict:
    """Metrics without the run's timing, with NaN and None alike (undefined)."""
    drop = {"wall_seconds", "sim_seconds", "interrupted"}
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()
            if k not in drop}


def test_network_empty_at_start_quiet_and_after_everyone_left_keeps_running_and_replays(tmp_path, capsys):
    cfg = late_scenario(tmp_path)
    long_run, short_run = tmp_path / "long", tmp_path / "short"
    code, err = isac_run(capsys, cfg, long_run, "--policy", "nearest", duration=25.0)
    assert code == 0, err
    metrics = read_json(long_run / "metrics.json")
    assert metrics["sim_seconds"] == pytest.approx(25.0), "empty slots are recorded up to the requested duration"
    assert metrics["vehicles_seen"] == 4
    code, err = isac_run(capsys, cfg, short_run, "--policy", "nearest", "--no-record", duration=22.0)
    assert code == 0, err
    short = read_json(short_run / "metrics.json")
    assert short["sum_rate_mbps"] * 22.0 == pytest.approx(metrics["sum_rate_mbps"] * 25.0), \
        "the sum rate is a time average over all slots: an empty slot counts zero"
    means = ("sum_rate_mbps", "vehicles_mean", "cavs_mean", "hdvs_mean")  # time averages over all slots
    for key in means[1:]:
        assert short[key] * 22.0 == pytest.approx(metrics[key] * 25.0), key
    assert comparable({**short, **dict.fromkeys(means, 0)}) == comparable({**metrics, **dict.fromkeys(means, 0)}), \
        "slots after the last vehicle left change no other metric"
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for k, v in metrics.items()
               if k in ("ttc_p05_s", "tet_s_per_veh_h", "delivery_ratio", "collisions", "crb_theta_mean_rad2")), \
        metrics
    code, out, err = run_cli_out(capsys, "replay", str(long_run), "--json")
    assert code == 0, err
    replayed = json.loads(out)
    assert comparable(replayed) == comparable(metrics)
    assert replayed["sim_seconds"] == pytest.approx(metrics["sim_seconds"])


# ---------------------------------------------------------------------------------------- gzip
def test_gzipped_network_routes_and_additional_files(tmp_path, capsys):
    net = netgenerate_grid(tmp_path / "grid.net.xml.gz")
    assert net.read_bytes()[:2] == b"\x1f\x8b", "netgenerate compresses a .gz output"
    trips = random_trips(net, tmp_path / "trips.rou.xml", "-e", "20", "-p", "1")
    (tmp_path / "trips.rou.xml.gz").write_bytes(gzip.compress(trips.read_bytes()))
    trips.unlink()
    (tmp_path / "rsus.add.xml.gz").write_bytes(gzip.compress(
        b'<additional><poi id="mast" type="rsu" x="200" y="-12" color="red">'
        b'<param key="isac.axis_deg" value="0"/></poi></additional>'))
    cfg = sumocfg(tmp_path / "gz.sumocfg", '<net-file value="grid.net.xml.gz"/>'
                  '<route-files value="trips.rou.xml.gz"/><additional-files value="rsus.add.xml.gz"/>')
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record")
    assert code == 0, err
    metrics = read_json(tmp_path / "out" / "metrics.json")
    assert metrics["vehicles_seen"] > 0 and metrics["rsus"] == 1, "the RSU comes from the gzipped additional file"
    manifest = read_json(tmp_path / "out" / "manifest.json")
    assert {Path(p).name for p in manifest["inputs"]} >= {"grid.net.xml.gz", "trips.rou.xml.gz", "rsus.add.xml.gz"}
    assert [r["id"] for r in manifest["rsus"]] == ["mast"]


def test_broken_gzip_names_the_file(tmp_path, capsys):
    netgenerate_grid(tmp_path / "grid.net.xml")
    good = gzip.compress(b'<routes><vehicle id="a" depart="0"><route edges="A0A1"/></vehicle></routes>')
    (tmp_path / "cut.rou.xml.gz").write_bytes(good[: len(good) // 2])
    cfg = sumocfg(tmp_path / "cut.sumocfg", '<net-file value="grid.net.xml"/><route-files value="cut.rou.xml.gz"/>')
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record")
    assert_one_line_error(code, err, "cut.rou.xml.gz: broken gzip data in the route file")


# ---------------------------------------------------------------------------------------- additional files
def test_demand_in_additional_files(tmp_path, capsys):
    """vTypes in one additional file, vehicles routed by duarouter in another (a routes file listed as an
    additional file, as SUMO allows); no <route-files>."""
    net = netgenerate_grid(tmp_path / "grid.net.xml")
    (tmp_path / "types.add.xml").write_text('<additional><vType id="car" vClass="passenger" length="4.5"/>'
                                            "</additional>")
    random_trips(net, tmp_path / "trips.xml", "-e", "20", "-p", "1", "--trip-attributes", 'type="car"')
    subprocess.run([sumolib.checkBinary("duarouter"), "-n", str(net), "--route-files", "trips.xml",
                    "--additional-files", "types.add.xml", "--vtype-output", "copied_types.xml",
                    "-o", "demand.add.xml"], check=True, capture_output=True, cwd=tmp_path)
    routed = (tmp_path / "demand.add.xml").read_text()
    assert "<route " in routed and 'type="car"' in routed and "<vType" not in routed
    cfg = sumocfg(tmp_path / "add.sumocfg", '<net-file value="grid.net.xml"/>'
                  '<additional-files value="types.add.xml,demand.add.xml"/>')
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record")
    assert code == 0, err
    metrics = read_json(tmp_path / "out" / "metrics.json")
    assert metrics["vehicles_seen"] > 0 and metrics["cavs_seen"] > 0


def test_no_demand_anywhere_is_one_line(tmp_path, capsys):
    netgenerate_grid(tmp_path / "grid.net.xml")
    (tmp_path / "types.add.xml").write_text('<additional><vType id="car"/></additional>')
    cfg = sumocfg(tmp_path / "none.sumocfg", '<net-file value="grid.net.xml"/>'
                  '<additional-files value="types.add.xml"/>')
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record")
    assert_one_line_error(code, err, "none.sumocfg", "no demand", "--route-files")


# ---------------------------------------------------------------------------------------- gui_only
def test_sumo_gui_options_are_dropped_and_announced(tmp_path, capsys, monkeypatch):
    """gui_only options that command-line SUMO rejects; relative paths, one an output, still resolve."""
    scenario = tmp_path / "scenario"
    (scenario / "demand").mkdir(parents=True)
    net = netgenerate_grid(scenario / "grid.net.xml")
    random_trips(net, scenario / "demand" / "trips.rou.xml", "-e", "20", "-p", "1")
    cfg = sumocfg(scenario / "gui.sumocfg", '<net-file value="grid.net.xml"/>'
                  '<route-files value="demand/trips.rou.xml"/>',
                  extra='<output><tripinfo-output value="tripinfo.xml"/></output>'
                        '<gui_only><osg-view value="true"/><gui-settings-file value="view.xml"/>'
                        '<start value="true"/></gui_only>')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    code, err = run_cli(capsys, "run", str(cfg), "--duration", "5", "--out", str(tmp_path / "out"), "--no-record")
    assert code == 0, err
    for option in ("osg-view", "gui-settings-file", "start"):
        assert sum(f"<{option}>" in line for line in err.splitlines()) == 1, (option, err)
    notes = read_json(tmp_path / "out" / "manifest.json")["notes"]
    assert sum("gui_only" in n for n in notes) == 3
    assert (scenario / "tripinfo.xml").is_file(), "a relative output path stays relative to the .sumocfg"
    assert not list(elsewhere.iterdir())


def test_headless_copy_knows_sumos_file_options():
    from isac_cosim.traffic.headless import file_options

    names = file_options()
    assert {"net-file", "route-files", "additional-files", "tripinfo-output", "gui-settings-file"} <= names
    assert "step-length" not in names and "begin" not in names


# ---------------------------------------------------------------------------------------- persons and taxis
TAXIS = """<routes>
    <vType id="taxi" vClass="taxi"><param key="has.taxi.device" value="true"/></vType>
    <trip id="taxi0" type="taxi" depart="0" fromJunction="A0" toJunction="C2"/>
    <trip id="taxi1" type="taxi" depart="0" fromJunction="C0" toJunction="A2"/>
    <trip id="taxi2" type="taxi" depart="1" fromJunction="B1" toJunction="B0"/>
</routes>"""


def test_demand_of_persons_and_taxis_only(tmp_path, capsys):
    """Demand-responsive transport between junctions: the demand names no edge, the network ranks them."""
    net = netgenerate_grid(tmp_path / "grid.net.xml")
    random_trips(net, tmp_path / "persons.rou.xml", "--persontrips", "--junction-taz", "-e", "20", "-p", "2",
                 "--trip-attributes", 'modes="taxi"')
    (tmp_path / "taxis.rou.xml").write_text(TAXIS)
    cfg = sumocfg(tmp_path / "drt.sumocfg", '<net-file value="grid.net.xml"/>'
                  '<route-files value="taxis.rou.xml,persons.rou.xml"/>',
                  extra='<routing><junction-taz value="true"/></routing>'
                        '<taxi_device><device.taxi.idle-algorithm value="randomCircling"/></taxi_device>')
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record", "--policy", "nearest", duration=10.0)
    assert code == 0, err
    metrics = read_json(tmp_path / "out" / "metrics.json")
    assert metrics["vehicles_seen"] == 3 and metrics["rsus"] >= 1
    notes = read_json(tmp_path / "out" / "manifest.json")["notes"]
    assert any("ranked by the network" in n for n in notes), notes
    assert any("person" in n for n in notes), notes


# ---------------------------------------------------------------------------------------- rail, bicycles
NODES = """<nodes>
    <node id="w" x="0" y="0"/><node id="e" x="600" y="0"/>
    <node id="rw" x="0" y="30"/><node id="re" x="600" y="30"/>
</nodes>"""
EDGES = """<edges>
    <edge id="road" from="w" to="e" numLanes="2" speed="13.9" allow="passenger bicycle"/>
    <edge id="track" from="rw" to="re" numLanes="1" speed="30" allow="rail"/>
</edges>"""
MIXED = """<routes>
    <vType id="car" vClass="passenger"/>
    <vType id="bike" vClass="bicycle"/>
    <vType id="train" vClass="rail" length="60"><param key="isac.role" value="CAV"/></vType>
    <vType id="robotaxi" vClass="passenger"><param key="isac.role" value="CAV"/></vType>
    <vehicle id="t" type="train" depart="0"><route edges="track"/></vehicle>
    <vehicle id="bike0" type="bike" depart="0" departLane="0"><route edges="road"/></vehicle>
    <flow id="cars" type="robotaxi" begin="0" end="4" period="1" departLane="1"><route edges="road"/></flow>
    <vehicle id="bike1" type="bike" depart="1" departLane="0"><route edges="road"/></vehicle>
    <vehicle id="hdv" type="car" depart="2" departLane="0"><route edges="road"/></vehicle>
</routes>"""


def rail_scenario(tmp_path: Path) -> Path:
    (tmp_path / "n.nod.xml").write_text(NODES)
    (tmp_path / "e.edg.xml").write_text(EDGES)
    subprocess.run([sumolib.checkBinary("netconvert"), "-n", "n.nod.xml", "-e", "e.edg.xml", "-o", "mixed.net.xml"],
                   check=True, capture_output=True, cwd=tmp_path)
    (tmp_path / "mixed.rou.xml").write_text(MIXED)
    return sumocfg(tmp_path / "mixed.sumocfg", '<net-file value="mixed.net.xml"/><route-files value="mixed.rou.xml"/>')


def test_rail_and_bicycles_are_other_traffic_not_cavs(tmp_path, capsys):
    cfg = rail_scenario(tmp_path)
    code, err = isac_run(capsys, cfg, tmp_path / "out", "--no-record", "--policy", "nearest", duration=8.0)
    assert code == 0, err
    metrics = read_json(tmp_path / "out" / "metrics.json")
    assert metrics["vehicles_seen"] == 8
    assert metrics["cavs_seen"] == 4, "the four robotaxis, not the train that carries isac.role = CAV"
    notes = read_json(tmp_path / "out" / "manifest.json")["notes"]
    assert any("'rail'" in n and "train" in n for n in notes) and any("'bicycle'" in n for n in notes), notes
    assert any("'train' carries isac.role" in n for n in notes), notes


def test_snapshot_tells_other_traffic_apart(tmp_path):
    from isac_cosim.config import Config
    from isac_cosim.traffic.setup import make_backend, prepare

    run = prepare(rail_scenario(tmp_path), Config())
    backend = make_backend(run, isolate=False)
    kind: dict[str, tuple[str, bool]] = {}
    try:
        snap = backend.start()
        for _ in range(100):
            assert snap.vclass.shape == snap.ids.shape and snap.vclass.dtype == object
            kind.update(zip(snap.ids.tolist(), zip(snap.vclass.tolist(), snap.is_cav.tolist())))
            snap = backend.step()
    finally:
        backend.close()
    assert kind["t"] == ("rail", False) and kind["bike0"] == kind["bike1"] == ("bicycle", False)
    assert kind["hdv"] == ("passenger", False)
    assert {kind[f"cars.{i}"] for i in range(4)} == {("passenger", True)}
