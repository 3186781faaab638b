"""The recorder on the SUMO-free backend: replay equality, radio modes, decimation, segments, shutdown paths."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from mcap.reader import make_reader
from recording_support import ENV, REPO, fake_config, fake_run, same_metrics

from isac_cosim.recording import Recorder, RunLog
from isac_cosim.recording.replay import summarize


@pytest.mark.parametrize("policy", ["none", "nearest"])
@pytest.mark.parametrize("radio", ["served", "none", "all"])
def test_replay_equals_the_run_summary(tmp_path, policy: str, radio: str) -> None:
    summary, paths = fake_run(tmp_path, policy, duration_s=4.0, overrides=(f"recording.radio={radio}",))
    assert paths == [tmp_path / "run.mcap"] and not list(tmp_path.glob("*.part"))
    log = RunLog(tmp_path)
    assert log.complete and not log.recovered_by_scan
    replayed = summarize(log)
    assert summary["instances"] > 0 and summary["closing_instances"] > 0
    assert same_metrics(replayed, summary) == []
    assert replayed["interrupted"] is False
    radio_topics = {"/radio/slot", "/radio/allocation"}
    assert radio_topics.isdisjoint(log.channels) == (radio == "none")


def test_radio_modes_and_decimation_control_what_is_written(tmp_path) -> None:
    counts = {}
    for radio, dec in (("served", 1), ("served", 4), ("all", 1)):
        out = tmp_path / f"{radio}{dec}"
        fake_run(out, "nearest", duration_s=2.0,
                 overrides=(f"recording.radio={radio}", f"recording.radio_decimation={dec}"))
        log = RunLog(out)
        cols = log.columns("/radio/slot")
        counts[(radio, dec)] = cols["slot_sub_slot"].size
        assert (cols["geom_d_m"].size > 0) == (radio == "all")
        if radio == "all":
            n_rsu = 2
            assert cols["geom_d_m"].size == n_rsu * cols["vehicle"].size
        assert log.channels["/safety/metrics"].message_count == 20, "one message per long-term slot"
        assert log.columns("/safety/metrics")["slot_sub_slot"].size == 200
        alloc = log.columns("/radio/allocation")
        np.testing.assert_array_equal(alloc["vehicle"], cols["vehicle"])
        n_ru = np.zeros(alloc["vehicle"].size, np.int64)
        key = {(m, v): i for i, (m, v) in enumerate(zip(alloc["vehicle.msg"] * 100 + alloc["vehicle_sub_slot"],
                                                         alloc["vehicle"]))}
        for m, v in zip(cols["entry.msg"] * 100 + cols["entry_sub_slot"], cols["entry_vehicle"]):
            n_ru[key[(m, v)]] += 1
        np.testing.assert_array_equal(n_ru, alloc["vehicle_n_ru"], err_msg="RU counts agree with the assigned entries")
        assert alloc["cluster_rsu"].size == 2 * alloc["vehicle"].size
        for group in ("slot", "vehicle", "entry", "pair"):
            short_index = cols["long_slot"][cols[f"{group}.msg"]] * 10 + cols[f"{group}_sub_slot"]
            np.testing.assert_array_equal(np.unique(short_index % dec), [0])
    assert counts[("served", 1)] == counts[("all", 1)] == 200
    assert counts[("served", 4)] == 50


def test_columns_concatenate_groups_and_index_their_messages(fake_log) -> None:
    summary, path = fake_log
    log = RunLog(path)
    veh = log.columns("/traffic/vehicles")
    m = veh["log_time_s"].size
    assert m == log.channels["/traffic/vehicles"].message_count == 60
    assert veh["index"].size == veh["x_m"].size == veh["vehicle.msg"].size
    np.testing.assert_array_equal(veh["vehicle.log_time_s"], veh["log_time_s"][veh["vehicle.msg"]])
    reg = log.columns("/vehicles/registry")
    assert sorted(reg["index"].tolist()) == list(range(summary["vehicles_seen"]))
    assert set(np.unique(veh["index"]).tolist()) <= set(reg["index"].tolist())
    cav_of = dict(zip(reg["index"].tolist(), (reg["role"] == "CAV").tolist()))
    assert all(cav_of[i] == c for i, c in zip(veh["index"].tolist(), veh["is_cav"].tolist()))
    window = log.columns("/safety/metrics", start_s=1.0, end_s=2.0)
    assert window["log_time_s"].size == 10 and window["slot_sub_slot"].size == 100
    assert window["log_time_s"].min() >= 1.0 > window["log_time_s"].max() - 1
    assert window["truth.time_s"].min() >= 1.0 and window["truth.time_s"].max() < 2.0
    safety = log.columns("/safety/metrics")
    assert safety["truth_ttc_s"].size == summary["instances"]
    assert safety["truth_ttc_s"].dtype == np.float32 and safety["truth_spacing_error_m"].dtype == np.float64
    assert int(safety["stats_short_slots"].sum()) == 600
    t = safety["truth.time_s"]
    np.testing.assert_allclose(t, safety["log_time_s"][safety["truth.msg"]] + 0.01 * safety["truth_sub_slot"])
    assert np.all(np.diff(t) >= -1e-12), "rows are in time order"


def test_official_reader_opens_the_log_and_counts_match(fake_log) -> None:
    from mcap_protobuf.decoder import DecoderFactory

    _, path = fake_log
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().library.startswith("isac-cosim/") and reader.get_header().profile == ""
        counted: dict[int, int] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=[c.topic for c in summary.channels.values() if c.message_encoding == "protobuf"]):
            counted[channel.id] = counted.get(channel.id, 0) + 1
            assert decoded.DESCRIPTOR.full_name == schema.name
            assert decoded.SerializeToString() == message.data, "protobuf re-encodes the message to the same bytes"
        names = {m.name for m in reader.iter_metadata()}
    protobuf_ids = {i for i, c in summary.channels.items() if c.message_encoding == "protobuf"}
    assert counted == {i: n for i, n in summary.statistics.channel_message_counts.items() if i in protobuf_ids}
    assert {"config", "manifest", "metrics", "recording"} <= names


def test_json_channels_validate_against_their_embedded_schemas(fake_log) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    _, path = fake_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        n = 0
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema"
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
                n += 1
    assert n > 0


def test_segments_are_complete_files_that_replay_together(tmp_path) -> None:
    summary, paths = fake_run(tmp_path, "nearest", duration_s=5.0, overrides=("recording.segment_s=2.0",))
    assert [p.name for p in paths] == ["run-0001.mcap", "run-0002.mcap", "run-0003.mcap"]
    for p in paths:
        with open(p, "rb") as f:
            s = make_reader(f).get_summary()
            topics = {c.topic for c in s.channels.values()}
            counts = {s.channels[i].topic: n for i, n in s.statistics.channel_message_counts.items()}
        assert {"/config", "/vehicles/registry", "/safety/metrics"} <= topics
        assert counts["/config"] == 1
        one = RunLog(p) if p != paths[0] else None
        if one is not None:
            reg = one.columns("/vehicles/registry")
            assert bool(reg["full"][0]) and reg["index"].size > 0, "each segment starts with the full registry"
    for where in (tmp_path, paths[0]):
        log = RunLog(where)
        assert [f.path for f in log.files] == paths
        assert same_metrics(summarize(log), summary) == []
    assert "metrics" in RunLog(paths[-1]).metadata


class _StopAt:
    """An observer after the recorder that raises ``error`` at the long-term slot starting at ``time_s``."""

    def __init__(self, time_s: float, error: BaseException) -> None:
        self.time_s = time_s
        self.error = error

    def on_long_slot(self, record) -> None:
        if record.time_s >= self.time_s - 1e-9:
            raise self.error

    def on_short_slot(self, record) -> None:
        pass


def _run_until(tmp_path, error: BaseException):
    from recording_support import fake_rsus, fake_vehicles

    from agents.policy import make_policy
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.fake import FakeBackend

    config = fake_config()
    with pytest.raises(type(error)):
        with Recorder(tmp_path, config, {"rsus": []}, 0.1) as rec:
            sim = CoSimulation(FakeBackend(fake_vehicles(8)), fake_rsus(), config, make_policy("none", config),
                               [rec, _StopAt(1.5, error)])
            sim.run(5.0)
    return rec


def test_an_exception_inside_the_context_manager_aborts_and_leaves_a_recoverable_part(tmp_path) -> None:
    from isac_cosim.recording.tools import recover

    class Boom(RuntimeError):
        pass

    rec = _run_until(tmp_path, Boom())
    part = tmp_path / "run.mcap.part"
    assert rec.closed and rec.paths == [part]
    assert part.is_file() and not (tmp_path / "run.mcap").exists(), "a failed run is not finished as if complete"
    log = RunLog(tmp_path)
    assert log.recovered_by_scan and not log.complete and log.warnings
    # the recorder saw the slot at 1.5 s (Boom came from the observer after it): slots 0 … 1.4 s are all on disk
    assert log.columns("/safety/metrics")["slot_sub_slot"].size == 150
    assert log.columns("/traffic/vehicles")["time_s"][-1] == pytest.approx(1.5)
    assert "metrics" not in log.metadata and summarize(log)["interrupted"] is True
    r = recover(part, tmp_path / "run.mcap")
    assert r.messages == sum(c.message_count for c in log.channels.values())
    assert RunLog(tmp_path / "run.mcap").complete
    rec.close()  # idempotent: does not finish the aborted file afterwards
    assert part.is_file()


def test_a_keyboard_interrupt_inside_the_context_manager_finishes_the_log(tmp_path) -> None:
    rec = _run_until(tmp_path, KeyboardInterrupt())
    assert rec.paths == [tmp_path / "run.mcap"] and not (tmp_path / "run.mcap.part").exists()
    log = RunLog(tmp_path)
    assert log.complete and not log.recovered_by_scan
    assert log.columns("/safety/metrics")["slot_sub_slot"].size == 150
    assert summarize(log)["interrupted"] is True, "no metrics were stored: the run did not end normally"


def test_every_channel_has_exactly_one_encoder() -> None:
    from isac_cosim.recording import encoders, schemas

    classes = [*encoders.LONG_SLOT_ENCODERS, *encoders.SHORT_SLOT_ENCODERS, encoders.VehicleRegistryTopic,
               encoders.LaneRegistry, encoders.RunConfig]
    topics = [c.topic for c in classes]
    assert sorted(topics) == sorted([*schemas.PROTOBUF_CHANNELS, *schemas.JSON_CHANNELS])


def test_the_safety_channel_has_one_counter_column_per_run_stats_field() -> None:
    import dataclasses

    from isac_cosim.recording import schemas
    from isac_cosim.sim.records import RunStats

    slot_cols = [c.name for c in dict(schemas.SAFETY.groups)["slot"]]
    assert [c for c in slot_cols if c.startswith("stats_")] == [f"stats_{f.name}" for f in dataclasses.fields(RunStats)]


def test_atexit_finishes_a_log_that_nobody_closed(tmp_path) -> None:
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(REPO / 'tests' / 'recording')!r})
        from pathlib import Path
        from recording_support import fake_config, fake_rsus, fake_vehicles
        from agents.policy import make_policy
        from isac_cosim.sim.loop import CoSimulation
        from isac_cosim.recording import Recorder
        from isac_cosim.traffic.fake import FakeBackend
        config = fake_config()
        rec = Recorder(Path({str(tmp_path)!r}), config, {{"rsus": []}}, 0.1)
        sim = CoSimulation(FakeBackend(fake_vehicles(6)), fake_rsus(), config, make_policy("none", config), [rec])
        sim.run(1.0)
        sys.exit(3)
    """)
    proc = subprocess.run([sys.executable, "-c", script], env=ENV, cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 3, proc.stderr
    log = RunLog(tmp_path)
    assert log.complete and log.columns("/safety/metrics")["slot_sub_slot"].size == 100
    assert summarize(log)["interrupted"] is True, "no metrics were stored: the run did not end normally"


def test_a_new_run_in_the_same_directory_replaces_the_old_log_files(tmp_path) -> None:
    fake_run(tmp_path, "none", duration_s=3.0, overrides=("recording.segment_s=1.0",))
    assert len(list(tmp_path.glob("run-*.mcap"))) == 3
    (tmp_path / "run-0009.mcap.part").write_bytes(b"stale")
    fake_run(tmp_path, "none", duration_s=1.0)
    assert sorted(p.name for p in tmp_path.glob("run*")) == ["run.mcap"]


def test_indices_handed_out_for_unseen_vehicles_get_their_role_once_they_appear(tmp_path) -> None:
    from bench_recorder import N_RSU, synthetic_slots

    config = fake_config()
    with Recorder(tmp_path, config, {"rsus": [{"id": f"r{i}"} for i in range(N_RSU)]}, 0.1) as rec:
        for long, shorts in synthetic_slots(25):
            rec.on_long_slot(long)
            for s in shorts:
                rec.on_short_slot(s)
    log = RunLog(tmp_path)
    reg = log.columns("/vehicles/registry")
    roles: dict[int, str] = {}
    for index, role in zip(reg["index"].tolist(), reg["role"].tolist()):
        if role != "?" or index not in roles:
            roles[index] = role
    assert "?" in reg["role"].tolist(), "the synthetic run registers vehicles before they appear"
    seen = log.columns("/traffic/vehicles")
    first_role = {}
    for index, cav in zip(seen["index"].tolist(), seen["is_cav"].tolist()):
        first_role.setdefault(index, "CAV" if cav else "HDV")
    assert all(roles[i] == r for i, r in first_role.items())
    assert summarize(log)["vehicles_seen"] == len(first_role)


def test_a_vehicle_that_arrived_before_the_first_slot_is_not_counted(tmp_path) -> None:
    import dataclasses

    from recording_support import fake_rsus, fake_vehicles

    from agents.policy import make_policy
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.fake import FakeBackend
    from isac_cosim.traffic.snapshot import TrafficEvents

    class Ghost(FakeBackend):
        def start(self):
            snap = super().start()
            return dataclasses.replace(snap, events=TrafficEvents(departed=snap.events.departed, arrived=("ghost",)))

    config = fake_config()
    manifest = {"rsus": [{"id": s.rsu_id} for s in fake_rsus()]}
    with Recorder(tmp_path, config, manifest, 0.1) as rec:
        sim = CoSimulation(Ghost(fake_vehicles(6)), fake_rsus(), config, make_policy("none", config), [rec])
        summary = sim.run(1.0)
    log = RunLog(tmp_path)
    reg = log.columns("/vehicles/registry")
    assert dict(zip(reg["sumo_id"].tolist(), reg["role"].tolist())).get("ghost") == "?"
    replayed = summarize(log)
    assert replayed["vehicles_seen"] == summary["vehicles_seen"] == len(reg["index"]) - 1
    assert same_metrics(replayed, summary) == []


def test_a_close_that_fails_leaves_the_part_unfinished(tmp_path, monkeypatch) -> None:
    from bench_recorder import N_RSU, synthetic_slots

    rec = Recorder(tmp_path, fake_config(), {"rsus": [{"id": f"r{i}"} for i in range(N_RSU)]}, 0.1)
    for long, shorts in synthetic_slots(12):
        rec.on_long_slot(long)
        for s in shorts:
            rec.on_short_slot(s)

    def broken(batch):
        raise RuntimeError("encoder failed")

    monkeypatch.setattr(rec._short_encoders[0], "encode", broken)
    with pytest.raises(RuntimeError, match="encoder failed"):
        rec.close({"interrupted": False})
    assert rec.paths == [tmp_path / "run.mcap.part"] and not (tmp_path / "run.mcap").exists()
    log = RunLog(tmp_path)
    assert not log.complete and log.channels["/safety/metrics"].message_count == 11, "slots 0 … 10 were written"
