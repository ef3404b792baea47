"""Fuzzing of the import functions of boards/ and of the Session actions (issue 9, reliability).

Files: valid CSV / .npz / .mat files of every kind are mutated (truncated, bytes flipped or
inserted, sections repeated), random bytes and random text tables are tried under random file
names; each reader (``boards.io``) and ``Session.import_file`` may only succeed or raise
``DataError`` with a message (under the hang guard's ``CALL_LIMIT_S``). Upload limits: a file over
``MAX_FILE_BYTES`` and arrays whose *header* declares more than ``MAX_ARRAY_BYTES`` are refused
before they are parsed (the parsers are replaced by tripwires that fail the test if reached);
pickled content is never loaded. Session actions (``import_lti``,
``drop``, ``identify_closid``, ``from_bytes``) are fuzzed with random arguments, and a refused
action must leave the session unchanged.
"""
from __future__ import annotations

import io
import os
import struct
import zipfile

import control
import numpy as np
import pytest
import scipy.io as sio
from hypothesis import given, settings
from hypothesis import strategies as st

from boards import Session
from boards import io as bio
from boards import theta as btheta
from boards.items import ControllerItem, DataItem, FrequencyItem, ModelItem
from boards.session import CLOSID_METHODS, ZONES
from boards.store import MAX_ARRAY_BYTES, read_npz
from engines import estimate, simulate
from tests.fuzzing import FUZZ, guard
from engines.data import DataError, FreqData, TimeData
from engines.estimate import Estimate
from engines.lti import freqresp, tf_q

#: examples per test x this (IDENTBOARD_FUZZ_SCALE=10 for a deep run outside CI)
SCALE = float(os.environ.get("IDENTBOARD_FUZZ_SCALE", "1"))





# ============================================================================================
# seed files: valid files of every kind, the starting points of the mutations
# ============================================================================================
TS = 0.1
G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5], TS)
C = tf_q([0.4, -0.2], [1, -0.5], TS)
N = 60
R1 = simulate.prbs(N, nbits=6, seed=1)
D = simulate.closed_loop(G, C, r1=R1, noise=0.05, seed=2, Ts=TS, name="cl")
W = np.logspace(-1, np.log10(np.pi / TS), 25)
H = freqresp(G, W)[0, 0]


