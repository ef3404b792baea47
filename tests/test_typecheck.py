"""Type hints on the public functions of engines/, boards/ and app/, checked by mypy (issues 12, 26).

The configuration is ``[tool.mypy]`` in pyproject.toml (strictness documented there). The first test
runs mypy on engines/, boards/ and app/ and lists every error; the second checks that every public
function and method of the modules in ``ANNOTATED`` has annotations on all its parameters and its
return, so a new public name cannot slip in untyped (mypy alone would not check unannotated defs
for that).
"""
from __future__ import annotations

import ast
import importlib
import inspect
import tomllib
from pathlib import Path
from typing import Any, Callable, Iterator

import mypy.api  # the test extra of pyproject.toml installs it
import pytest

# the mypy runs share one incremental cache (.mypy_cache): under pytest-xdist they stay on one
# worker (scripts/test.sh runs --dist loadgroup), so no two processes write the cache at once
pytestmark = pytest.mark.xdist_group("mypy")

ROOT = Path(__file__).resolve().parent.parent

#: modules whose public functions and methods are fully annotated: every module of engines/, boards/
#: and app/ (test_annotated_lists_every_module_once checks that a new module is added here)
ANNOTATED = [
    "engines", "boards", "engines.types", "engines.freqid", "engines.freqid.ls",
    "engines.freqid.vf", "engines.freqid.vf_fit", "engines.freqid.vf_realise",
    "engines.freqid.problem", "engines.freqid.sk", "engines.freqid.partial_fraction",
    "engines.freqid.max_amplitude", "engines.optimize", "engines.evaluate", "engines.evaluate.common",
    "engines.evaluate.loop", "engines.evaluate.loop_mimo", "engines.evaluate.responses",
    "engines.evaluate.results", "engines.checks",
    "engines.correlation", "engines.data", "engines.estimate", "engines.estimate.structures",
    "engines.estimate.result", "engines.estimate.arx", "engines.estimate.pem",
    "engines.estimate.lagged", "engines.estimate.select", "engines.select", "engines.lti",
    "engines.mimo", "engines.orttool", "engines.orttool.gobf", "engines.orttool.bases",
    "engines.poly", "engines.reduce", "engines.scenarios", "engines.simulate", "engines.threads",
    "engines.estimate.subspace", "engines.estimate.validation", "engines.freqid.formats",
    "engines.freqid.weights", "engines.freqid.uncertainty", "engines.estimate.uncertainty",
    "engines.closid.mimo", "engines.closid", "engines.closid.siso", "engines.closid.mimo_algebra",
    "engines.closid.factors", "engines.closid.signals", "engines.closid.common",
    "engines.closid.two_stage_method", "engines.closid.indirect_method",
    "engines.closid.tailor_made_method", "engines.closid.coprime_method",
    "engines.closid.dual_youla_method", "engines.closid.spectral_method", "engines.robust",
    "engines.robust.design", "engines.robust.estimation", "engines.robust.internal_model",
    "engines.robust.region", "engines.robust.rst", "engines.robust.tables", "engines.display",
    "engines.experiment", "engines.experiment.signals", "engines.experiment.predict", "engines.experiment.design",
    "engines.experiment.run",
    "boards.board", "boards.items", "boards.icons", "boards.demo", "boards.store", "boards.selection",
    "boards.script", "boards.theta", "boards.tools_closid", "boards.tools_freqid", "boards.tools_orttool",
    "boards.tools_robust", "boards.tools_experiment",
    "boards.session", "boards.report", "boards.journal", "boards.autosave", "boards.undo", "boards.compute",
    "boards.io", "boards.io.export", "boards.io.frequency", "boards.io.lti", "boards.io.sources",
    "boards.io.text", "boards.io.time_data",
    "app", "app.__main__", "app.actions", "app.batch", "app.client", "app.desk", "app.faults", "app.guide",
    "app.jobs", "app.jupyter", "app.layout", "app.panel_base", "app.panel_closid", "app.panel_eval", "app.panel_freqid",
    "app.panel_openloop", "app.panel_orttool", "app.panel_experiment", "app.panel_robust", "app.scan_controls", "app.server",
    "app.sessions", "app.sidebar", "app.tokens", "app.types", "app.viser_compat", "app.words",
    "figures", "figures.closid", "figures.closid_mimo", "figures.common", "figures.data", "figures.freqid",
    "figures.experiment", "figures.models", "figures.orttool", "figures.plotly_compat", "figures.robust",
    "figures.selection", "figures.types", "figures.views",
]


