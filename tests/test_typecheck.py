"""Type hints on the public functions of engines/ and boards/, checked by mypy (issue 12).

The configuration is ``[tool.mypy]`` in pyproject.toml (strictness documented there). The first test
runs mypy on engines/ and boards/ and lists every error; the second checks that every public
function and method of the modules in ``ANNOTATED`` has annotations on all its parameters and its
return, so a new public name cannot slip in untyped (mypy alone would not check unannotated defs
for that).
"""
from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path
from typing import Any, Callable, Iterator

import mypy.api  # the test extra of pyproject.toml installs it

ROOT = Path(__file__).resolve().parent.parent

#: modules whose public functions and methods are fully annotated: every module of engines/ and
#: boards/ (test_annotated_lists_every_module_once checks that a new module is added here)
ANNOTATED = [
    "engines", "boards", "engines.types", "engines.freqid", "engines.freqid_vf", "engines.optimize", "engines.evaluate",
    "engines.checks", "engines.correlation", "engines.data", "engines.estimate", "engines.lti",
    "engines.mimo", "engines.orttool", "engines.poly", "engines.reduce", "engines.scenarios",
    "engines.select", "engines.simulate", "engines.subspace", "engines.validation",
    "engines.freqid_io", "engines.freqid_weights", "engines.freqid_uncertainty",
    "engines.uncertainty", "engines.closid_mimo", "engines.closid",
    "engines.robust", "engines.robust.design", "engines.robust.estimation", "engines.robust.internal_model",
    "engines.robust.region", "engines.robust.rst",
    "boards.board", "boards.items", "boards.icons", "boards.demo", "boards.store", "boards.selection",
    "boards.script", "boards.theta", "boards.tools_freqid", "boards.tools_orttool", "boards.tools_robust",
    "boards.session", "boards.journal", "boards.autosave", "boards.undo",
    "boards.io", "boards.io.export", "boards.io.frequency", "boards.io.lti", "boards.io.sources",
    "boards.io.text", "boards.io.time_data",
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
    it checks the configured ``files`` (engines, boards). Incremental: the cache makes reruns fast."""
    stdout, stderr, status = mypy.api.run(["--config-file", str(ROOT / "pyproject.toml"), *paths])
    return status, [line for line in stdout.splitlines() if ": error:" in line], stderr


def test_mypy_finds_no_error() -> None:
    status, errors, stderr = _mypy()
    assert status == 0 and not errors, (f"mypy (exit {status}) found {len(errors)} errors:\n"
                                        + "\n".join(errors) + "\n" + stderr)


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
    # every module of engines/ and boards/ is listed: a new one cannot be left unannotated
    on_disk = {".".join(p.relative_to(ROOT).with_suffix("").parts[:-1] if p.name == "__init__.py"
                        else p.relative_to(ROOT).with_suffix("").parts)
               for pkg in ("engines", "boards") for p in (ROOT / pkg).rglob("*.py")}
    assert on_disk - set(ANNOTATED) == set(), "modules missing from ANNOTATED"


def _signature_shape(fn: ast.FunctionDef) -> list[tuple[str, str, str | None]]:
    """(kind, name, default source) of each parameter: what a caller sees, types aside (mypy
    compares the types: SessionHost is a base class of the mixins, so an incompatible override in
    Session is a mypy error)."""
    a = fn.args
    shape = []
    pos = a.posonlyargs + a.args
    defaults = [None] * (len(pos) - len(a.defaults)) + a.defaults
    shape += [("pos", p.arg, None if d is None else ast.unparse(d)) for p, d in zip(pos, defaults)]
    if a.vararg:
        shape.append(("*", a.vararg.arg, None))
    shape += [("kw", p.arg, None if d is None else ast.unparse(d)) for p, d in zip(a.kwonlyargs, a.kw_defaults)]
    if a.kwarg:
        shape.append(("**", a.kwarg.arg, None))
    return shape


def _methods(path: Path, cls: str) -> dict[str, ast.FunctionDef]:
    """The methods a class of a module defines (the implementation, not the @overload stubs)."""
    node = next(n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.ClassDef) and n.name == cls)
    return {f.name: f for f in node.body if isinstance(f, ast.FunctionDef)
            and not any(isinstance(d, ast.Name) and d.id == "overload" for d in f.decorator_list)}


def test_session_host_is_in_step_with_session() -> None:
    # boards.board.SessionHost declares (for mypy, inside `if TYPE_CHECKING`) what the Session
    # mixins use; each method must have the parameters, defaults and return of the real one
    from boards.session import Session

    host = _methods(ROOT / "boards" / "board.py", "SessionHost")
    assert {"add", "transaction", "_controller_arg", "to_state", "from_state"} <= set(host)
    for name, decl in host.items():
        owner = next(c for c in Session.__mro__ if name in vars(c))
        real = _methods(Path(inspect.getfile(owner)), owner.__name__)[name]
        assert _signature_shape(decl) == _signature_shape(real), name
        # the same return (Session.add returns its argument's type: a TypeVar in both)
        ret = [ast.unparse(f.returns).replace("ContextManager", "Iterator") if f.returns else None
               for f in (decl, real)]
        assert ret[0] == ret[1], (name, ret)
    # attributes too: each declared one is set by Session() (or is a property of it)
    fresh = Session()
    for node in ast.walk(ast.parse((ROOT / "boards" / "board.py").read_text())):
        if isinstance(node, ast.ClassDef) and node.name == "SessionHost":
            for st in node.body:
                if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name):
                    assert hasattr(fresh, st.target.id), st.target.id


def test_session_host_check_can_fail() -> None:
    # the comparison sees a parameter added, a default changed and a keyword-only parameter
    def parse(src: str) -> ast.FunctionDef:
        fn = ast.parse(src).body[0]
        assert isinstance(fn, ast.FunctionDef)
        return fn

    base = _signature_shape(parse("def f(self, a, b=1): ..."))
    assert base == [("pos", "self", None), ("pos", "a", None), ("pos", "b", "1")]
    assert base != _signature_shape(parse("def f(self, a, b=2): ..."))
    assert base != _signature_shape(parse("def f(self, a, b=1, c=None): ..."))
    assert base != _signature_shape(parse("def f(self, a, *, b=1): ..."))
