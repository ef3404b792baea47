"""scripts/deps_ok.py: scripts/test.sh skips pip only when the install is certainly complete."""
import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("deps_ok", ROOT / "scripts" / "deps_ok.py")
deps_ok = importlib.util.module_from_spec(spec)
spec.loader.exec_module(deps_ok)


def test_requirements_are_checked_by_name_range_marker_and_extra():
    assert deps_ok._satisfied(f"numpy=={np.__version__}")
    assert not deps_ok._satisfied("numpy>=999")
    assert not deps_ok._satisfied("no-such-package-identboard>=1")
    assert deps_ok._satisfied('no-such-package-identboard>=1; sys_platform == "no-such-platform"')
    assert deps_ok._satisfied("dask[distributed]>=2024.1")       # the test extra installs distributed


def test_a_checkout_elsewhere_or_a_newer_pyproject_is_not_taken_as_installed(tmp_path, monkeypatch):
    monkeypatch.setattr(deps_ok, "ROOT", tmp_path)              # identboard is not installed from there
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "identboard"\nversion = "0.1.0"\ndependencies = []\n')
    assert not deps_ok.installed_here("test")
