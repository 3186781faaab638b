"""The import layering of ARCHITECTURE.md, checked over every module of ``isac_cosim`` and ``agents``.

Each module gets the rank of its layer (bottom up, most specific prefix wins):

    0  base       isac_cosim (version only), errors, config, signals, growable
    1  physics    radio/, voi/, safety (pure)        traffic/ (SUMO coupling)
    2  core       sim/ (the loop, perception, selection, policy-facing types, records)
    3  control    control/ (controller, planning)
    4  adapters   env/, recording/
    5  agents     agents/ (baselines, checkpoints, MADDPG)
    6  app        runner, report, cli, cliargs, experiments/, and the command modules recording/cli

An import may only go to a lower rank or stay in its rank; in ranks 1 and 4 it must stay inside its own package
(``radio`` modules import ``radio`` modules; ``radio`` never imports ``traffic`` or ``voi``, ``env`` never imports
``recording``). Every
import counts: module level, inside functions and under ``TYPE_CHECKING``, so a function-local import cannot hide an
upward import or a cycle. The module graph must be acyclic. ``isac_cosim`` imports ``agents`` only inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from scenario_paths import REPO

LAYERS: dict[str, int] = {
    "isac_cosim": 0, "isac_cosim.errors": 0, "isac_cosim.config": 0, "isac_cosim.signals": 0,
    "isac_cosim.growable": 0,
    "isac_cosim.radio": 1, "isac_cosim.voi": 1, "isac_cosim.safety": 1, "isac_cosim.traffic": 1,
    "isac_cosim.sim": 2,
    "isac_cosim.control": 3,
    "isac_cosim.env": 4, "isac_cosim.recording": 4,
    "agents": 5,
    "isac_cosim.runner": 6, "isac_cosim.report": 6, "isac_cosim.cli": 6, "isac_cosim.cliargs": 6,
    "isac_cosim.experiments": 6, "isac_cosim.recording.cli": 6,
}
"""Layer rank of each module prefix (the longest matching prefix decides)."""

PACKAGES = ("isac_cosim", "agents")
INDEPENDENT_SIBLINGS = {1, 4}
"""Ranks whose packages never import each other (physics, traffic; env, recording). In the others a module may
import any module of its rank (e.g. config imports errors, cli imports runner), as long as no cycle forms."""


def _prefix(module: str) -> str:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        if name in LAYERS:
            return name
    raise KeyError(module)


def rank(module: str) -> int:
    return LAYERS[_prefix(module)]


def unit(module: str) -> str:
    """The package (or module) an import must stay inside when it does not go down a layer."""
    prefix = _prefix(module)
    return prefix if prefix != "isac_cosim" else module


def module_files(root: Path = REPO) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def imports_of(path: Path, module: str, known: set[str]) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for every import of a project module in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    top_level = {id(node) for node in tree.body}
    for node in tree.body:  # imports under a top-level `if TYPE_CHECKING:` or `try:` count as module level
        if isinstance(node, (ast.If, ast.Try)):
            top_level.update(id(n) for n in ast.walk(node))
    found: list[tuple[str, int, bool]] = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        for name in names:
            target = name
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != module:
                found.append((target, node.lineno, id(node) in top_level))
    return found


def import_graph(root: Path = REPO) -> dict[str, list[tuple[str, int, bool]]]:
    files = module_files(root)
    known = set(files)
    return {m: imports_of(p, m, known) for m, p in files.items()}


def layer_violations(graph: dict[str, list[tuple[str, int, bool]]]) -> list[str]:
    bad = []
    for module, edges in graph.items():
        for target, line, top in edges:
            r_from, r_to = rank(module), rank(target)
            sideways = r_to == r_from and r_to in INDEPENDENT_SIBLINGS and unit(target) != unit(module)
            if r_to > r_from or sideways:
                bad.append(f"{module}:{line} imports {target} (layer {r_to} from layer {r_from})")
            if module.startswith("isac_cosim") and target.startswith("agents") and top:
                bad.append(f"{module}:{line} imports {target} at module level")
    return bad


def cycles(graph: dict[str, list[tuple[str, int, bool]]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w, _, _ in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_module_has_a_layer():
    unassigned = [m for m in module_files() if not any(m == p or m.startswith(p + ".") for p in LAYERS)]
    assert not unassigned


def test_no_upward_or_sideways_imports():
    assert layer_violations(import_graph()) == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize("module,target", [("isac_cosim.radio.slot", "isac_cosim.sim.loop"),
                                           ("isac_cosim.sim.loop", "isac_cosim.env.core"),
                                           ("isac_cosim.traffic.sumo", "isac_cosim.radio.geometry")])
def test_an_injected_upward_import_is_caught(tmp_path, module, target):
    """The checker itself: copy the tree, add one function-local import that goes up (or sideways), expect a
    violation naming it."""
    import shutil

    for package in PACKAGES:
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    path = module_files(tmp_path)[module]
    path.write_text(path.read_text() + f"\n\ndef _injected():\n    import {target}  # noqa: F401\n")
    bad = layer_violations(import_graph(tmp_path))
    assert any(v.startswith(f"{module}:") and target in v for v in bad)


def test_an_injected_cycle_is_caught(tmp_path):
    import shutil

    for package in PACKAGES:
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    path = module_files(tmp_path)["isac_cosim.safety"]
    path.write_text(path.read_text() + "\n\ndef _injected():\n    from isac_cosim import config  # noqa: F401\n")
    cfg = module_files(tmp_path)["isac_cosim.config"]
    cfg.write_text(cfg.read_text() + "\n\ndef _injected():\n    import isac_cosim.safety  # noqa: F401\n")
    assert ["isac_cosim.config", "isac_cosim.safety"] in cycles(import_graph(tmp_path))