def _npz(**arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _mat(**arrays):
    buf = io.BytesIO()
    sio.savemat(buf, arrays)
    return buf.getvalue()


def _csv(header, cols, comments=""):
    body = "\n".join(",".join(f"{v:.6g}" for v in row) for row in np.column_stack(cols))
    return (comments + ",".join(header) + "\n" + body + "\n").encode()


#: THETA matrix (SITB v4) of the ARX(2,2,1) model G with a diagonal covariance
THETA_ARX = np.zeros((7, 9))
THETA_ARX[0] = [0.01, TS, 1, 2, 2, 0, 0, 0, 1]
THETA_ARX[1, :6] = [0, 2026, 12, 15, 12, 0]
THETA_ARX[2, :4] = [-1.2, 0.5, 0.5, 0.2]
THETA_ARX[3:, :4] = np.diag([1e-4, 1e-4, 2e-4, 2e-4])
VARYING = np.zeros((W.size + 1, 2), complex)
VARYING[:W.size, 0] = H
VARYING[:W.size, 1] = W
VARYING[-1, 0] = W.size
VARYING[-1, 1] = np.inf
SEEDS = {
    "time.csv": _csv(["t", "u", "y", "r1"], [D.t, D.u, D.y, D.r1], comments="# Ts = 0.1\n"),
    "time.txt": _csv(["u", "y"], [D.u, D.y], comments="# Ts = 0.1\n").replace(b",", b" "),
    "time.npz": _npz(u=D.u, y=D.y, r1=D.r1, Ts=TS),
    "time.mat": _mat(u=D.u, y=D.y, r1=D.r1, Ts=TS),
    "freq.csv": _csv(["omega", "real", "imag"], [W, H.real, H.imag]),
    "freq_db.csv": _csv(["hz", "magnitude_db", "phase_deg"], [W / 2 / np.pi, 20 * np.log10(abs(H)),
                                                               np.degrees(np.angle(H))]),
    "freq.npz": _npz(omega=W, H=H, Ts=TS),
    "freq.mat": _mat(omega=W, H=H),
    "freqfunc.mat": _mat(ff=np.vstack([[101, 1, 21], np.c_[W, abs(H), np.degrees(np.angle(H))]])),
    "varying.mat": _mat(M=VARYING),
    "mvfr.mat": _mat(w=W, M=np.vstack([H, 2 * H])),
    "model.txt": b"[0 0.5 0.2; 1 -1.2 0.5]\n",
    "model.csv": b"# Ts = 0.1\n0,0.5,0.2\n1,-1.2,0.5\n",
    "model.npz": _npz(numden=np.array([[0, 0.5, 0.2], [1, -1.2, 0.5]]), Ts=TS),
    "model.mat": _mat(A=np.array([[0.5, 0.1], [0, 0.2]]), B=np.array([[1.0], [0.0]]), C=np.array([[1.0, 1.0]]),
                      D=np.array([[0.0]]), Ts=TS),
    "abcd.mat": _mat(abcd=np.array([[0.5, 1.0], [1.0, 0.0]]), nstates=1.0),
    "rst.npz": _npz(R=np.array([1.0, -1.0]), S=np.array([0.5, -0.3]), T=np.array([0.2]), Ts=TS),
    "rst.mat": _mat(R=np.array([1.0, -1.0]), S=np.array([0.5, -0.3]), T=np.array([0.2])),
    "theta.mat": _mat(theta=THETA_ARX),
    "theta.txt": ("# form = theta\n" + "\n".join(" ".join(f"{v:.6g}" for v in r) for r in THETA_ARX)).encode(),
}
EXTS = ["csv", "txt", "dat", "tsv", "npz", "mat", "exe", "", "CSV", "MAT", "npy", "idb"]
NAMES = ["x", "../../etc/passwd", "a b", "ünï", "con", ".hidden", "x" * 300, "a.b.c", "-", "\x00"]


SEED_KIND = {"time": "data", "freq": "frequency", "freqfunc": "frequency", "varying": "frequency",
             "mvfr": "frequency", "freq_db": "frequency", "model": "model", "abcd": "model", "rst": "controller",
             "theta": "model"}


def test_seed_files_are_readable():
    # every seed file is readable by the session (so the mutations start from valid files)
    s = Session()
    for fname, data in SEEDS.items():
        out = guard(s.import_file, data, filename=fname, kind=SEED_KIND[fname.split(".")[0]])
        assert not isinstance(out, DataError), f"seed {fname}: {out}"


# ============================================================================================
# file mutations
# ============================================================================================
@st.composite
def mutated(draw):
    fname = draw(st.sampled_from(sorted(SEEDS)))
    data = bytearray(SEEDS[fname])
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "repeat", "zero"]))
        n = len(data)
        if n == 0:
            break
        i = draw(st.integers(0, n - 1))
        if op == "truncate":
            data = data[:i]
        elif op == "flip":
            data[i] ^= draw(st.integers(1, 255))
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 32))]
        elif op == "repeat":
            data[i:i] = data[i:i + draw(st.integers(1, 64))] * draw(st.integers(1, 4))
        else:
            data[i:i + 8] = b"\0" * len(data[i:i + 8])
    # keep the extension most of the time, sometimes lie about it
    ext = fname.rsplit(".", 1)[1] if draw(st.integers(0, 3)) else draw(st.sampled_from(EXTS))
    return bytes(data), f"{draw(st.sampled_from(NAMES))}.{ext}" if ext else draw(st.sampled_from(NAMES))


TEXT_ALPHABET = "0123456789.,;-+eE \t\n#=%[]uyrt12omegaHzrealimagdbphasenaNinfj\"'"
HEADERS = ["u,y", "t,u,y", "u,y,r1,r2", "omega,real,imag", "hz,magnitude_db,phase_deg", "w,mag,phase",
           "time,u1,u2,y1,y2", "u,u,y", "", "# Ts = 0\nu,y", "# Ts = -1\nu,y", "# kind = model\n",
           "# Ts = nan\nu,y", "omega,H11_real,H11_imag,H12_real"]


