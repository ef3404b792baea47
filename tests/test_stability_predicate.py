"""One stability predicate (issue 26): engines.lti decides whether poles are stable, with one
documented tolerance (STABILITY_TOL). No engine module compares pole moduli or real parts against
1 / 0 itself, except the few places below that need a different test on purpose."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from engines import lti, poly
from engines.data import DataError

ROOT = Path(__file__).resolve().parents[1]

#: deliberate exceptions, "path: source of the comparison" -> why it is not the stability predicate
ALLOWED = {
    "engines/scenarios.py: np.abs(roots(rst.R)) <= R_ROOT_BOUND":
        "R may have roots ON the unit circle (an integrator) for the r1 reference",
    "engines/experiment/run.py: np.abs(np.roots(controller.R)) <= R_ROOT_BOUND": "the same rule (scenarios)",
    "engines/scenarios.py: abs(c) >= 1.0": "argument check of noise_pole (strictly inside (-1, 1))",
    "engines/orttool/bases.py: abs(a) >= 1": "argument check: a basis pole must lie strictly inside the disc",
    "engines/orttool/bases.py: abs(a) >= 1.0": "argument check of the basis sections (same rule)",
    "engines/closid/factors.py: np.abs(roots[k - 1]) >= 1 - 1e-7":
        "a common zero ON the unit circle (coprime factorisation), not a stability test",
    "engines/closid/mimo_algebra.py: abs(T[k, k - 1]) > 0": "a Schur sub-diagonal entry (a 2x2 block), not a pole",
    "engines/robust/rst.py: np.abs(c0) > 0": "a nonzero coefficient, not a pole",
    "engines/robust/rst.py: np.abs(G) > 0": "a nonzero frequency response, not a pole",
    "engines/freqid/formats.py: corner.real > 0": "an infinite corner of a Touchstone matrix, not a pole",
    "engines/estimate/arx.py: np.abs(r) > 1":
        "enforce step: roots outside the circle are reflected (1 / conj r) on purpose",
    "engines/freqid/vf.py: np.abs(zb) > 1": "enforce step: poles outside the circle are reflected",
    "engines/freqid/vf.py: np.abs(zb) >= 1 - 1e-9":
        "enforce step: reflected poles on the boundary (within STABILITY_TOL) pulled 1e-6 inside",
}


def _is_modulus_or_real(node: ast.AST) -> bool:
    """abs(x), np.abs(x), np.absolute(x), np.hypot(a, b), x.real, np.real(x) (maybe inside max/all)."""
    if isinstance(node, ast.Attribute) and node.attr == "real":
        return True
    if isinstance(node, ast.Call):
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        if name in ("abs", "absolute", "hypot", "real"):
            return True
        if name in ("max", "min", "amax", "amin") and node.args:
            return _is_modulus_or_real(node.args[0])
    return False


def _is_boundary(node: ast.AST) -> bool:
    """1, 0, 1 +- something, a *_RADIUS / *_BOUND / *_LIMIT / *_MARGIN name (a home-made tolerance)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and node.value in (0, 1):
        return True
    if isinstance(node, ast.UnaryOp):
        return _is_boundary(node.operand)
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
        return _is_boundary(node.left)
    if isinstance(node, ast.Name):
        return node.id.endswith(("_RADIUS", "_BOUND", "_LIMIT", "_MARGIN", "_STAB"))
    return False


def stability_comparisons(path: Path) -> list[str]:
    src = path.read_text(encoding="utf-8")
    out = []
    for node in ast.walk(ast.parse(src)):
        if not isinstance(node, ast.Compare) or len(node.ops) != 1:
            continue
        if not isinstance(node.ops[0], (ast.Lt, ast.LtE, ast.Gt, ast.GtE)):
            continue
        a, b = node.left, node.comparators[0]
        if (_is_modulus_or_real(a) and _is_boundary(b)) or (_is_modulus_or_real(b) and _is_boundary(a)):
            out.append(f"{path.relative_to(ROOT)}: {ast.get_source_segment(src, node)}")
    return out


def _engine_files():
    return [p for p in sorted((ROOT / "engines").rglob("*.py")) if p != ROOT / "engines" / "lti.py"]


def test_no_home_made_stability_test_in_engines():
    found = {c for p in _engine_files() for c in stability_comparisons(p)}
    assert found - set(ALLOWED) == set(), "use engines.lti.stable_poles / is_stable_discrete / is_stable_continuous"
    assert set(ALLOWED) - found == set(), "stale allow-list entry"


def test_the_scan_finds_bare_comparisons(tmp_path, monkeypatch):
    probe = ROOT / "engines" / "probe.py"
    text = "ok = np.abs(p) < 1\nok2 = p.real < 0\nok3 = max(abs(z)) >= 1.0 - 1e-9\nfine = abs(x) < 3\n"
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: text)
    assert [c.split(": ", 1)[1] for c in stability_comparisons(probe)] == [
        "np.abs(p) < 1", "p.real < 0", "max(abs(z)) >= 1.0 - 1e-9"]


# ----------------------------------------------------------------------------------------------
# the predicate at its boundary
# ----------------------------------------------------------------------------------------------
TOL = lti.STABILITY_TOL


@pytest.mark.parametrize("r, stable", [(1 - 10 * TOL, True), (1 - TOL / 10, False), (1 - TOL, False),
                                       (1.0, False), (1 + TOL, False), (0.0, True)])
def test_discrete_boundary(r, stable):
    for angle in (0.0, 1.0, np.pi):
        z = r * np.exp(1j * angle)
        assert lti.is_stable_discrete([z]) is stable
        assert bool(lti.stable_poles([z], discrete=True)[0]) is stable
        assert poly.is_stable_poly(np.real(np.poly([z, np.conj(z)])) if angle else [1.0, -z.real]) is stable


@pytest.mark.parametrize("damping, stable", [(10 * TOL, True), (TOL / 10, False), (0.0, False), (-TOL, False)])
def test_continuous_boundary_is_relative(damping, stable):
    for speed in (1e-3, 1.0, 1e4):   # the same damping ratio at any pole speed
        s = speed * (-damping + 1j * np.sqrt(1 - damping ** 2))
        assert lti.is_stable_continuous([s, np.conj(s)]) is stable


def test_no_poles_is_stable_and_unstable_poles_are_the_rest():
    assert lti.is_stable_discrete([]) and lti.is_stable_continuous([])
    np.testing.assert_array_equal(lti.unstable_poles([0.5, 1.0, -2.0]), [1.0, -2.0])
    np.testing.assert_array_equal(lti.unstable_poles([-1.0, 0.0, 2j], discrete=False), [0.0, 2j])


def test_predicate_rejects_bad_input():
    with pytest.raises(DataError, match="discrete"):
        lti.stable_poles([0.5], discrete="yes")
    with pytest.raises(DataError, match="p"):
        lti.is_stable_discrete([[0.5, "a"]])
