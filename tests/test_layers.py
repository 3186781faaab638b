"""The import layering of ARCHITECTURE.md, checked over every module of ``isac_cosim`` and ``agents``.

Each module gets the rank of its layer (bottom up; the longest matching package or module name in
:data:`LAYERS` wins, and the root ``isac_cosim`` names only ``isac_cosim/__init__.py``, so a new top-level module
has no rank until it is given one):

    0  base       isac_cosim (version only), errors, config, signals, growable, and the shared helpers jsonio
                  (strict JSON), files (hashes, atomic writes), threads (thread pinning), workers (pipe workers)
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

Third-party packages are allowed per layer (:data:`THIRD_PARTY`): libsumo only in ``traffic/sumo.py``, the learning
stack (torch, torchrl, tensordict) only in ``agents`` and the TorchRL adapter, PettingZoo and Gymnasium only in the
PettingZoo adapter, mcap only in ``recording/``, matplotlib and pandas only in ``experiments/``; NumPy everywhere.
"""

from __future__ import annotations

import ast
import shutil
import sys
from pathlib import Path

import pytest

from scenario_paths import REPO

LAYERS: dict[str, int] = {
    "isac_cosim": 0, "isac_cosim.errors": 0, "isac_cosim.config": 0, "isac_cosim.signals": 0,
    "isac_cosim.growable": 0, "isac_cosim.jsonio": 0, "isac_cosim.files": 0, "isac_cosim.threads": 0,
    "isac_cosim.workers": 0,
    "isac_cosim.radio": 1, "isac_cosim.voi": 1, "isac_cosim.safety": 1, "isac_cosim.traffic": 1,
    "isac_cosim.sim": 2,
    "isac_cosim.control": 3,
    "isac_cosim.env": 4, "isac_cosim.recording": 4,
    "agents": 5,
    "isac_cosim.runner": 6, "isac_cosim.report": 6, "isac_cosim.cli": 6, "isac_cosim.cliargs": 6,
    "isac_cosim.experiments": 6, "isac_cosim.testing": 6, "isac_cosim.recording.cli": 6,
}
"""Layer rank of each package or module (the longest matching name decides; see :data:`EXACT`)."""

EXACT = frozenset({"isac_cosim"})
"""Names in the tables that match only the module of that name, not the modules below it: the root package holds
modules of every layer, each listed on its own."""

EVERYWHERE = frozenset({"numpy"})
"""Third-party packages every layer may import."""

THIRD_PARTY: dict[str, frozenset[str]] = {
    "isac_cosim.config": frozenset({"yaml"}),
    "isac_cosim.threads": frozenset({"threadpoolctl"}),
    "isac_cosim.traffic": frozenset({"sumolib", "scipy"}),
    "isac_cosim.traffic.sumo": frozenset({"libsumo", "traci"}),
    "isac_cosim.sim": frozenset({"numba"}),
    "isac_cosim.voi": frozenset({"numba"}),
    "isac_cosim.env.pettingzoo": frozenset({"pettingzoo", "gymnasium"}),
    "isac_cosim.env.torchrl": frozenset({"torch", "torchrl", "tensordict"}),
    "isac_cosim.recording": frozenset({"mcap", "mcap_protobuf", "google", "foxglove_schemas_protobuf"}),
    "isac_cosim.recording.cli": frozenset({"rich"}),
    "agents": frozenset({"torch", "torchrl", "tensordict", "rich"}),
    "isac_cosim.cli": frozenset({"yaml"}),
    "isac_cosim.report": frozenset({"rich"}),
    "isac_cosim.experiments": frozenset({"matplotlib", "pandas", "pyarrow", "ray", "rich", "scipy", "yaml"}),
}
"""Third-party packages (top-level import names; ``google`` is protobuf) a package or module may import besides
:data:`EVERYWHERE`: a module may import what every matching name allows (``traffic/sumo.py`` what ``traffic/``
allows and libsumo)."""

PACKAGES = ("isac_cosim", "agents")
INDEPENDENT_SIBLINGS = {1, 4}
"""Ranks whose packages never import each other (physics, traffic; env, recording). In the others a module may
import any module of its rank (e.g. config imports errors, cli imports runner), as long as no cycle forms."""


def _matches(name: str, module: str) -> bool:
    """Whether the table entry ``name`` covers ``module``: the module itself or, unless in :data:`EXACT`, one below
    it."""
    return module == name or (name not in EXACT and module.startswith(name + "."))


def _prefix(module: str) -> str | None:
    """The longest :data:`LAYERS` entry covering ``module``; None for an unranked module."""
    names = [name for name in LAYERS if _matches(name, module)]
    return max(names, key=len) if names else None


def rank(module: str) -> int | None:
    prefix = _prefix(module)
    return None if prefix is None else LAYERS[prefix]


def unit(module: str) -> str | None:
    """The package (or module) an import must stay inside when it does not go down a layer."""
    return _prefix(module)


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


