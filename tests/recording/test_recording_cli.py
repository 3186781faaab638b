"""The log commands: output on good input; one-line errors (exit 2) and untouched inputs on bad input."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from recording_support import cli, same_metrics

from isac_cosim.cli import main


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line_error(rc: int, out: str, err: str, *needles: str) -> None:
    assert rc == 2, (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("isac-cosim: error: "), err
    assert "Traceback" not in err and out == ""
    for n in needles:
        assert n in lines[0], (n, lines[0])


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def bad_inputs(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("this is not an MCAP file\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp_path / "other_tool.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="some-other-tool/2.0")
        sid = w.register_schema("Pose", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/robot/pose", "json", sid)
        for i in range(20):
            w.add_message(cid, i * 10**8, json.dumps({"x": i}).encode(), i * 10**8)
        w.finish()
    return {"missing": tmp_path / "missing.mcap", "text": text, "empty": empty, "foreign": foreign,
            "dir": tmp_path}


@pytest.mark.parametrize("command", [["replay"], ["log", "info"], ["log", "foxglove"]])
@pytest.mark.parametrize("case", ["missing", "text", "empty", "foreign", "dir"])
def test_bad_input_gives_one_line_and_exit_2(capsys, tmp_path, bad_inputs, command, case) -> None:
    path = bad_inputs[case]
    before = {p.name: _digest(p) for p in tmp_path.iterdir() if p.is_file()}
    extra = ["-o", str(tmp_path / "view.mcap")] if command[-1] == "foxglove" else []
    rc, out, err = _run(capsys, *command, str(path), *extra)
    _one_line_error(rc, out, err, path.name)
    reason = {"missing": "no such file", "text": "not an MCAP file", "empty": "empty file",
              "foreign": "not an isac-cosim log", "dir": "no run.mcap"}[case]
    assert reason in err
    if case == "foreign":
        assert "some-other-tool/2.0" in err
    assert {p.name: _digest(p) for p in tmp_path.iterdir() if p.is_file()} == before


def test_recover_refuses_to_overwrite(capsys, fake_log, tmp_path, bad_inputs) -> None:
    _, log = fake_log
    part = tmp_path / "run.mcap.part"
    part.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    digest = _digest(part)
    rc, out, err = _run(capsys, "log", "recover", str(part), "-o", str(part))
    _one_line_error(rc, out, err, "overwrite the input")
    existing = tmp_path / "exists.mcap"
    existing.write_bytes(b"keep me")
    rc, out, err = _run(capsys, "log", "recover", str(part), "-o", str(existing))
    _one_line_error(rc, out, err, "exists", "--force")
    assert existing.read_bytes() == b"keep me"
    rc, out, err = _run(capsys, "log", "recover", str(bad_inputs["text"]), "-o", str(tmp_path / "x.mcap"))
    _one_line_error(rc, out, err, "not an MCAP file")
    rc, out, err = _run(capsys, "log", "recover", str(part), "-o", str(existing), "--force")
    assert rc == 0 and "recovered" in out and err == ""
    assert _digest(part) == digest
    with open(existing, "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert not list(tmp_path.glob(".*recovering*")), "no temporary file is left behind"


def test_foxglove_refuses_to_overwrite_its_input(capsys, fake_log, tmp_path) -> None:
    _, log = fake_log
    copy = tmp_path / "run.mcap"
    shutil.copy(log, copy)
    digest = _digest(copy)
    rc, out, err = _run(capsys, "log", "foxglove", str(copy), "-o", str(copy))
    _one_line_error(rc, out, err, "overwrite the input")
    rc, out, err = _run(capsys, "log", "foxglove", str(tmp_path), "-o", str(copy), "--force")
    _one_line_error(rc, out, err, "overwrite the input")
    assert _digest(copy) == digest
    with pytest.raises(SystemExit) as exc:
        main(["log", "foxglove", str(copy), "-o", str(tmp_path / "v.mcap"), "--rate", "0"])
    assert exc.value.code == 2


def test_info_and_replay_on_a_good_log(capsys, fake_log) -> None:
    summary, log = fake_log
    rc, out, err = _run(capsys, "log", "info", str(log))
    assert rc == 0 and err == ""
    assert "complete, indexed" in out and "/safety/metrics" in out and "600" in out
    rc, out, err = _run(capsys, "log", "info", str(log), "--json")
    d = json.loads(out)
    assert d["complete"] and {c["topic"]: c["messages"] for c in d["channels"]}["/traffic/vehicles"] == 60
    rc, out, err = _run(capsys, "replay", str(log), "--json")
    assert rc == 0 and same_metrics(json.loads(out), json.loads(json.dumps(summary, default=str))) == []
    rc, out, err = _run(capsys, "replay", str(log))
    assert rc == 0 and "CR ratio" in out and "vehicles (CAV / HDV / other)" in out


def test_a_part_file_is_read_with_a_warning(capsys, fake_log, tmp_path) -> None:
    _, log = fake_log
    part = tmp_path / "run.mcap.part"
    part.write_bytes(log.read_bytes()[: int(log.stat().st_size * 0.7)])
    rc, out, err = _run(capsys, "replay", str(part), "--json")
    assert rc == 0 and "warning" in err and "scanning" in err
    assert json.loads(out)["interrupted"] is True
    rc, out, err = _run(capsys, "log", "info", str(tmp_path / "run.mcap"))
    _one_line_error(rc, out, err, "no such file", "run.mcap.part")


@pytest.mark.slow
def test_the_installed_command_prints_one_line_without_traceback(bad_inputs) -> None:
    proc = cli("replay", str(bad_inputs["foreign"]), check=False, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