@st.composite
def text_table(draw):
    head = draw(st.sampled_from(HEADERS))
    body = draw(st.text(alphabet=TEXT_ALPHABET, max_size=300))
    ext = draw(st.sampled_from(["csv", "txt", "tsv", "dat"]))
    return (head + "\n" + body).encode(), f"t.{ext}"


@st.composite
def numeric_rows(draw):
    # well-formed tables with hostile numbers: NaN, inf, huge, non-monotone time / frequency
    head = draw(st.sampled_from(HEADERS[:8]))
    ncol = head.count(",") + 1
    nrow = draw(st.integers(0, 12))
    vals = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                     st.sampled_from([0.0, 1.0, -1.0, 1e308, 1e-320]))
    rows = [",".join(repr(draw(vals)) for _ in range(ncol)) for _ in range(nrow)]
    return (head + "\n" + "\n".join(rows)).encode(), "n.csv"


@st.composite
def npz_mat_vars(draw):
    # .npz / .mat files with random variables of random shapes and dtypes under the known names
    names = ["u", "y", "r1", "r2", "Ts", "t", "omega", "w", "H", "numden", "num", "den", "A", "B", "C", "D",
             "abcd", "nstates", "R", "S", "T", "kind", "name", "M"]
    arrs = {}
    for nm in draw(st.lists(st.sampled_from(names), min_size=1, max_size=5, unique=True)):
        kind = draw(st.sampled_from(["f8", "i4", "c16", "b1", "f4", "str", "u1"]))
        shape = tuple(draw(st.lists(st.integers(0, 6), min_size=0, max_size=3)))
        size = int(np.prod(shape)) if shape else 1
        if kind == "str":
            arrs[nm] = draw(st.sampled_from(["data", "model", "controller", "frequency", "", "x" * 50]))
            continue
        base = np.array(draw(st.lists(st.sampled_from([0.0, 1.0, -0.5, 2.0, np.nan, np.inf, -np.inf, 1e300, 0.1]),
                                      min_size=size, max_size=size)), dtype=float).reshape(shape)
        with np.errstate(all="ignore"):
            if kind in ("i4", "u1", "b1"):
                base = np.nan_to_num(base, nan=0, posinf=1, neginf=-1).clip(-5, 5)
            arrs[nm] = base.astype(kind) if kind != "c16" else base * (1 + 0.5j)
    ext = draw(st.sampled_from(["npz", "mat"]))
    if ext == "npz":
        return _npz(**arrs), "v.npz"
    try:
        return _mat(**arrs), "v.mat"
    except Exception:  # scipy cannot write some of these: use npz instead
        return _npz(**arrs), "v.npz"


ANY_FILE = st.one_of(mutated(), text_table(), numeric_rows(), npz_mat_vars(),
                     st.tuples(st.binary(max_size=400), st.sampled_from([f"r.{e}" for e in EXTS])))

