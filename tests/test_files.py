"""``isac_cosim/files.py``: a file written atomically is the old one or the new one, never a torn one."""

from __future__ import annotations

import hashlib

import pytest

from isac_cosim.files import sha256_of, write_atomic


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "table.csv"
    write_atomic(path, lambda p: p.write_text("old\n"))

    def torn(p):
        p.write_text("half a ro")
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_atomic(path, torn)
    assert path.read_text() == "old\n" and sorted(p.name for p in path.parent.iterdir()) == ["table.csv"]
    assert sha256_of(path) == hashlib.sha256(b"old\n").hexdigest()
