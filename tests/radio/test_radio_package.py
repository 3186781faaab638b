"""Package boundaries (ARCHITECTURE "Boundaries") and the benchmark script's smoke run (STYLE 8)."""

from __future__ import annotations

import ast
import importlib.util
import json
from pathlib import Path

import isac_cosim.radio as radio

REPO = Path(__file__).resolve().parents[2]
FORBIDDEN = ("isac_cosim.traffic", "isac_cosim.env", "isac_cosim.recording", "isac_cosim.sim.loop", "agents",
             "libsumo", "traci", "torch")


def imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_radio_imports_nothing_from_traffic_env_agents_or_recording() -> None:
    files = sorted(Path(radio.__file__).parent.glob("*.py"))
    assert len(files) >= 10
    for path in files:
        for name in imported_modules(path):
            assert not any(name == f or name.startswith(f + ".") for f in FORBIDDEN), (path.name, name)
            if name.startswith("isac_cosim."):
                assert name.split(".")[1] in ("config", "errors", "jsonio", "radio"), (path.name, name)


def test_bench_script_quick_run(tmp_path: Path) -> None:
    """scripts/bench_radio.py --quick runs, checks vectorised == reference and writes the documented JSON."""
    spec = importlib.util.spec_from_file_location("bench_radio", REPO / "scripts" / "bench_radio.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "bench.json"
    assert bench.main(["--quick", "--ks", "8,16", "--json", str(out)]) == 0
    cases = json.loads(out.read_text())["cases"]
    assert [c["K"] for c in cases] == [8, 16]
    for c in cases:
        assert {"K", "R", "M", "V", "slot_ms_median", "reference_slot_ms_median", "speedup", "max_rel_diff"} <= set(c)
        assert (c["R"], c["M"], c["V"]) == (4, 32, 300)
        assert c["max_rel_diff"] < 1e-9 and c["speedup"] > 1