READERS = {
    "load_time_data": lambda b, f, kw: bio.load_time_data(b, filename=f, **kw),
    "load_frequency_data": lambda b, f, kw: bio.load_frequency_data(b, filename=f, **kw),
    "load_lti": lambda b, f, kw: bio.load_lti(b, filename=f, **kw),
    "load_rst": lambda b, f, kw: bio.load_rst(b, filename=f, **kw),
    "read_variables": lambda b, f, kw: bio.read_variables(b, f, f.rsplit(".", 1)[-1].lower()),
    "parse_matrix_text": lambda b, f, kw: bio.parse_matrix_text(b.decode("latin-1")),
    "Session.import_file": lambda b, f, kw: Session().import_file(b, filename=f, **kw),
    "load_theta": lambda b, f, kw: btheta.load_theta(b, filename=f, **kw),
}
READER_OPTIONS = {
    "load_time_data": dict(Ts=[None, 0.1, 0.0, -1.0, np.nan, "x"], columns=[None, {"u": "y"}, {"u": "q"}, ["u", "y"],
                                                                             ["u"], "u", {"y": ["u", "y"]}],
                           variables=[None, {"u": "y"}, {"u": "nope"}, {"u": "Ts"}, "u"], name=[None, "", 3]),
    "load_frequency_data": dict(Ts=[None, 0.1, 0.0, -1.0, "x"],
                                layout=["auto", "plain", "mvfr", "freqfunc", "varying", "x", None],
                                variable=[None, "M", "nope", 3], omega_variable=[None, "w", "nope"],
                                orientation=["auto", "vertical", "horizontal", "x"], phase_unit=["deg", "rad", "x"],
                                hz=[False, True, "x"]),
    "load_lti": dict(form=["auto", "numden", "abcd", "system", "x", None], nstates=[None, 0, 1, 2, 5, -1, 2.5, "2"],
                     Ts=[None, 0.1, 0.0, -1.0, np.nan, "x"], variable=[None, "numden", "nope"],
                     powers=["z", "q", "x"]),
    "load_rst": dict(Ts=[None, 0.1, 0.0, -1.0]),
    "read_variables": {},
    "parse_matrix_text": {},
    "Session.import_file": dict(kind=[None, "data", "frequency", "controller", "model", "x"], name=[None, "n"]),
    "load_theta": dict(variable=[None, "theta", "th", "nope"]),
}


@st.composite
def options(draw, reader):
    pool = READER_OPTIONS[reader]
    keys = draw(st.lists(st.sampled_from(sorted(pool)), max_size=2, unique=True)) if pool else []
    return {k: draw(st.sampled_from(pool[k])) for k in keys}


@pytest.mark.parametrize("reader", sorted(READERS))
def test_fuzz_file_readers(reader):
    fn = READERS[reader]

    @settings(max_examples=int(200 * SCALE), **FUZZ)
    @given(ANY_FILE, st.data())
    def run(file, data):
        b, f = file
        kw = data.draw(options(reader))
        guard(lambda: fn(b, f, kw))

    run()


# ============================================================================================
# upload limits: size checked before parsing, data only
# ============================================================================================
def _npz_declaring(shape, dtype="<f8"):
    """An .npz whose one member's .npy header declares ``shape`` but holds only a few bytes."""
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    buf.write(b"\0" * 64)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("u.npy", buf.getvalue())
        zf.writestr("y.npy", buf.getvalue())
    return out.getvalue()


def _mat_declaring(rows, cols):
    """A v5 .mat whose variable ``u`` declares ``rows x cols`` in its header (3 x 7 stored)."""
    data = _mat(u=np.ones((3, 7)), y=np.ones((3, 7)))
    old = struct.pack("<ii", 3, 7)
    assert old in data
    return data.replace(old, struct.pack("<ii", rows, cols))


