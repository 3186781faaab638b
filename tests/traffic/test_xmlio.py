"""The one reader of SUMO's XML inputs: plain or gzipped whatever the name, streaming, one-line errors."""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET

import pytest

from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.xmlio import check_xml, is_gzip, iter_top_level, parse_xml

DOC = b'<routes><vType id="a"><param key="k" value="v"/></vType><vehicle id="x" depart="1"/><flow id="f"/></routes>'


def test_gzip_is_recognised_by_content_not_name(tmp_path):
    plain, packed, misnamed = tmp_path / "r.rou.xml", tmp_path / "r.rou.xml.gz", tmp_path / "packed.rou.xml"
    plain.write_bytes(DOC)
    packed.write_bytes(gzip.compress(DOC))
    misnamed.write_bytes(gzip.compress(DOC))
    assert not is_gzip(plain) and is_gzip(packed) and is_gzip(misnamed)
    expected = ET.tostring(ET.fromstring(DOC))
    for path in (plain, packed, misnamed):
        assert ET.tostring(parse_xml(path, "route file")) == expected
        assert check_xml(path, "route file") == "routes"


def test_top_level_elements_stream_with_their_subtrees(tmp_path):
    path = tmp_path / "r.rou.xml.gz"
    path.write_bytes(gzip.compress(DOC))
    seen = []
    previous = None
    for el in iter_top_level(path, "route file"):
        if previous is not None:
            assert len(previous) == 0 and not previous.attrib, "an element is cleared once the caller moved on"
        seen.append((el.tag, dict(el.attrib), [c.tag for c in el]))
        previous = el
    assert seen == [("vType", {"id": "a"}, ["param"]), ("vehicle", {"id": "x", "depart": "1"}, []),
                    ("flow", {"id": "f"}, [])]


@pytest.mark.parametrize("content, message", [
    (gzip.compress(DOC)[:30], "broken gzip data in the route file"),
    (b"\x1f\x8b\x08garbage-after-a-gzip-magic", "broken gzip data in the route file"),
    (b"<routes><vehicle", "malformed XML"),
    (gzip.compress(b"<routes><vehicle"), "malformed XML"),
    (None, "route file not found"),
])
def test_bad_files_are_one_line_errors_naming_the_file(tmp_path, content, message):
    path = tmp_path / "bad.rou.xml.gz"
    if content is not None:
        path.write_bytes(content)
    for read in (parse_xml, check_xml, lambda p, w: list(iter_top_level(p, w))):
        with pytest.raises(ScenarioError) as err:
            read(path, "route file")
        assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
        assert "\n" not in str(err.value)
