"""A session as a Python script that replays it: :meth:`Session.to_script`, ``identboard export-script``.

The script starts from an empty session, puts back the items the session started with (the
journal's base, e.g. the demo's data sets and controllers, loaded from the session's own arrays),
sets the slots as they were, and then replays the journal (:mod:`boards.journal`): one line per
action, in the order it happened, with its arguments written out (``structure=ARX(na=3, nb=3,
nk=1)``) and the items it used named by the variables of the lines that made them.
``python FILE.py --save OUT.idb`` saves the rebuilt session.

The arrays (data, imported files, models given as arguments) travel in a :class:`ScriptData`
blob: written beside the script as one ``.npz`` (``FILE.npz``), or embedded in the script as
base64 when small or when no file name is given. It is read with the session file's own size-
checked, pickle-free reader.
"""
from __future__ import annotations

import base64
import dataclasses
import datetime as _dt
import inspect
import io
import json
from pathlib import Path

import numpy as np

from engines.data import DataError

from .journal import ItemArg, ResultRef
from .store import Packer, Unpacker, read_npz, write_npz
from collections.abc import Mapping
from typing import Any, TYPE_CHECKING
from engines.types import JSONDict

if TYPE_CHECKING:  # annotations only
    from .items import Item
    from .session import Session

__all__ = ["ScriptData", "to_script", "write_script"]

#: arrays of at most this many elements are written into the script as literals
LITERAL_ELEMENTS = 16
#: a data blob up to this size (bytes) is embedded in the script even when a file name is given
EMBED_BYTES = 48 * 1024
_PREFIX = {"data": "d", "frequency": "f", "controller": "c", "model": "m"}
_DOC_KEY = "__script__"


class ScriptData:
    """The arrays and encoded values a generated script loads: ``item(key)``, ``value(key)``,
    ``bytes(key)``, ``array(key)``."""

    def __init__(self, doc: JSONDict, arrays: Mapping[str, np.ndarray]) -> None:
        self.doc, self.arrays = doc, arrays
        self._unp = Unpacker(arrays)

    @classmethod
    def from_npz_bytes(cls, raw: bytes, what: str = "script data") -> ScriptData:
        arrays = read_npz(raw, what=what)
        if _DOC_KEY not in arrays:
            raise DataError(f"{what} is not identboard script data (no {_DOC_KEY} member)")
        doc = json.loads(np.asarray(arrays.pop(_DOC_KEY), dtype=np.uint8).tobytes().decode("utf-8"))
        return cls(doc, arrays)

    @classmethod
    def load(cls, script_file: str | Path, name: str) -> ScriptData:
        """The blob ``name`` beside ``script_file`` (pass ``__file__``)."""
        p = Path(script_file).resolve().with_name(name)
        return cls.from_npz_bytes(p.read_bytes(), what=str(p.name))

    @classmethod
    def embedded(cls, text: str) -> ScriptData:
        return cls.from_npz_bytes(base64.b64decode("".join(text.split())), what="embedded script data")

    def item(self, key: str) -> Item:
        from .items import item_from_state

        return item_from_state(self.doc["items"][key], self._unp)

    def value(self, key: str) -> Any:
        return self._unp.value(self.doc["values"][key])

    def bytes(self, key: str) -> bytes:
        return np.asarray(self.arrays[key], dtype=np.uint8).tobytes()

    def array(self, key: str) -> np.ndarray:
        return np.array(self.arrays[key])