def _zip_bomb():
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        hdr = io.BytesIO()
        n = MAX_ARRAY_BYTES // 8 + 1024
        np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
        with zf.open("u.npy", "w", force_zip64=True) as fh:
            fh.write(hdr.getvalue())
            chunk = b"\0" * (1 << 20)
            for _ in range(n * 8 // len(chunk) + 1):
                fh.write(chunk)
    return out.getvalue()


LIMIT_CASES = {
    "npz header shape": lambda: _npz_declaring((MAX_ARRAY_BYTES // 8 + 1,)),
    "npz header 2-D": lambda: _npz_declaring((1 << 20, 1 << 20)),
    "npz header negative": lambda: _npz_declaring((-5,)),
    "npz object dtype": lambda: _npz_declaring((3,), "|O"),
    "mat header dims": lambda: _mat_declaring(1 << 30, 7),
    "mat header negative dims": lambda: _mat_declaring(-3, 7),
    "npz zip bomb": _zip_bomb,
}


@pytest.fixture
def parsers(monkeypatch):
    """Tripwires on every parser behind the upload checks (the .npy array reader, scipy's .mat
    reader, the text-table readers): a call is recorded, then goes through. Returns the list of
    the parsers reached, so a test can say "refused before parsing" by counting, not timing."""
    import boards.io.frequency as bio_frequency
    import boards.io.lti as bio_lti
    import boards.io.text as bio_text
    import boards.io.time_data as bio_time_data

    reached = []

    def trip(module, name):
        real = getattr(module, name)

        def tripped(*args, **kwargs):
            reached.append(f"{module.__name__}.{name}")
            return real(*args, **kwargs)
        monkeypatch.setattr(module, name, tripped)
    trip(np.lib.format, "read_array")
    trip(sio, "loadmat")
    trip(np, "loadtxt")
    trip(bio_text, "_fast_table")
    for module in (bio_time_data, bio_frequency):
        trip(module, "_table")
    trip(bio_lti, "parse_matrix_text")
    return reached


@pytest.mark.parametrize("case", sorted(LIMIT_CASES))
def test_array_limits_checked_before_parsing(case, parsers):
    data = LIMIT_CASES[case]()
    ext = "mat" if case.startswith("mat") else "npz"
    for fn in (lambda: bio.load_time_data(data, filename=f"x.{ext}"),
               lambda: bio.read_variables(data, f"x.{ext}", ext),
               lambda: Session().import_file(data, filename=f"x.{ext}")):
        parsers.clear()
        out = guard(fn)
        if "negative" in case:
            continue        # scipy / numpy may read these from the stored bytes: no crash is enough
        assert isinstance(out, DataError), f"{case}: accepted"
        assert not parsers, f"{case}: refused only after parsing ({parsers})"


def test_file_size_limit_checked_before_parsing(tmp_path, parsers):
    big = b"u,y\n" + b"1,2\n" * (bio.MAX_FILE_BYTES // 4 + 1)
    assert len(big) > bio.MAX_FILE_BYTES
    p = tmp_path / "big.csv"
    p.write_bytes(big)
    for make in (lambda: big, lambda: p, lambda: io.BytesIO(big)):
        for fn in (bio.load_time_data, bio.load_frequency_data, bio.load_lti):
            src = make()
            parsers.clear()
            out = guard(fn, src, filename="big.csv")
            assert isinstance(out, DataError) and "bytes" in str(out)
            assert not parsers, f"{fn.__name__}: refused only after parsing ({parsers})"
        out = guard(Session().import_file, make(), filename="big.csv")
        assert isinstance(out, DataError)
        assert not parsers, f"Session.import_file: refused only after parsing ({parsers})"


def test_pickle_is_never_loaded(tmp_path):
    import pickle

    class Boom:
        def __reduce__(self):
            return (pytest.fail, ("unpickled!",))

    obj = np.empty(1, dtype=object)
    obj[0] = Boom()
    buf = io.BytesIO()
    np.savez(buf, u=obj, y=np.ones(3))
    raw_pickle = pickle.dumps({"u": np.ones(3)})
    for data, fname in ((buf.getvalue(), "p.npz"), (raw_pickle, "p.npz"), (raw_pickle, "p.mat"),
                        (raw_pickle, "p.csv")):
        for fn in (bio.load_time_data, bio.load_lti, bio.load_frequency_data):
            assert isinstance(guard(fn, data, filename=fname), DataError)
        assert isinstance(guard(Session().import_file, data, filename=fname), DataError)
        assert isinstance(guard(Session.from_bytes, data), DataError)


def test_mat_cells_and_structs_are_not_data():
    cell = np.empty((1, 2), dtype=object)
    cell[0, 0], cell[0, 1] = np.ones(3), "text"
    data = _mat(u=cell, y={"a": np.ones(3)})
    for fn in (bio.load_time_data, bio.load_lti, bio.load_frequency_data):
        assert isinstance(guard(fn, data, filename="c.mat"), DataError)


# ============================================================================================
# array-level import helpers
# ============================================================================================
MATRICES = [np.array([[0, 0.5], [1, -0.9]]), np.zeros((2, 2)), np.array([[1.0, 0.0], [0.0, 0.0]]),
            np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]]), np.ones((3, 3)), np.zeros((0, 0)), np.ones((2, 1)),
            np.array([[np.nan, 1], [1, 1]]), np.array([[1e300, 1], [1e-300, 1]]), np.ones((60, 60)), np.ones(4),
            np.ones((2, 2, 2)), [[1, 2], [3]], "[0 0.5; 1 -0.9]", "[1 2; 3]", "[[[", "", "1 2\n3 4\n5 6", "nan inf",
            "[" + " ".join(["1"] * 600) + "; " + " ".join(["1"] * 600) + "]", None, 3.0, object(), b"\xff\xfe",
            THETA_ARX, THETA_ARX[:5], "; ".join(" ".join(map(str, r)) for r in THETA_ARX)]


@settings(max_examples=int(120 * SCALE), **FUZZ)
@given(M=st.sampled_from(MATRICES), form=st.sampled_from(["numden", "abcd", "system", "auto", "x", None, "theta"]),
       nstates=st.sampled_from([None, 0, 1, 2, 3, -1, 10**9, 1.5, "1"]),
       Ts=st.sampled_from([1.0, 0.1, 0.0, -1.0, np.nan, None, "x"]),
       kind=st.sampled_from(["controller", "model", "data", None]))
def test_fuzz_import_lti(M, form, nstates, Ts, kind):
    s = Session()
    before = s.to_state()
    out = guard(s.import_lti, M, form=form, nstates=nstates, Ts=Ts, kind=kind)
    if isinstance(out, DataError):
        assert _same(before, s.to_state()), "a refused import_lti changed the session"


@settings(max_examples=int(80 * SCALE), **FUZZ)
@given(num=st.sampled_from(MATRICES[:12] + [[1.0], [], [0.0, 0.0]]), den=st.sampled_from(MATRICES[:12] + [[1.0], [],
                                                                                                        [0.0, 1.0]]),
       Ts=st.sampled_from([1.0, 0.0, -1.0, np.nan]), powers=st.sampled_from(["z", "q", "x"]))
def test_fuzz_numden_to_tf(num, den, Ts, powers):
    guard(bio.numden_to_tf, num, den, Ts=Ts, powers=powers)


@settings(max_examples=int(60 * SCALE), **FUZZ)
@given(M=st.sampled_from(MATRICES[:12]), nstates=st.sampled_from([0, 1, 2, 3, -1, 10**9, 1.5, "1", None]),
       Ts=st.sampled_from([1.0, 0.0, -1.0, np.nan]))
def test_fuzz_abcd_to_ss(M, nstates, Ts):
    guard(bio.abcd_to_ss, M, nstates, Ts=Ts)


# ============================================================================================
# Session actions
# ============================================================================================
def _same(a, b):
    (da, aa), (db, ab) = a, b
    da = {k: v for k, v in da.items() if k not in ("saved", "version")}
    db = {k: v for k, v in db.items() if k not in ("saved", "version")}
    return da == db and aa.keys() == ab.keys() and all(np.array_equal(aa[k], ab[k], equal_nan=True) for k in aa)


def _session():
    s = Session()
    s.add(DataItem(D, name="cl"), select=True)
    s.add(DataItem(TimeData(D.u, D.y, Ts=TS, name="no r"), name="no r"))
    s.add(DataItem(TimeData(D.u[:5], D.y[:5], r1=D.r1[:5], Ts=TS), name="short"))
    s.add(DataItem(TimeData(np.c_[D.u, D.u], np.c_[D.y, D.y], r1=np.c_[D.r1, D.r1], Ts=TS), name="mimo"))
    s.add(DataItem(TimeData(D.u, D.y, r1=D.r1, Ts=1.0), name="other Ts"))
    s.add(ControllerItem(C, name="C"))
    s.add(ModelItem(Estimate(model=control.tf([1.0], [1.0, 1.0]), method="imported"), name="continuous"))
    s.add(ControllerItem(tf_q([0, 1.0], [1, -1.5], TS), name="unstable C"))
    s.add(FrequencyItem(FreqData(W, H, Ts=TS), name="frf"))
    s.add(ModelItem(Estimate(model=G, method="imported"), name="G"))
    s.add(ModelItem(Estimate(model=control.frd(H, W), method="imported"), name="frd"))
    s.set_slot("working_data", s.data.items[0].id)
    s.set_slot("current_controller", s.controllers.items[0].id)
    return s


SESSION = _session()
SESSION_BYTES = SESSION.to_bytes()
ITEM_IDS = [it.id for it in SESSION.items()]
OPTION_VALUES = {
    "structure": [estimate.ARX(2, 2, 1), estimate.OE(2, 2, 1), estimate.FIR(5), estimate.ARX(60, 60, 1),
                  {"kind": "ARX", "na": 2, "nb": 2, "nk": 1}, {"kind": "nope"}, {}, {"kind": "ARX", "na": -1},
                  "ARX", None, 3],
    "nb": [2, 0, -1, 10**6, 2.5, "2", None], "nf": [2, 0, -1, 10**6, None], "nk": [1, 0, -1, 10**6],
    "auxiliary": [None, G, C, control.tf([1.0], [1.0, 1.0]), "x"], "factors": ["normalized", "polynomial", "x"],
    "tol": [1e-6, -1.0, np.nan], "max_iter": [5, 0, -1, 10**9], "sensitivity": [estimate.FIR(10, 0), None, "x"],
    "lag": [None, 5, -1, 10**9], "n_freq": [16, 0, 10**9], "period": [None, 10, 0, 10**9], "init": [None, [0, 0]],
    "progress": [None, 3, lambda f, m: None], "bogus": [1], "data": [D],
}


@settings(max_examples=int(150 * SCALE), **FUZZ)
@given(method=st.sampled_from(list(CLOSID_METHODS) + ["x", None, 3]),
       data_id=st.sampled_from([None] + ITEM_IDS + ["nope", 3]),
       controller_id=st.sampled_from([None] + ITEM_IDS + ["nope"]),
       opts=st.dictionaries(st.sampled_from(sorted(OPTION_VALUES)), st.integers(0, 10), max_size=3),
       require_stable=st.booleans())
def test_fuzz_identify_closid(method, data_id, controller_id, opts, require_stable):
    s = Session.from_bytes(SESSION_BYTES)
    kw = {k: OPTION_VALUES[k][i % len(OPTION_VALUES[k])] for k, i in opts.items()}
    if method in ("two_stage", "indirect", "coprime", "dual_youla") and "structure" not in kw and len(opts) % 2:
        kw["structure"] = estimate.ARX(2, 2, 1)       # half of the calls get as far as the engine
    if method == "tailor_made" and len(opts) % 2:
        kw.setdefault("nb", 2)
        kw.setdefault("nf", 2)
    before = s.to_state()
    out = guard(s.identify_closid, method, data_id=data_id, controller_id=controller_id, require_stable=require_stable,
                **kw)
    if isinstance(out, DataError):
        assert _same(before, s.to_state()), "a refused identify_closid changed the session"


@settings(max_examples=int(150 * SCALE), **FUZZ)
@given(item_id=st.sampled_from(ITEM_IDS + ["nope", None, 3, ""]),
       zone=st.sampled_from(list(ZONES) + ["x", None, 3, "", "Data", ["bin"], np.array(["bin", "x"])]))
def test_fuzz_drop(item_id, zone):
    s = Session.from_bytes(SESSION_BYTES)
    before = s.to_state()
    out = guard(s.drop, item_id, zone)
    if isinstance(out, DataError):
        assert _same(before, s.to_state()), "a refused drop changed the session"
    else:
        assert isinstance(out, str) and out


@st.composite
def session_bytes(draw):
    data = bytearray(SESSION_BYTES)
    for _ in range(draw(st.integers(1, 3))):
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "truncate", "insert"]))
        if op == "flip":
            data[i] ^= draw(st.integers(1, 255))
        elif op == "truncate":
            data = data[:i]
        else:
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


