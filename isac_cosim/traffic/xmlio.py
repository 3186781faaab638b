"""Read SUMO's XML inputs, plain or gzip-compressed, with one-line errors naming the file.

SUMO reads every input (configuration, network, route and additional files) compressed with gzip as well as
plain, whatever the file is called. So does this module: it looks at the first two bytes (the gzip magic number
``1f 8b``), not at the name. Every XML file of a scenario is read through :func:`parse_xml` or
:func:`check_xml`; errors are :class:`ScenarioError` with one line naming the file and what is wrong.
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO, cast

from isac_cosim.errors import ScenarioError

GZIP_MAGIC = b"\x1f\x8b"


def is_gzip(path: Path) -> bool:
    """Whether the file starts with the gzip magic number."""
    with open(path, "rb") as f:
        return f.read(2) == GZIP_MAGIC


def open_xml(path: Path) -> BinaryIO:
    """The file opened for reading in binary mode, decompressed on the fly if it is gzipped."""
    if is_gzip(path):
        return cast(BinaryIO, gzip.open(path, "rb"))
    return open(path, "rb")


def _read_errors(path: Path, what: str, exc: Exception) -> ScenarioError:
    if isinstance(exc, ET.ParseError):
        return ScenarioError(f"{path}: malformed XML ({exc}); fix the file or regenerate it")
    if isinstance(exc, (gzip.BadGzipFile, EOFError, zlib.error)):
        return ScenarioError(f"{path}: broken gzip data in the {what} ({exc}); recompress or regenerate it")
    reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
    return ScenarioError(f"{path}: cannot read the {what} ({reason})")


def _require_file(path: Path, what: str) -> None:
    if not path.is_file():
        raise ScenarioError(f"{path}: {what} not found")


def parse_xml(path: Path, what: str) -> ET.Element:
    """The root element of an XML file, plain or gzipped. ``what`` names the file's role in error messages."""
    _require_file(path, what)
    try:
        with open_xml(path) as f:
            return ET.parse(f).getroot()
    except (ET.ParseError, OSError, EOFError, zlib.error) as exc:
        raise _read_errors(path, what, exc) from None


def iter_top_level(path: Path, what: str) -> Iterator[ET.Element]:
    """The children of the root element, one at a time, each complete with its subtree; plain or gzipped.

    Streams the file: an element is cleared once the caller has moved on, so a large file (an additional file
    full of polygons, a day of demand) never sits in memory as a whole. Copy what you keep (``dict(el.attrib)``).
    """
    _require_file(path, what)
    try:
        with open_xml(path) as f:
            depth = 0
            root: ET.Element | None = None
            for event, el in ET.iterparse(f, events=("start", "end")):
                if event == "start":
                    depth += 1
                    root = el if root is None else root
                    continue
                depth -= 1
                if depth == 1:
                    yield el
                    el.clear()
                    if root is not None:
                        root.clear()
    except (ET.ParseError, OSError, EOFError, zlib.error) as exc:
        raise _read_errors(path, what, exc) from None


def check_xml(path: Path, what: str) -> str:
    """Check that a file, plain or gzipped, is well-formed XML without keeping its tree; returns the root tag.

    For large files that are read elsewhere (the network, by sumolib and SUMO): the parse streams and clears the
    elements it has seen, so memory stays small.
    """
    _require_file(path, what)
    root_tag = ""
    try:
        with open_xml(path) as f:
            for event, el in ET.iterparse(f, events=("start", "end")):
                if event == "start":
                    root_tag = root_tag or el.tag
                else:
                    el.clear()
    except (ET.ParseError, OSError, EOFError, zlib.error) as exc:
        raise _read_errors(path, what, exc) from None
    return root_tag