def _public_functions(modname: str) -> Iterator[tuple[str, Callable[..., Any]]]:
    """(qualified name, function) of every public function of the module and public method of its
    public classes, counting only what the module itself defines (not re-exports, not inherited)."""
    mod = importlib.import_module(modname)
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj):
            for mname, member in vars(obj).items():
                # __init__ is public API too: its parameters are the constructor's
                if mname.startswith("_") and mname != "__init__":
                    continue
                if isinstance(member, (staticmethod, classmethod)):
                    member = member.__func__
                elif isinstance(member, property):
                    member = member.fget
                if inspect.isfunction(member):
                    yield f"{name}.{mname}", member


def _missing_annotations(func: Callable[..., Any]) -> list[str]:
    sig = inspect.signature(func, eval_str=False)
    missing = [p.name for i, p in enumerate(sig.parameters.values())
               if p.annotation is inspect.Parameter.empty and not (i == 0 and p.name in ("self", "cls"))]
    if sig.return_annotation is inspect.Signature.empty:
        missing.append("return")
    return missing


def _mypy(*paths: str) -> tuple[int, list[str], str]:
    """(exit status, error lines, stderr) of mypy with the project's configuration; without paths
    it checks the configured ``files`` (engines, boards, app). Incremental: the cache makes reruns fast."""
    stdout, stderr, status = mypy.api.run(["--config-file", str(ROOT / "pyproject.toml"), *paths])
    return status, [line for line in stdout.splitlines() if ": error:" in line], stderr


@pytest.mark.slow   # a mypy run (cold cache: tens of seconds): in the full run, not in --quick
def test_mypy_finds_no_error() -> None:
    status, errors, stderr = _mypy()
    assert status == 0 and not errors, (f"mypy (exit {status}) found {len(errors)} errors:\n"
                                        + "\n".join(errors) + "\n" + stderr)


@pytest.mark.slow   # a mypy run (cold cache: tens of seconds): in the full run, not in --quick
def test_mypy_reports_a_type_error(tmp_path: Path) -> None:
    # the check is not vacuous: with the same configuration, a wrong call of a typed engine
    # function (a str where a float is expected) is one error naming the argument
    bad = tmp_path / "bad_call.py"
    bad.write_text("from engines.simulate import white_noise\n\nx = white_noise(10, std='large')\n")
    status, errors, _ = _mypy(str(bad))
    assert status == 1 and len(errors) == 1 and "white_noise" in errors[0] and '"std"' in errors[0], errors


def test_public_functions_are_annotated() -> None:
    missing = [f"{modname}.{qual}: {', '.join(names)}" for modname in ANNOTATED
               for qual, func in _public_functions(modname) if (names := _missing_annotations(func))]
    assert missing == [], "public functions without annotations (parameter names, or 'return'):\n" + "\n".join(missing)


def test_the_annotation_check_can_fail() -> None:
    # the checker is not vacuous: it names the unannotated parameter and the missing return
    def half(x: float, y):  # noqa: ANN001 - deliberately untyped
        return x

    def full(self, x: int, *args: int, **kw: str) -> int:
        return x

    assert _missing_annotations(half) == ["y", "return"]
    assert _missing_annotations(full) == []