def unranked(root: Path = REPO) -> list[str]:
    """One line for every module no :data:`LAYERS` entry covers."""
    return [f"{module} ({path.relative_to(root)}) has no layer: give it, or its package, a rank in LAYERS"
            for module, path in module_files(root).items() if rank(module) is None]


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
    """Upward and sideways imports, and module-level imports of ``agents`` from ``isac_cosim``. Unranked modules
    are left to :func:`unranked`."""
    bad = []
    for module, edges in graph.items():
        for target, line, top in edges:
            r_from, r_to = rank(module), rank(target)
            if r_from is None or r_to is None:
                continue
            sideways = r_to == r_from and r_to in INDEPENDENT_SIBLINGS and unit(target) != unit(module)
            if r_to > r_from or sideways:
                bad.append(f"{module}:{line} imports {target} (layer {r_to} from layer {r_from})")
            if module.startswith("isac_cosim") and target.startswith("agents") and top:
                bad.append(f"{module}:{line} imports {target} at module level")
    return bad


def third_party_of(path: Path) -> list[tuple[str, int]]:
    """(top-level package, line) for every import of a package that is neither the standard library nor ours, at
    any depth of ``path`` (function-local and ``TYPE_CHECKING`` imports included)."""
    found: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        else:
            continue
        for name in names:
            top = name.partition(".")[0]
            if top and top not in sys.stdlib_module_names and top not in PACKAGES:
                found.append((top, node.lineno))
    return found


def allowed_third_party(module: str) -> frozenset[str]:
    """What ``module`` may import: :data:`EVERYWHERE` and what every matching :data:`THIRD_PARTY` entry allows."""
    return EVERYWHERE.union(*(pkgs for name, pkgs in THIRD_PARTY.items() if _matches(name, module)))


def third_party_violations(root: Path = REPO) -> list[str]:
    """One line for every import of a third-party package its module's layer does not allow."""
    bad = []
    for module, path in module_files(root).items():
        allowed = allowed_third_party(module)
        for package, line in third_party_of(path):
            if package not in allowed:
                where = sorted(name for name, pkgs in THIRD_PARTY.items() if package in pkgs)
                bad.append(f"{module}:{line} imports {package}, which "
                           + (f"only {', '.join(where)} may import" if where else "no layer may import")
                           + " (THIRD_PARTY)")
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


def copy_tree(tmp_path: Path) -> Path:
    """A copy of both packages under ``tmp_path``, for the mutation tests."""
    for package in PACKAGES:
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def inject(path: Path, statement: str) -> None:
    """Append a function holding ``statement`` (a function-local import) to ``path``."""
    path.write_text(path.read_text() + f"\n\ndef _injected():\n    {statement}  # noqa: F401\n")


def test_every_module_has_a_layer():
    assert unranked() == []


def test_the_tables_name_existing_modules():
    """A renamed or deleted module must not leave an entry (and its exception) behind."""
    modules = module_files()
    stale = [name for name in {**LAYERS, **THIRD_PARTY} if not any(_matches(name, m) for m in modules)]
    assert stale == []


def test_no_upward_or_sideways_imports():
    assert layer_violations(import_graph()) == []


def test_third_party_imports_stay_in_their_layers():
    assert third_party_violations() == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_an_unranked_module_is_caught(tmp_path):
    """The checker itself: a new top-level module is not ranked by the root package's entry."""
    root = copy_tree(tmp_path)
    (root / "isac_cosim" / "newthing.py").write_text('"""New."""\n\nfrom isac_cosim import config  # noqa: F401\n')
    assert unranked(root) == ["isac_cosim.newthing (isac_cosim/newthing.py) has no layer: give it, or its package, "
                              "a rank in LAYERS"]
    assert layer_violations(import_graph(root)) == []  # the other checks pass over it instead of failing on it


@pytest.mark.parametrize("module,target", [("isac_cosim.radio.slot", "isac_cosim.sim.loop"),
                                           ("isac_cosim.sim.loop", "isac_cosim.env.core"),
                                           ("isac_cosim.traffic.sumo", "isac_cosim.radio.geometry")])
def test_an_injected_upward_import_is_caught(tmp_path, module, target):
    """The checker itself: copy the tree, add one function-local import that goes up (or sideways), expect a
    violation naming it."""
    root = copy_tree(tmp_path)
    inject(module_files(root)[module], f"import {target}")
    bad = layer_violations(import_graph(root))
    assert any(v.startswith(f"{module}:") and target in v for v in bad)


@pytest.mark.parametrize("module,statement,package", [
    ("isac_cosim.radio.slot", "import libsumo", "libsumo"),
    ("isac_cosim.traffic.scenario", "import traci.constants", "traci"),
    ("isac_cosim.env.core", "from torch import nn", "torch"),
    ("isac_cosim", "import matplotlib.pyplot", "matplotlib"),
    ("isac_cosim.safety", "import pandas", "pandas"),
])
def test_an_injected_third_party_import_is_caught(tmp_path, module, statement, package):
    """The checker itself: a function-local import of a package outside its layers, expect a violation naming the
    module and the package."""
    root = copy_tree(tmp_path)
    inject(module_files(root)[module], statement)
    bad = third_party_violations(root)
    assert [v for v in bad if v.startswith(f"{module}:") and f" imports {package}," in v], bad


def test_an_injected_cycle_is_caught(tmp_path):
    root = copy_tree(tmp_path)
    inject(module_files(root)["isac_cosim.safety"], "from isac_cosim import config")
    inject(module_files(root)["isac_cosim.config"], "import isac_cosim.safety")
    assert ["isac_cosim.config", "isac_cosim.safety"] in cycles(import_graph(root))
