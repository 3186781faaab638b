"""Every kind of file the project writes — a run log, segments, a recovered file, a Foxglove view — opens in the
official ``mcap`` Python reader with every message decodable, and (optional: Node and npm) in the TypeScript
``@mcap/core`` reader that Foxglove is built on."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from recording_support import fake_run

from isac_cosim.recording.foxglove import to_foxglove
from isac_cosim.recording.tools import recover

NODE_PACKAGES = ("@mcap/core@2.2.2", "@foxglove/wasm-zstd@1.0.1", "protobufjs@8.8.1")


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


@pytest.fixture(scope="module")
def project_files(fake_log, tmp_path_factory) -> dict[str, Path]:
    _, log = fake_log
    base = tmp_path_factory.mktemp("kinds")
    _, segments = fake_run(base / "segmented", "none", duration_s=3.0,
                           overrides=("recording.segment_s=1.5", "recording.radio=all"))
    part = base / "run.mcap.part"
    part.write_bytes(log.read_bytes()[: int(log.stat().st_size * 0.6)])
    recover(part, base / "recovered.mcap")
    to_foxglove(log, base / "view.mcap")
    files = {"run": log, "recovered": base / "recovered.mcap", "view": base / "view.mcap"}
    files.update({f"segment{i + 1}": p for i, p in enumerate(segments)})
    return files


def test_the_official_python_reader_opens_and_decodes_every_file(project_files) -> None:
    assert len([k for k in project_files if k.startswith("segment")]) == 2
    for kind, path in project_files.items():
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None and summary.statistics.message_count > 0, kind
            n = sum(1 for _, _, _, decoded in reader.iter_decoded_messages() if decoded is not None)
            assert n == summary.statistics.message_count, kind
            assert reader.get_header().library.startswith("isac-cosim/"), kind


@pytest.fixture(scope="session")
def node_modules(tmp_path_factory) -> Path:
    """@mcap/core and friends from npm (cached under ~/.cache/isac-cosim/node); skips without Node or npm."""
    if not shutil.which("node") or not shutil.which("npm"):
        pytest.skip("Node.js / npm not installed")
    root = Path(os.environ.get("ISAC_COSIM_NODE_CACHE", Path.home() / ".cache" / "isac-cosim" / "node"))
    if not (root / "node_modules" / "@mcap" / "core").is_dir():
        root.mkdir(parents=True, exist_ok=True)
        try:
            proc = subprocess.run(["npm", "install", "--prefer-offline", "--no-audit", "--no-fund",
                                   "--prefix", str(root), *NODE_PACKAGES], capture_output=True, text=True,
                                  timeout=180)
        except subprocess.TimeoutExpired:
            pytest.skip("npm install timed out")
        if proc.returncode != 0:
            pytest.skip(f"npm install failed: {proc.stderr.strip().splitlines()[-1:]}")
    return root


@pytest.mark.slow
def test_the_typescript_reader_foxglove_uses_reads_every_file(project_files, node_modules) -> None:
    script = node_modules / "ts_read.mjs"
    shutil.copy(Path(__file__).with_name("ts_read.mjs"), script)
    paths = [str(p) for p in project_files.values()]
    proc = subprocess.run(["node", str(script), *paths], capture_output=True, text=True, timeout=120,
                          cwd=node_modules)
    assert proc.returncode == 0, proc.stderr
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["path"] for r in results] == paths
    for kind, r in zip(project_files, results):
        with open(r["path"], "rb") as f:
            stats = make_reader(f).get_summary().statistics
        assert r["indexed"], (kind, r.get("fallback"))
        assert r["errors"] == [] and r["decoded"] == stats.message_count == sum(r["messages"].values()), kind


@pytest.mark.slow
def test_the_typescript_reader_falls_back_to_streaming_a_crashed_file(fake_log, node_modules, tmp_path) -> None:
    from isac_cosim.recording import RunLog

    _, log = fake_log
    part = tmp_path / "run.mcap.part"
    part.write_bytes(log.read_bytes()[: int(log.stat().st_size * 0.6)])
    script = node_modules / "ts_read.mjs"
    shutil.copy(Path(__file__).with_name("ts_read.mjs"), script)
    proc = subprocess.run(["node", str(script), str(part)], capture_output=True, text=True, timeout=120,
                          cwd=node_modules)
    (r,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert not r["indexed"] and r["errors"] == []
    ours = RunLog(part)
    assert r["messages"] == {t: c.message_count for t, c in ours.channels.items() if c.message_count}