def _zip_with(json_text, arrays=b""):
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("session.json", json_text)
        if arrays is not None:
            zf.writestr("arrays.npz", arrays or _npz())
    return out.getvalue()


def _json_variants():
    import json

    with zipfile.ZipFile(io.BytesIO(SESSION_BYTES)) as zf:
        doc = json.loads(zf.read("session.json"))
        arrays = zf.read("arrays.npz")
    out = [_zip_with("{}"), _zip_with("[]"), _zip_with("null"), _zip_with("{" * 10000), _zip_with("x", None)]

    def walk(d, path=()):
        if isinstance(d, dict):
            for k, v in d.items():
                yield path + (k,)
                yield from walk(v, path + (k,))
        elif isinstance(d, list):
            for i, v in enumerate(d[:3]):
                yield path + (i,)
                yield from walk(v, path + (i,))

    paths = list(walk(doc))
    return doc, arrays, paths, out


DOC, DOC_ARRAYS, DOC_PATHS, FIXED_BAD = _json_variants()


@st.composite
def session_json(draw):
    import copy
    import json

    doc = copy.deepcopy(DOC)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(DOC_PATHS))
        node = doc
        try:
            for p in path[:-1]:
                node = node[p]
            node[path[-1]] = draw(st.sampled_from([None, -1, 10**30, 1.5, "x", [], {}, [1, 2], {"a": 1}, True, "nan"]))
        except (KeyError, IndexError, TypeError):
            pass
    return _zip_with(json.dumps(doc), DOC_ARRAYS)


