"""Exit 0 when this checkout is already installed as it would be by ``pip install -e '.[EXTRA]'``.

scripts/test.sh runs it (with ``python3 -I``: the checkout's own ``identboard.egg-info`` is not
on the path) before pip: the resolve of an already satisfied install took ~11 s of the quick
suite's 100. Anything not certain sends the script on to pip: identboard not installed, or
installed from another directory or not editable; its metadata older than pyproject.toml; a
requirement of the project or of the extra (one level of a requirement's own extras included)
missing or at a version outside its range.

    python3 -I scripts/deps_ok.py test && echo "nothing to install"
"""
from __future__ import annotations

import importlib.metadata as md
import json
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _satisfied(spec: str, extra_of: str | None = None) -> bool:
    from packaging.requirements import Requirement

    req = Requirement(spec)
    env = {"extra": extra_of} if extra_of else {"extra": ""}
    if req.marker is not None and not req.marker.evaluate(env):
        return True   # not for this platform (or not for this extra)
    try:
        version = md.version(req.name)
    except md.PackageNotFoundError:
        return False
    if not req.specifier.contains(version, prereleases=True):
        return False
    # e.g. dask[distributed]: its requirements for that extra (the marker decides which apply)
    return all(_satisfied(sub, extra) for extra in req.extras for sub in md.requires(req.name) or [])


def installed_here(extra: str) -> bool:
    """True when identboard is installed editable from this checkout with every requirement met."""
    try:
        dist = md.distribution("identboard")
        url = json.loads(dist.read_text("direct_url.json") or "{}")
    except (md.PackageNotFoundError, json.JSONDecodeError):
        return False
    if not url.get("dir_info", {}).get("editable") or url.get("url") != ROOT.as_uri():
        return False
    metadata = Path(str(dist.locate_file(""))) / f"identboard-{dist.version}.dist-info" / "METADATA"
    pyproject = ROOT / "pyproject.toml"
    if not metadata.is_file() or metadata.stat().st_mtime < pyproject.stat().st_mtime:
        return False
    project = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]
    if dist.version != project["version"]:
        return False
    specs = list(project["dependencies"]) + list(project.get("optional-dependencies", {}).get(extra, []))
    return all(_satisfied(s) for s in specs)


if __name__ == "__main__":
    try:
        ok = installed_here(sys.argv[1] if len(sys.argv) > 1 else "test")
    except Exception:   # anything unexpected: let pip decide
        ok = False
    sys.exit(0 if ok else 1)