def test_annotated_lists_every_module_once() -> None:
    assert len(ANNOTATED) == len(set(ANNOTATED))
    for modname in ANNOTATED:
        assert (ROOT / (modname.replace(".", "/") + ".py")).exists() or \
            (ROOT / modname.replace(".", "/") / "__init__.py").exists(), modname
    # every module of engines/, boards/ and app/ is listed: a new one cannot be left unannotated
    on_disk = {".".join(p.relative_to(ROOT).with_suffix("").parts[:-1] if p.name == "__init__.py"
                        else p.relative_to(ROOT).with_suffix("").parts)
               for pkg in ("engines", "boards", "figures", "app") for p in (ROOT / pkg).rglob("*.py")}
    assert on_disk - set(ANNOTATED) == set(), "modules missing from ANNOTATED"


def test_no_module_has_its_errors_ignored() -> None:
    # mypy checks engines/, boards/ and app/, and ignores the errors of no module (the last ones,
    # app.client, app.desk, app.panel_base, figures.common and app.viser_compat, were typed after
    # the viser_compat change)
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert {"engines", "boards", "figures", "app"} <= set(config["files"])
    ignored = [o["module"] for o in config.get("overrides", []) if o.get("ignore_errors")]
    assert ignored == [], ignored


@pytest.mark.slow   # a mypy run (cold cache: tens of seconds): in the full run, not in --quick
def test_mypy_reports_a_type_error_in_app(tmp_path: Path) -> None:
    # app/ is typed as engines/ are: a wrong call of an app function (a str for the float width of
    # the desk's text fitting) is one error naming the argument
    bad = tmp_path / "bad_app_call.py"
    bad.write_text("from app.layout import fit_text\n\ntext = fit_text('a name', width='wide', height=0.3)\n")
    status, errors, _ = _mypy(str(bad))
    assert status == 1 and len(errors) == 1 and "fit_text" in errors[0] and '"width"' in errors[0], errors


@pytest.mark.slow   # a mypy run (cold cache: tens of seconds): in the full run, not in --quick
def test_mypy_checks_the_mixins_against_session(tmp_path: Path) -> None:
    # boards.board.SessionHost (the mixins' base for mypy) gives them Session's own bound methods:
    # a mixin calling one with a wrong argument type, an unknown keyword, a return taken as the wrong
    # type (an overload picked by its arguments) or a helper Session does not declare is an error each
    bad = tmp_path / "bad_mixin.py"
    calls = ["self._data_arg(3)",                                    # an int for a str | None
             "self.add(item, selected=True)",                        # the keyword is `select`
             "c: ControllerItem = self._controller_arg(None, required=False)",  # may be None
             "m: ModelItem = self._data_arg(None)",                  # a DataItem
             "self.no_such_helper()"]
    bad.write_text("from boards.board import SessionHost\n"
                   "from boards.items import ControllerItem, DataItem, ModelItem\n\n\n"
                   "class Bad(SessionHost):\n"
                   "    def tool(self, item: DataItem) -> None:\n"
                   "        ok: ControllerItem = self._controller_arg(None)  # required: never None\n"
                   + "".join(f"        {c}\n" for c in calls))
    status, errors, _ = _mypy(str(bad))
    lines = sorted(int(e.split(":")[1]) for e in errors)
    assert status == 1 and lines == list(range(8, 8 + len(calls))), errors


def test_session_host_attributes_are_session_attributes() -> None:
    # the data attributes SessionHost declares with their types (mypy checks Session's assignments
    # against them) are set by Session() or are its properties
    from boards.session import Session

    fresh = Session()
    node = next(n for n in ast.walk(ast.parse((ROOT / "boards" / "board.py").read_text()))
                if isinstance(n, ast.ClassDef) and n.name == "SessionHost")
    declared = [st.target.id for st in node.body if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name)]
    declared += [st.name for st in node.body if isinstance(st, ast.FunctionDef) and st.name != "__init__"]
    assert {"boards", "slots", "journal", "data", "models"} <= set(declared)
    missing = [name for name in declared if not hasattr(fresh, name)]
    assert missing == [], missing