@settings(max_examples=int(200 * SCALE), **FUZZ)
@given(st.one_of(session_bytes(), session_json(), st.sampled_from(FIXED_BAD), st.binary(max_size=200)))
def test_fuzz_session_from_bytes(data):
    guard(Session.from_bytes, data)


PATHS = ["/etc", "/nonexistent.csv", "", "a\x00b.csv", "/proc/self/status", "/dev/zero", "/dev/null", "/tmp",
         "~/x.mat", "C:\\x.csv", 3, None, ["x"], b"", bytearray(b"u,y\n1,2\n"), memoryview(b"\x00" * 10),
         io.StringIO("u,y\n1,2\n3,4\n"), io.BytesIO(b"")]


@settings(max_examples=int(60 * SCALE), **FUZZ)
@given(src=st.sampled_from(PATHS), reader=st.sampled_from(sorted(READERS)[:4] + ["Session.import_file"]),
       filename=st.sampled_from([None, "x.csv", "x.npz", "x.mat", "", "x"]))
def test_fuzz_sources_and_paths(src, reader, filename):
    fns = {"load_time_data": bio.load_time_data, "load_frequency_data": bio.load_frequency_data,
           "load_lti": bio.load_lti, "load_rst": bio.load_rst, "Session.import_file": Session().import_file}
    if isinstance(src, io.IOBase):
        src.seek(0)
    guard(fns[reader], src, filename=filename)
    guard(read_npz, src if not isinstance(src, io.IOBase) else b"x")


