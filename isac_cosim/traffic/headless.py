"""A copy of the user's ``.sumocfg`` that command-line SUMO accepts: without its ``gui_only`` section.

The co-simulation runs SUMO headless. Options for sumo-gui, which configurations keep in a ``<gui_only>``
section, make command-line SUMO refuse to start when it does not know them (``osg-view``) or when they name a
file that is not there (``gui-settings-file``). :func:`gui_options` lists them; :func:`headless_config` writes
the configuration without them into a temporary directory, for the time SUMO needs to read it, and yields its path.

SUMO resolves relative paths in a configuration against the configuration's folder, so the copy makes the value
of every file-typed option absolute. Which options are file-typed is SUMO's own answer: the options of type
``fileOptionType`` in the schema that ``sumo --save-schema`` writes (read once per process). Special file
names (``stdout``, ``stderr``, ``-``, ``nul``) and ``host:port`` sockets are kept as they are.
"""

from __future__ import annotations

import functools
import re
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.xmlio import parse_xml

GUI_SECTION = "gui_only"

SPECIAL_FILE_NAMES = frozenset({"stdout", "stderr", "-", "nul", "NUL"})

_SOCKET = re.compile(r"^[\w.-]+:\d+$")


def gui_options(root: ET.Element) -> tuple[str, ...]:
    """Names of the options in the ``gui_only`` section(s) of a configuration's root element."""
    return tuple(opt.tag for section in root if section.tag == GUI_SECTION for opt in section)


@functools.lru_cache(maxsize=1)
def file_options() -> frozenset[str]:
    """SUMO's file-typed options (``fileOptionType`` in the schema of ``sumo --save-schema``)."""
    import sumolib

    with tempfile.TemporaryDirectory(prefix="isac-cosim-schema-") as tmp:
        schema = Path(tmp) / "sumo.xsd"
        proc = subprocess.run([sumolib.checkBinary("sumo"), "--save-schema", str(schema)], capture_output=True,
                              text=True, timeout=60)
        if proc.returncode != 0 or not schema.is_file():
            message = " ".join((proc.stderr or proc.stdout).split()) or f"exit code {proc.returncode}"
            raise ScenarioError(f"cannot ask SUMO for its options (sumo --save-schema: {message})")
        root = ET.parse(schema).getroot()
    return frozenset(el.attrib["name"] for el in root.iter() if el.attrib.get("type") == "fileOptionType"
                     and "name" in el.attrib)


def _absolute(value: str, base: Path) -> str:
    def one(path: str) -> str:
        path = path.strip()
        if not path or path in SPECIAL_FILE_NAMES or _SOCKET.match(path) or Path(path).is_absolute():
            return path
        return str((base / path).resolve())

    return ",".join(one(p) for p in value.split(","))


def headless_text(sumocfg: Path, file_option_names: frozenset[str]) -> str:
    """The configuration without its gui_only section(s), with the values of file-typed options made absolute."""
    root = parse_xml(sumocfg, "SUMO configuration")
    base = sumocfg.parent
    for section in [s for s in root if s.tag == GUI_SECTION]:
        root.remove(section)
    for el in root.iter():
        if el.tag in file_option_names and "value" in el.attrib:
            el.attrib["value"] = _absolute(el.attrib["value"], base)
    return ET.tostring(root, encoding="unicode")


@contextmanager
def headless_config(sumocfg: Path, dropped: tuple[str, ...]) -> Iterator[Path]:
    """The configuration to start SUMO with: ``sumocfg`` itself if nothing is ``dropped``, else a headless copy in
    a temporary directory that is removed when the block ends (SUMO reads its configuration once, at start)."""
    if not dropped:
        yield sumocfg
        return
    with tempfile.TemporaryDirectory(prefix="isac-cosim-") as tmp:
        copy = Path(tmp) / f"{sumocfg.stem}.headless.sumocfg"
        copy.write_text(headless_text(sumocfg, file_options()), encoding="utf-8")
        yield copy
