"""Protobuf wire encoding straight from NumPy arrays (for the columnar log messages).

The log's heavy messages hold only scalars and *packed* repeated numeric fields, one array per column. Their
wire format is simple: a packed field is ``tag, varint(byte length), payload``, and the payload of a fixed-width
field (``double``, ``float``) is the array's little-endian bytes. Encoding it with ``ndarray.tobytes()`` costs
about a microsecond per column, where building a upb message from ``arr.tolist()`` costs ~60 ns per element.
Varint columns (``uint32``, ``sint32``, ``bool``) take one byte per value below 128 (a single ``astype``) and
are encoded vectorised otherwise (:func:`varints`, ~10 µs a column); columns that hold vehicle indices or RU
numbers are therefore ``fixed32``. The output parses
with any protobuf library against the descriptors of :mod:`isac_cosim.recording.schemas` (tested).

Wire types: 0 varint, 1 64-bit, 2 length-delimited, 5 32-bit.
"""

from __future__ import annotations

import struct

import numpy as np

WIRE_VARINT = 0
WIRE_I64 = 1
WIRE_LEN = 2
WIRE_I32 = 5

_U8 = np.uint8
_U64 = np.uint64


def varint(value: int) -> bytes:
    """One unsigned varint (value ≥ 0)."""
    if value < 0x80:
        return bytes((value,))
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def tag(field_number: int, wire_type: int) -> bytes:
    """The varint key of a protobuf field: ``field_number << 3 | wire_type``."""
    return varint((field_number << 3) | wire_type)


def zigzag(values: np.ndarray) -> np.ndarray:
    """ZigZag mapping of signed integers (sint32/sint64), (n,) int64 → (n,) uint64."""
    v = np.asarray(values, dtype=np.int64)
    return ((v << 1) ^ (v >> 63)).astype(_U64)


def varints(values: np.ndarray) -> bytes:
    """Concatenated unsigned varints of a non-negative integer array (any shape; C order)."""
    v = np.asarray(values).ravel()
    if v.size == 0:
        return b""
    v = v.astype(_U64, copy=False)
    top = int(v.max())
    if top < 0x80:
        return v.astype(_U8).tobytes()
    n_col = (top.bit_length() + 6) // 7
    shifts = (7 * np.arange(n_col, dtype=_U64))[None, :]
    groups = (v[:, None] >> shifts) & _U64(0x7F)
    n_bytes = np.ones(v.size, dtype=np.int64)
    for k in range(1, n_col):
        n_bytes += v >= _U64(1 << (7 * k))
    col = np.arange(n_col)[None, :]
    groups |= (col < (n_bytes[:, None] - 1)).astype(_U64) << _U64(7)
    return groups.astype(_U8)[col < n_bytes[:, None]].tobytes()


_D = struct.Struct("<d")
_F = struct.Struct("<f")


def scalar_double(field_tag: bytes, value: float) -> bytes:
    """A ``double`` field (tag + 8 bytes little-endian), or nothing for +0.0 (proto3's default; −0.0 is written)."""
    return field_tag + _D.pack(value) if value != 0.0 or np.signbit(value) else b""


def scalar_float(field_tag: bytes, value: float) -> bytes:
    """A ``float`` field (tag + 4 bytes little-endian, rounded to float32), or nothing for 0.0."""
    return field_tag + _F.pack(value) if value != 0.0 else b""


def scalar_varint(field_tag: bytes, value: int) -> bytes:
    """An unsigned varint field (``uint32``/``uint64``/``bool``), or nothing for 0."""
    return field_tag + varint(int(value)) if value else b""


def scalar_svarint(field_tag: bytes, value: int) -> bytes:
    """A ZigZag-encoded varint field (``sint32``/``sint64``), or nothing for 0."""
    v = int(value)
    return field_tag + varint((v << 1) ^ (v >> 63)) if v else b""


def scalar_string(field_tag: bytes, value: str) -> bytes:
    """A length-delimited UTF-8 ``string`` field, or nothing for ''."""
    if not value:
        return b""
    data = value.encode()
    return field_tag + varint(len(data)) + data


_FIXED = {"double": "<f8", "float": "<f4", "fixed32": "<u4", "sfixed32": "<i4", "fixed64": "<u8",
          "sfixed64": "<i8"}
"""Fixed-width column types and their little-endian dtypes: the packed payload is the array's bytes."""


def small_or_varints(values) -> bytes:
    """Varint payload of a non-negative integer column; one byte per value when all are < 128 (the fast path)."""
    arr = np.asarray(values)
    if arr.size == 0:
        return b""
    if arr.dtype.kind == "b":
        return arr.tobytes()
    if arr.dtype.kind == "i" and int(arr.min()) < 0:
        raise ValueError(f"negative value {int(arr.min())} in an unsigned varint column")
    if int(arr.max()) < 0x80:
        return arr.tobytes() if arr.dtype == _U8 else arr.astype(_U8).tobytes()
    return varints(arr)


def array_payload(kind: str, values) -> bytes:
    """The packed payload of a column of protobuf scalar type ``kind``."""
    dtype = _FIXED.get(kind)
    if dtype is not None:
        return np.asarray(values, dtype=dtype).tobytes()
    if kind == "bool":
        return np.asarray(values, dtype=bool).tobytes()
    if kind in ("uint32", "uint64"):
        return small_or_varints(values)
    if kind in ("sint32", "sint64"):
        return small_or_varints(zigzag(values))
    raise ValueError(f"unsupported packed column type {kind!r}")


def packed_encoder(field_number: int, kind: str):
    """A function ``(column, parts)`` that appends the packed field's header and payload to ``parts``.

    ``column`` is an array or a list of arrays (concatenated here, straight into the wire dtype, which saves a
    pass over the data). Fixed-width payloads are appended as contiguous NumPy arrays (``bytes.join`` reads their
    buffer), so a column that already has the wire dtype is copied once, into the message. Empty columns append
    nothing.
    """
    t = tag(field_number, WIRE_LEN)
    dtype = _FIXED.get(kind) or ("|b1" if kind == "bool" else None)
    if dtype is not None:
        def enc_fixed(values, parts: list) -> None:
            if type(values) is list:
                a = np.concatenate(values, dtype=dtype, casting="unsafe") if values else _EMPTY
            else:
                a = np.ascontiguousarray(values, dtype=dtype)
            if a.size:
                parts.append(t + varint(a.nbytes))
                parts.append(a)

        return enc_fixed

    def enc_varint(values, parts: list) -> None:
        if type(values) is list:
            values = np.concatenate(values) if values else _EMPTY
        b = array_payload(kind, values)
        if b:
            parts.append(t + varint(len(b)))
            parts.append(b)

    return enc_varint


_EMPTY = np.zeros(0)