class _Writer:
    """Turns values into code; collects imports and the data blob."""

    def __init__(self):
        self.packer = Packer(prefix="s")
        self.doc: dict[str, dict[str, Any]] = {"items": {}, "values": {}}
        self.imports = {}          # module -> set of names
        self.ids = {}              # item id -> variable name
        self._n = 0

    def _key(self, what):
        self._n += 1
        return f"{what}{self._n}"

    def need(self, module, name):
        self.imports.setdefault(module, set()).add(name)

    def item(self, arg):
        k = self._key("item")
        self.doc["items"][k] = arg.as_it_was().to_state(self.packer)
        return f"data.item({k!r})"

    def code(self, v):
        """Python source for ``v``."""
        if isinstance(v, ItemArg):
            return self.item(v)
        if isinstance(v, ResultRef):
            return f"r{v.index + 1}"
        if isinstance(v, range):
            return repr(v)
        if isinstance(v, str):
            return f"{self.ids[v]}.id" if v in self.ids else repr(v)
        if v is None or isinstance(v, (bool, int)) and not isinstance(v, np.integer):
            return repr(v)
        if isinstance(v, np.bool_):
            return repr(bool(v))
        if isinstance(v, np.integer):
            return repr(int(v))
        if isinstance(v, (float, np.floating)):
            f = float(v)
            return repr(f) if np.isfinite(f) else f"float({repr(f)!r})"
        if isinstance(v, (complex, np.complexfloating)):
            c = complex(v)
            return repr(c) if np.isfinite(c.real) and np.isfinite(c.imag) else f"complex({repr(c)!r})"
        if isinstance(v, (bytes, bytearray)):
            k = self.packer.put(np.frombuffer(bytes(v), dtype=np.uint8))
            return f"data.bytes({k!r})"
        if isinstance(v, np.ndarray) and v.dtype.kind in "biufc":
            if v.size <= LITERAL_ELEMENTS and v.ndim <= 2 and np.all(np.isfinite(v)):
                return f"np.array({self.code(v.tolist())})"
            return f"data.array({self.packer.put(v)!r})"
        if isinstance(v, list):
            return "[" + ", ".join(self.code(x) for x in v) + "]"
        if isinstance(v, tuple):
            inner = ", ".join(self.code(x) for x in v)
            return f"({inner},)" if len(v) == 1 else f"({inner})"
        if isinstance(v, dict) and all(isinstance(k, str) for k in v):
            return "{" + ", ".join(f"{k!r}: {self.code(x)}" for k, x in v.items()) + "}"
        mod = type(v).__module__
        if dataclasses.is_dataclass(v) and not isinstance(v, type) and mod.startswith("engines."):
            # structures (ARX(na=3, nb=3, nk=1)), DRegion(...), ...: written by their init fields
            fields = [f for f in dataclasses.fields(v) if f.init]
            try:
                args = ", ".join(f"{f.name}={self.code(getattr(v, f.name))}" for f in fields)
            except DataError:
                args = None
            if args is not None:
                self.need(_public_module(type(v)), type(v).__name__)
                return f"{type(v).__name__}({args})"
        # anything else the session file can store (LTI objects, data sets, RST controllers, ...)
        from .store import _Unstorable

        try:
            enc = self.packer.value(v)
        except _Unstorable:
            raise DataError(f"a {type(v).__name__} argument cannot be written into a script") from None
        k = self._key("value")
        self.doc["values"][k] = enc
        return f"data.value({k!r})"

    def blob(self):
        arrays = dict(self.packer.arrays)
        arrays[_DOC_KEY] = np.frombuffer(json.dumps(self.doc, allow_nan=False).encode(), dtype=np.uint8)
        buf = io.BytesIO()
        write_npz(buf, arrays)
        return buf.getvalue()


def _public_module(cls):
    """``engines.estimate`` rather than a private submodule, when the name is exported there."""
    import importlib

    mod = cls.__module__
    parts = mod.split(".")
    for k in range(2, len(parts)):
        cand = ".".join(parts[:k])
        try:
            if getattr(importlib.import_module(cand), cls.__name__, None) is cls:
                return cand
        except ImportError:
            pass
    return mod


def _describe(it):
    from .items import DataItem

    if isinstance(it, DataItem):
        d = it.data
        return f"{it.kind} '{it.name}': {d.N} samples, Ts = {d.Ts:g} s"
    return f"{it.kind} '{it.name}'"


def _call(w, session_cls, e):
    """``s.op(positional..., keyword=...)``: required parameters positionally, the rest by name."""
    fn = getattr(session_cls, e.op, None)
    if fn is None:
        raise DataError(f"the journal names an unknown session action {e.op!r}")
    sig = inspect.signature(fn)
    kw = dict(e.kwargs)
    parts = [w.code(a) for a in e.args]
    if not e.args:
        for name, p in sig.parameters.items():
            if name == "self" or p.kind not in (p.POSITIONAL_OR_KEYWORD, p.POSITIONAL_ONLY):
                continue
            if p.default is not inspect.Parameter.empty or name not in kw:
                break
            parts.append(w.code(kw.pop(name)))
    parts += [f"{k}={w.code(v)}" for k, v in kw.items()]
    return f"s.{e.op}({', '.join(parts)})"


def _name_for(w, session, item_id, kinds_seen, kind):
    kinds_seen[kind] = kinds_seen.get(kind, 0) + 1
    name = f"{_PREFIX.get(kind, 'x')}{kinds_seen[kind]}"
    w.ids[item_id] = name
    return name