# ============================================================================================
# THETA matrices (SITB v4): random matrices around the valid layout
# ============================================================================================
@st.composite
def theta_matrices(draw):
    # the valid ARX matrix with entries replaced by hostile values, rows added or removed
    M = THETA_ARX.copy()
    for _ in range(draw(st.integers(0, 4))):
        i, j = draw(st.integers(0, M.shape[0] - 1)), draw(st.integers(0, M.shape[1] - 1))
        M[i, j] = draw(st.sampled_from([np.nan, np.inf, -1.0, 0.0, 2.5, 1e9, 7.0, -0.0, 1e-300, 3.0]))
    op = draw(st.sampled_from(["none", "drop_row", "add_row", "drop_col", "add_col", "transpose", "vector"]))
    if op == "drop_row":
        M = np.delete(M, draw(st.integers(0, M.shape[0] - 1)), axis=0)
    elif op == "add_row":
        M = np.vstack([M, np.zeros((draw(st.integers(1, 3)), M.shape[1]))])
    elif op == "drop_col":
        M = M[:, :draw(st.integers(0, M.shape[1] - 1))]
    elif op == "add_col":
        M = np.hstack([M, np.ones((M.shape[0], 2))])
    elif op == "transpose":
        M = M.T
    elif op == "vector":
        M = M.ravel()
    return M


def test_fuzz_parse_theta():
    @settings(max_examples=int(300 * SCALE), **FUZZ)
    @given(theta_matrices())
    def run(M):
        guard(btheta.parse_theta, M)
        guard(btheta.parse_theta_text, " ".join(map(str, np.atleast_2d(M)[0])) + ";" + "1 2 x")

    run()
