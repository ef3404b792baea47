"""No hidden shared state in the engines (issue 26): no module-level mutable cache (a dict, list
or set filled at run time); caches are functools.lru_cache with a maxsize."""
from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_level_containers(path: Path) -> list[str]:
    """Module-level names bound to an empty dict / list / set (what a cache starts as)."""
    out = []
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        value = node.value if isinstance(node, (ast.Assign, ast.AnnAssign)) else None
        empty = (isinstance(value, (ast.Dict, ast.List, ast.Set)) and not getattr(value, "keys", getattr(value, "elts", None))) \
            or (isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id in ("dict", "list", "set")
                and not value.args)
        target = node.targets[0] if isinstance(node, ast.Assign) else getattr(node, "target", None)
        if empty and not (isinstance(target, ast.Name) and target.id == "__all__"):
            out.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return out


def test_no_module_level_caches_in_engines():
    assert [h for p in sorted((ROOT / "engines").rglob("*.py")) for h in module_level_containers(p)] == []


def test_the_scan_finds_a_cache(monkeypatch):
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: "_C: dict = {}\nX = {'a': 1}\n_L = list()\n")
    probe = ROOT / "engines" / "probe.py"
    assert module_level_containers(probe) == ["engines/probe.py:1", "engines/probe.py:3"]


def test_the_caches_are_bounded():
    from engines import optimize
    from engines.freqid import vf, vf_realise

    for cached in (optimize._lower_mask, vf._gelsy_lwork, vf._sigma_index, vf_realise._modal_index):
        assert isinstance(cached, functools._lru_cache_wrapper) and cached.cache_info().maxsize
    flat, b = vf._sigma_index(1, 1)
    assert not b.flags.writeable   # shared between calls: read-only
