"""The import layers, checked by a tool (issue 26): ``lint-imports`` keeps the contracts of
``[tool.importlinter]`` in pyproject.toml (app above boards above engines, the engines' toolboxes
above the core, no import cycle inside engines, function-local imports included), and no module
imports a private name (``_x``) from a module of another package."""
from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept():
    pytest.importorskip("importlinter")
    exe = shutil.which("lint-imports")
    cmd = [exe] if exe else [sys.executable, "-m", "importlinter.cli"]
    res = subprocess.run(cmd + ["--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


def _package(module: str) -> str:
    """The package a module belongs to (``engines.freqid.ls`` -> ``engines.freqid``; a package's
    ``__init__``, or the package named: the package itself)."""
    if module.endswith(".__init__") or (ROOT / module.replace(".", "/")).is_dir():
        return module.removesuffix(".__init__")
    return module.rsplit(".", 1)[0]


def _module_of(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1] + ["__init__"]   # a package's __init__ belongs to the package itself
    return ".".join(parts)


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")[:-node.level]
    return ".".join(base + ([node.module] if node.module else []))


def private_imports(paths) -> list[str]:
    """``from X import _name`` where X lies outside the importing module's package."""
    out = []
    for path in paths:
        module = _module_of(path)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            src = _resolve(module, node)
            if not src.split(".")[0] in ("engines", "boards", "figures", "app"):
                continue   # third-party privates are viser_compat's business (issue 26 item 7)
            # from the importer's own package: a sibling module or the package's __init__
            if _package(src) == _package(module):
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno} from {src} import {alias.name}")
    return out


#: privates still imported across packages, renamed in the parallel split of the big engine files
#: and boards.io (issue 26): each entry goes when its name is public; a stale entry fails too
KNOWN = {
    "boards/io/lti.py: from boards.store import _is_rst",
    "boards/journal.py: from boards.io import _read_source",
}


def test_private_names_stay_in_their_package():
    files = [p for top in ("engines", "boards", "figures", "app") for p in sorted((ROOT / top).rglob("*.py"))]
    found = {f"{h.split(':')[0]}: {h.split(' ', 1)[1]}" for h in private_imports(files)}
    assert found - KNOWN == set(), "private names imported from another package"
    assert KNOWN - found == set(), "fixed: remove these from KNOWN"


def test_private_name_scan_finds_a_violation(tmp_path, monkeypatch):
    # the scan itself can fail: a module of engines.freqid importing a core private is found
    fake = ROOT / "engines" / "freqid" / "_layers_probe.py"
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: "from ..poly import _trim, roots\n")
    assert private_imports([fake]) == [f"{fake.relative_to(ROOT)}:1 from engines.poly import _trim"]
