"""Docstrings on the public names of the package (STYLE: code read by researchers who extend it).

Public: a module, and every class, function and method whose name does not start with ``_``. A method that
overrides a documented method of a project base class (a baseline's ``priority``, an encoder's ``encode``) or of the
policy protocol inherits its docstring, as ``help()`` shows it; the ``@overload`` signatures of a function are not
names of their own (its implementation carries the docstring). At least 90 % of the public names are documented.
"""

from __future__ import annotations

import ast
from pathlib import Path

from scenario_paths import REPO

PACKAGES = ("isac_cosim", "agents")
MIN_SHARE = 0.90


def _classes(root: Path) -> dict[str, ast.ClassDef]:
    out: dict[str, ast.ClassDef] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ClassDef):
                    out.setdefault(node.name, node)
    return out


def _documented_in_bases(cls: ast.ClassDef, name: str, classes: dict[str, ast.ClassDef], seen: set[str]) -> bool:
    for base in cls.bases:
        base_name = base.id if isinstance(base, ast.Name) else base.attr if isinstance(base, ast.Attribute) else None
        if base_name is None or base_name in seen or base_name not in classes:
            continue
        seen.add(base_name)
        parent = classes[base_name]
        for node in parent.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == name:
                if ast.get_docstring(node):
                    return True
        if _documented_in_bases(parent, name, classes, seen):
            return True
    return False


def _is_overload(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any((isinstance(d, ast.Name) and d.id == "overload")
               or (isinstance(d, ast.Attribute) and d.attr == "overload") for d in node.decorator_list)


def undocumented(root: Path = REPO) -> tuple[list[str], int]:
    """(the public names without a docstring, the number of public names) of the packages under ``root``."""
    classes = _classes(root)
    classes.setdefault("Policy", classes.get("Policy"))  # the protocol of sim/types.py documents the policy methods
    missing: list[str] = []
    total = 0
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            rel = path.relative_to(root)
            total += 1
            if not ast.get_docstring(tree):
                missing.append(f"{rel}: module")

            def visit(body: list[ast.stmt], cls: ast.ClassDef | None, rel: Path = rel) -> None:
                nonlocal total
                for node in body:
                    if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                        continue
                    if node.name.startswith("_") or (not isinstance(node, ast.ClassDef) and _is_overload(node)):
                        continue
                    total += 1
                    documented = bool(ast.get_docstring(node))
                    if not documented and cls is not None and not isinstance(node, ast.ClassDef):
                        documented = _documented_in_bases(cls, node.name, classes, set()) or (
                            "Policy" in classes and any(
                                isinstance(n, ast.FunctionDef) and n.name == node.name and ast.get_docstring(n)
                                for n in classes["Policy"].body))
                    if not documented:
                        missing.append(f"{rel}:{node.lineno} {(cls.name + '.') if cls else ''}{node.name}")
                    if isinstance(node, ast.ClassDef):
                        visit(node.body, node)

            visit(tree.body, None)
    return missing, total


def test_at_least_90_percent_of_the_public_names_have_a_docstring():
    missing, total = undocumented()
    share = 1.0 - len(missing) / total
    assert share >= MIN_SHARE, f"{share:.1%} of {total} public names documented; missing:\n" + "\n".join(missing)


def test_the_count_sees_a_new_undocumented_function(tmp_path):
    import shutil

    for package in PACKAGES:
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    before, total = undocumented(tmp_path)
    path = tmp_path / "isac_cosim" / "safety.py"
    path.write_text(path.read_text() + "\n\ndef injected_public_helper(x):\n    return x\n")
    after, total_after = undocumented(tmp_path)
    assert total_after == total + 1
    assert [m for m in after if m not in before] == [f"isac_cosim/safety.py:{len(path.read_text().splitlines()) - 1}"
                                                      " injected_public_helper"]
