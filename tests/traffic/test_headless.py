"""The headless copy of a .sumocfg: gui_only dropped, file-typed options absolute, nothing else changed."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from isac_cosim.traffic import headless
from isac_cosim.traffic.headless import gui_options, headless_config, headless_text

CFG = """<configuration>
    <input><net-file value="net/a.net.xml"/><route-files value="r1.rou.xml, sub/r2.rou.xml"/>
        <additional-files value="/abs/x.add.xml"/></input>
    <output><tripinfo-output value="out.xml"/><summary-output value="stdout"/><fcd-output value="localhost:2000"/>
    </output>
    <time><step-length value="0.5"/></time>
    <gui_only><osg-view value="true"/><gui-settings-file value="view.xml"/></gui_only>
</configuration>"""
FILE_OPTIONS = frozenset({"net-file", "route-files", "additional-files", "tripinfo-output", "summary-output",
                          "fcd-output", "gui-settings-file"})


def options(text: str) -> dict[str, str]:
    return {el.tag: el.attrib["value"] for el in ET.fromstring(text).iter() if "value" in el.attrib}


def test_gui_section_dropped_and_relative_paths_made_absolute(tmp_path):
    cfg = tmp_path / "scenario" / "s.sumocfg"
    cfg.parent.mkdir()
    cfg.write_text(CFG)
    assert gui_options(ET.fromstring(CFG)) == ("osg-view", "gui-settings-file")
    out = options(headless_text(cfg, FILE_OPTIONS))
    base = cfg.parent.resolve()
    assert out == {
        "net-file": str(base / "net" / "a.net.xml"),
        "route-files": f"{base / 'r1.rou.xml'},{base / 'sub' / 'r2.rou.xml'}",
        "additional-files": "/abs/x.add.xml", "tripinfo-output": str(base / "out.xml"),
        "summary-output": "stdout", "fcd-output": "localhost:2000", "step-length": "0.5"}


def test_the_copy_lives_only_while_sumo_starts(tmp_path, monkeypatch):
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text(CFG)
    with headless_config(cfg, ()) as path:
        assert path == cfg, "nothing to drop: SUMO starts from the user's file"
    monkeypatch.setattr(headless, "file_options", lambda: FILE_OPTIONS)
    with headless_config(cfg, ("osg-view",)) as path:
        copy = Path(path)
        assert copy != cfg and copy.is_file() and "gui_only" not in copy.read_text()
    assert not copy.exists() and not copy.parent.exists()
    assert cfg.read_text() == CFG
