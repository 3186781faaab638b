"""The hand-written protobuf encoder produces messages that protobuf itself parses back to the same values."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.recording import schemas, wire


def _random_column(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "double":
        x = rng.normal(0, 1e3, n)
        if n > 3:
            x[:3] = [np.inf, -np.inf, np.nan]
        return x
    if kind == "float":
        return rng.normal(0, 10, n).astype(np.float32)
    if kind == "bool":
        return rng.random(n) < 0.5
    if kind in ("fixed32", "uint32"):
        return rng.integers(0, 2**31, n) if kind == "fixed32" else rng.integers(0, 2**32 - 1, n, dtype=np.uint64)
    if kind in ("sfixed32", "sint32"):
        return rng.integers(-2**31, 2**31 - 1, n)
    if kind in ("uint64", "sint64"):
        return rng.integers(0, 2**62, n)
    if kind == "sfixed64":
        return rng.integers(-2**62, 2**62, n)
    raise AssertionError(kind)


def _random_scalar(col: schemas.Col, rng: np.random.Generator):
    if col.kind in ("double", "float"):
        return float(np.float32(rng.normal(0, 5)))
    if col.kind == "bool":
        return bool(rng.random() < 0.5)
    if col.kind in ("sint32", "sint64"):
        return int(rng.integers(-2**40, 2**40)) if col.kind == "sint64" else int(rng.integers(-5000, 5000))
    return int(rng.integers(0, 2**40)) if col.kind in ("uint64",) else int(rng.integers(0, 70000))


@pytest.mark.parametrize("topic", sorted(schemas.PROTOBUF_CHANNELS))
@pytest.mark.parametrize("size", [0, 1, 300])
def test_encoder_round_trips_through_protobuf(topic: str, size: int) -> None:
    spec = schemas.PROTOBUF_CHANNELS[topic]
    rng = np.random.default_rng(size)
    values: dict = {c.name: _random_scalar(c, rng) for c in spec.scalars}
    for g, cols in spec.groups:
        n = size + len(g)  # groups of one message differ in length
        for c in cols:
            values[c.name] = _random_column(c.kind, n if size else 0, rng)
    data = spec.encoder()(values)
    msg = spec.message_class().FromString(data)
    for c in spec.scalars:
        assert getattr(msg, c.name) == pytest.approx(values[c.name]), c.name
    for _, cols in spec.groups:
        for c in cols:
            want = np.asarray(values[c.name])
            got = np.asarray(getattr(msg, c.name), dtype=want.dtype if want.size else None)
            if c.kind == "float":
                want = want.astype(np.float32)
            np.testing.assert_array_equal(got, want, err_msg=c.name)
    assert msg.SerializeToString() == data, "the bytes upb would write"


def test_varints_match_the_protobuf_encoding_at_every_byte_length() -> None:
    values = np.array([0, 1, 127, 128, 300, 16383, 16384, 2**21 - 1, 2**21, 2**28, 2**32 - 1, 2**35, 2**63 - 1],
                      dtype=np.uint64)
    assert wire.varints(values) == b"".join(wire.varint(int(v)) for v in values)
    signed = np.array([0, -1, 1, -64, 64, -2**31, 2**31 - 1], np.int64)
    assert wire.varints(wire.zigzag(signed)) == b"".join(wire.varint((int(v) << 1) ^ (int(v) >> 63)) for v in signed)


def test_unsigned_columns_refuse_negative_values() -> None:
    with pytest.raises(ValueError, match="negative"):
        wire.array_payload("uint32", np.array([3, -1]))


def test_every_channel_embeds_a_descriptor_set_that_names_its_message() -> None:
    from google.protobuf import descriptor_pb2

    for topic, spec in schemas.PROTOBUF_CHANNELS.items():
        fds = descriptor_pb2.FileDescriptorSet.FromString(spec.file_descriptor_set())
        names = {f"{f.package}.{m.name}" for f in fds.file for m in f.message_type}
        assert spec.full_name in names, topic
        groups = schemas.channel_metadata(topic)["groups"]
        assert all(c.name in groups for _, cols in spec.groups for c in cols)