def _script(session, data_line, created_kinds):
    from .session import Session

    w = _Writer()
    lines: list[str] = []
    counts: dict[str, int] = {}
    base = session._journal_base if session._journal_base is not None else [ItemArg.of(it) for it in session.items()]
    slots = session._journal_slots if session._journal_base is not None else dict(session.slots)
    if base:
        lines.append("# the items the session started with, loaded from its own arrays")
    for b in base:
        var = _name_for(w, session, b.item.id, counts, kind=b.item.kind)
        lines.append(f"{var} = s.add({w.item(b)})  # {_describe(b.as_it_was())}")
    for slot, iid in (slots or {}).items():
        if iid is not None and iid in w.ids:
            lines.append(f"s.set_slot({slot!r}, {w.ids[iid]}.id)")
    if session.journal:
        lines.append("")
        lines.append("# the actions, in the order they happened")
    referenced = _referenced(session.journal)
    for k, e in enumerate(session.journal):
        if k not in referenced and getattr(getattr(Session, e.op, None), "__analysis__", False):
            continue  # a read-only analysis journaled by an older version: replaying it changes nothing
        if e.unstorable:
            lines.append(f"# s.{e.op}(...) could not be recorded ({e.unstorable}); the replay differs from here on")
            continue
        call = _call(w, Session, e)
        if e.op == "fit_orttool" and isinstance(e.kwargs.get("initial_conditions"), (list, tuple)):
            shown = ", ".join(str(int(i) + 1) for i in e.kwargs["initial_conditions"])
            lines.append(f"# initial_conditions: the engine's indices, from 0 (ORTTOOL's panel and plot number "
                         f"them from 1: {shown})")
        names = [_name_for(w, session, i, counts, kind=created_kinds.get(i)) for i in e.created]
        if len(names) == 1 and e.returns_created:
            lines.append(f"{names[0]} = {call}")
        elif k in referenced:  # a later action takes this result (e.g. keep_candidate(scan, ...))
            lines.append(f"r{k + 1} = {call}")
        else:
            lines.append(call)
            if names:
                lines.append(f"{', '.join(names)}{',' if len(names) == 1 else ''} = s.last_created")
    imports = ["import argparse", "", "import numpy as np", "", "from boards import Session",
               "from boards.script import ScriptData"]
    for mod in sorted(w.imports):
        imports.append(f"from {mod} import {', '.join(sorted(w.imports[mod]))}")
    blob = w.blob()
    head = [
        "#!/usr/bin/env python3",
        f'"""identboard session replayed as a script (identboard export-script, {_dt.date.today().isoformat()}).',
        "",
        "Run it to rebuild the session; `python THIS_FILE.py --save OUT.idb` saves it as a session file.",
        '"""',
        *imports,
        "",
        data_line(blob),
        "s = Session()",
        "",
    ]
    tail = ["", "", 'if __name__ == "__main__":',
            "    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])",
            '    parser.add_argument("--save", metavar="OUT.idb", help="save the rebuilt session to this file")',
            "    args = parser.parse_args()",
            "    if args.save:",
            "        s.save(args.save)",
            '        print(f"saved {s!r} to {args.save}")',
            "    else:",
            "        print(s)", ""]
    return "\n".join(head + lines + tail), blob


def _referenced(journal):
    """Indices of the entries whose result a later entry takes as an argument."""
    out = set()

    def walk(v):
        if isinstance(v, ResultRef):
            out.add(v.index)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
    for e in journal:
        walk(e.args)
        walk(e.kwargs)
    return out


def _created_kinds(session):
    """Kind of every item an action created (also of those deleted since)."""
    kinds: dict[str, str] = {}
    for e in session.journal:
        kinds.update(zip(e.created, e.created_kinds))
    return kinds


def to_script(session: Session, blob_name: str | None = None) -> tuple[str, bytes]:
    """(script text, data blob bytes); the blob is embedded unless ``blob_name`` is given and it is large."""
    kinds = _created_kinds(session)

    def data_line(blob):
        if blob_name is not None and len(blob) > EMBED_BYTES:
            return f"data = ScriptData.load(__file__, {blob_name!r})  # the session's arrays, beside this script"
        text = base64.b64encode(blob).decode()
        rows = "\n".join(text[i:i + 96] for i in range(0, len(text), 96))
        return f'data = ScriptData.embedded("""\n{rows}\n""")  # the session\'s arrays'
    return _script(session, data_line, kinds)


def write_script(session: Session, path: str | Path) -> list[Path]:
    """Write ``path`` (.py) and, when the arrays are large, ``path`` with suffix .npz beside it."""
    path = Path(path)
    blob_name = path.with_suffix(".npz").name
    text, blob = to_script(session, blob_name=blob_name)
    path.write_text(text)
    written = [path]
    if len(blob) > EMBED_BYTES:
        npz = path.with_suffix(".npz")
        npz.write_bytes(blob)
        written.append(npz)
    return written
