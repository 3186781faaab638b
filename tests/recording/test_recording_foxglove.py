"""The Foxglove view: every message decodes with the embedded descriptors, validates against the official
Foxglove JSON Schemas (``data/foxglove_jsonschema``, from npm ``@foxglove/schemas`` 2.1.0, MIT), and shows what
the log holds (vehicles, roles, headings, RSUs, beams, metrics)."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest
from google.protobuf.descriptor import FieldDescriptor
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from isac_cosim.recording import RunLog
from isac_cosim.recording.foxglove import CAV_RGBA, HDV_RGBA, to_foxglove

SCHEMAS = Path(__file__).parent / "data" / "foxglove_jsonschema"


@pytest.fixture(scope="module")
def view(fake_log, tmp_path_factory):
    _, log = fake_log
    out = tmp_path_factory.mktemp("view") / "view.mcap"
    counts = to_foxglove(log, out)
    return log, out, counts


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def _decoded(path: Path) -> list:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        return [(ch.topic, schema, msg, dec)
                for schema, ch, msg, dec in reader.iter_decoded_messages(log_time_order=True)]


def foxglove_json(msg) -> dict:
    """A protobuf message in Foxglove's JSON form: every field present, time as {sec, nsec}, enums as integers."""
    out = {}
    for fd in msg.DESCRIPTOR.fields:
        value = getattr(msg, fd.name)
        if fd.type == FieldDescriptor.TYPE_MESSAGE:
            full = fd.message_type.full_name
            conv = ((lambda v: {"sec": v.seconds, "nsec": v.nanos})
                    if full in ("google.protobuf.Timestamp", "google.protobuf.Duration") else foxglove_json)
            out[fd.name] = [conv(v) for v in value] if fd.is_repeated else conv(value)
        elif fd.type == FieldDescriptor.TYPE_BYTES:
            out[fd.name] = base64.b64encode(value).decode()
        else:
            out[fd.name] = list(value) if fd.is_repeated else value
    return out


def test_view_opens_in_the_official_reader_and_validates_against_foxglove_schemas(view) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    _, path, counts = view
    schemas = {n: json.loads((SCHEMAS / f"{n.split('.')[1]}.json").read_text())
               for n in ("foxglove.SceneUpdate", "foxglove.FrameTransform")}
    validators = {n: jsonschema.Draft7Validator(s) for n, s in schemas.items()}
    seen: dict[str, int] = {}
    for topic, schema, _msg, dec in _decoded(path):
        seen[topic] = seen.get(topic, 0) + 1
        if schema.encoding == "protobuf":
            errors = list(validators[schema.name].iter_errors(foxglove_json(dec)))
            assert not errors, (topic, errors[0].message, list(errors[0].path))
        else:
            assert schema.encoding == "jsonschema"
            jsonschema.validate(dec, json.loads(schema.data))
            assert all(v is None or isinstance(v, (int, float)) for v in dec.values())
    broken = foxglove_json(next(d for t, _, _, d in _decoded(path) if t == "/scene/vehicles"))
    broken["entities"] = [{"id": 7}]
    assert list(validators["foxglove.SceneUpdate"].iter_errors(broken)), "the schema check can fail"
    assert seen == {t: n for t, n in counts.items() if n}
    assert seen["/tf"] == 1 and seen["/scene/rsus"] == 1


def test_the_scene_shows_every_vehicle_with_its_role_and_heading(view) -> None:
    log_path, path, _ = view
    log = RunLog(log_path)
    reg = log.columns("/vehicles/registry")
    role = dict(zip(reg["sumo_id"].tolist(), reg["role"].tolist()))
    snaps = {round(t, 6): m for t, m in log.messages("/traffic/vehicles")}
    frames = [(msg.log_time / 1e9, dec) for topic, _, msg, dec in _decoded(path) if topic == "/scene/vehicles"]
    assert len(frames) == len(snaps)
    for t, scene in frames:
        snap = snaps[round(t, 6)]
        assert [d.type for d in scene.deletions] == [1], "each frame first deletes all older vehicles"
        assert len(scene.entities) == len(snap.index)
        ids = [e.id for e in scene.entities]
        assert len(set(ids)) == len(ids)
        for e, heading in zip(scene.entities, snap.heading_rad):
            vid = e.id.removeprefix("veh/")
            assert e.frame_id == "map" and len(e.cubes) == 1 and len(e.arrows) == 1
            c = e.cubes[0].color
            assert (c.r, c.g, c.b, c.a) == pytest.approx(CAV_RGBA if role[vid] == "CAV" else HDV_RGBA)
            q = e.cubes[0].pose.orientation
            assert q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 == pytest.approx(1.0)
            assert 2 * math.atan2(q.z, q.w) == pytest.approx(heading, abs=1e-6)
            assert {kv.key: kv.value for kv in e.metadata}["role"] == role[vid]


def test_rsus_and_beams_are_drawn_from_the_manifest_and_the_radio_log(view) -> None:
    log_path, path, _ = view
    log = RunLog(log_path)
    rsus = log.metadata["manifest"]["rsus"]
    msgs = _decoded(path)
    (rsu_scene,) = [d for t, _, _, d in msgs if t == "/scene/rsus"]
    assert [e.id for e in rsu_scene.entities] == [f"rsu/{r['id']}" for r in rsus]
    for e, r in zip(rsu_scene.entities, rsus):
        assert e.texts[0].text == r["id"] and e.texts[0].billboard
        assert (e.cylinders[0].pose.position.x, e.cylinders[0].pose.position.y) == pytest.approx(r["pos_m"][:2])
    beams = [d for t, _, _, d in msgs if t == "/scene/beams"]
    radio = log.columns("/radio/slot")
    assert beams and len(beams) == len(set(radio["long_slot"].tolist()))
    n_lines = 0
    for scene in beams:
        for e, r in zip(scene.entities, rsus):
            for line in e.lines:
                assert line.type == 2 and len(line.points) % 2 == 0 and len(line.colors) == len(line.points)
                starts = np.array([[p.x, p.y, p.z] for p in line.points[::2]])
                np.testing.assert_allclose(starts, np.tile(r["pos_m"], (len(starts), 1)))
                n_lines += len(line.points) // 2
    assert n_lines > 0


def test_rate_decimates_the_scene_but_not_the_metrics(view, tmp_path) -> None:
    log_path, _, full = view
    counts = to_foxglove(log_path, tmp_path / "slow.mcap", rate_hz=2.5)
    assert counts["/scene/vehicles"] == math.ceil(full["/scene/vehicles"] / 4)
    assert counts["/metrics"] == full["/metrics"]
