"""Import / export of boards.io with real files written by the tests (scipy.io.savemat for .mat)."""
import io
import os
import zipfile

import control
import numpy as np
import pytest
import scipy.io as sio
from scipy import signal

from boards import io as bio
from boards.items import ControllerItem, DataItem, FrequencyItem, ModelItem
from engines.data import DataError, FreqData, TimeData
from engines.estimate import ARX, Estimate
from engines.lti import freqresp, tf_q


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _savemat(path, **v):
    sio.savemat(path, v)
    return path


def _resp_equal(a, b, omega, rtol=1e-12):
    Ha, Hb = freqresp(a, omega), freqresp(b, omega)
    np.testing.assert_allclose(Ha, Hb, rtol=rtol, atol=1e-13)


def _signals(rng, N=200):
    u = rng.standard_normal(N)
    y = signal.lfilter([0, 0.5], [1, -0.8], u) + 0.1 * rng.standard_normal(N)
    r1 = rng.standard_normal(N)
    return u, y, r1


# --------------------------------------------------------------------------------------------
# time data
# --------------------------------------------------------------------------------------------
def test_time_csv_with_time_column(tmp_path, rng):
    u, y, r1 = _signals(rng)
    t = np.arange(u.size) * 0.01
    p = tmp_path / "exp.csv"
    np.savetxt(p, np.column_stack([t, u, y, r1]), delimiter=",", header="time,u,y,r1", comments="", fmt="%.17g")
    d = bio.load_time_data(p)
    assert d.name == "exp"
    assert d.Ts == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_array_equal(d.u, u)
    np.testing.assert_array_equal(d.y, y)
    np.testing.assert_array_equal(d.r1, r1)
    assert d.r2 is None


def test_time_csv_given_Ts_mimo_and_renamed_columns(tmp_path, rng):
    U = rng.standard_normal((50, 2))
    Y = rng.standard_normal((50, 2))
    p = tmp_path / "m.csv"
    text = "y2;u1;y1;u2\n" + "\n".join(";".join(repr(float(v)) for v in row) for row in np.column_stack([Y[:, 1], U[:, 0], Y[:, 0], U[:, 1]]))
    p.write_text(text)
    d = bio.load_time_data(p, Ts=0.5)
    np.testing.assert_array_equal(d.u, U)  # channels ordered by their number, not by column position
    np.testing.assert_array_equal(d.y, Y)
    assert d.Ts == 0.5
    q = tmp_path / "n.csv"
    q.write_text("volt,pos\n1,2\n3,4\n5,6\n")
    d2 = bio.load_time_data(q, Ts=1, columns={"u": "volt", "y": "pos"})
    np.testing.assert_array_equal(d2.y, [2, 4, 6])


def test_time_csv_bytes_and_comment_Ts():
    d = bio.load_time_data(b"# Ts = 0.25\nu,y\n1,0\n0,0.5\n1,0.4\n", filename="x.csv")
    assert d.Ts == 0.25 and d.N == 3


@pytest.mark.parametrize("text, words", [
    ("u,y\n1,2\n3,abc\n", ["abc"]),                          # text in numbers
    ("u,y\n1,2\n3,nan\n", ["NaN", "'y'"]),                   # NaN
    ("u,y\n1,2\n3\n", ["column"]),                           # wrong shape (ragged)
    ("u,y,r1\n1,2,3,4\n5,6\n", ["column"]),                   # ragged rows, right total count
    ("u y\n1 2\n3 4 5\n6\n", ["column"]),                     # the same, whitespace separated
    ("u,y\n", ["no data rows"]),                              # header only
    ("\n\n", ["no data rows"]),                               # empty of data
    ("a,b\n1,2\n3,4\n", ["no u"]),                            # no u / y columns
    ("t,u,y\n0,1,2\n1,3,4\n3,5,6\n", ["uniform"]),            # non-uniform time column
    ("u,y\n1,2\n3,4\n", ["sampling period"]),                 # no Ts at all
])
def test_time_csv_malformed(tmp_path, text, words):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(DataError) as ei:
        bio.load_time_data(p)
    for w in words:
        assert w in str(ei.value)


def test_time_empty_file(tmp_path):
    p = tmp_path / "e.csv"
    p.write_bytes(b"")
    with pytest.raises(DataError, match="empty"):
        bio.load_time_data(p)


def test_huge_file_refused_before_reading(tmp_path, monkeypatch):
    p = tmp_path / "huge.csv"
    with open(p, "wb") as fh:  # sparse file: 51 MB on paper, nothing on disk
        fh.truncate(bio.MAX_FILE_BYTES + 1024 * 1024)
    monkeypatch.setattr(bio.time_data, "_table", lambda *a: pytest.fail("a refused file must not be parsed"))
    with pytest.raises(DataError, match="refused"):
        bio.load_time_data(p, Ts=1)


def test_time_npz_and_mat(tmp_path, rng):
    u, y, r1 = _signals(rng)
    np.savez(tmp_path / "d.npz", u=u, y=y, r2=r1, Ts=0.1)
    d = bio.load_time_data(tmp_path / "d.npz")
    np.testing.assert_array_equal(d.r2, r1)
    assert d.Ts == 0.1
    # MATLAB: row vectors, other names picked by the caller, Ts from the call
    _savemat(tmp_path / "d.mat", uin=u[None, :], yout=y[None, :], h=0.2)
    d2 = bio.load_time_data(tmp_path / "d.mat", variables={"u": "uin", "y": "yout"})
    np.testing.assert_array_equal(d2.u, u)
    np.testing.assert_array_equal(d2.y, y)
    assert d2.Ts == 0.2


def test_time_mat_malformed(tmp_path, rng):
    _savemat(tmp_path / "a.mat", u=np.arange(10.0), y=np.arange(9.0), Ts=1.0)
    with pytest.raises(DataError, match="9 samples"):
        bio.load_time_data(tmp_path / "a.mat")
    _savemat(tmp_path / "b.mat", u=np.array([1.0, np.nan, 2.0]), y=np.ones(3), Ts=1.0)
    with pytest.raises(DataError, match="'u' contains NaN"):
        bio.load_time_data(tmp_path / "b.mat")
    _savemat(tmp_path / "c.mat", u="hello", y=np.ones(3), Ts=1.0)
    with pytest.raises(DataError, match="'u' is text"):
        bio.load_time_data(tmp_path / "c.mat")
    (tmp_path / "d.mat").write_bytes(b"this is not a mat file at all" * 10)
    with pytest.raises(DataError, match="not a readable MATLAB"):
        bio.load_time_data(tmp_path / "d.mat")
    with pytest.raises(DataError, match="no variable 'uu'"):
        bio.load_time_data(tmp_path / "a.mat", variables={"u": "uu"})


def test_huge_array_refused_from_header(tmp_path, monkeypatch):
    # an .npz whose .npy header claims a 10^12-element array (but holds a few bytes)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        hdr = io.BytesIO()
        np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (10 ** 12,)})
        zf.writestr("u.npy", hdr.getvalue() + b"\0" * 64)
    p = tmp_path / "h.npz"
    p.write_bytes(buf.getvalue())
    with pytest.raises(DataError, match="shape"):
        bio.load_time_data(p, Ts=1)
    # .mat: sizes are checked with whosmat before loadmat is called
    _savemat(tmp_path / "big.mat", u=np.zeros(5000), y=np.zeros(5000))
    monkeypatch.setattr(bio.sources, "MAX_ARRAY_BYTES", 10_000)
    monkeypatch.setattr(sio, "loadmat", lambda *a, **k: pytest.fail("loadmat must not run on a refused file"))
    with pytest.raises(DataError, match="too large"):
        bio.load_time_data(tmp_path / "big.mat", Ts=1)


def test_pickled_npz_refused(tmp_path):
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(tmp_path / "o.npz", "w") as zf:
        zf.write(tmp_path / "o.npy", "u.npy")
    with pytest.raises(DataError, match="pickle"):
        bio.load_time_data(tmp_path / "o.npz", Ts=1)


# --------------------------------------------------------------------------------------------
# frequency data
# --------------------------------------------------------------------------------------------
def _frf(K=40):
    w = np.logspace(-1, 2, K)
    G = control.tf([1.0, 2.0], [1.0, 0.4, 4.0])
    return w, freqresp(G, w)[0, 0]


def test_freq_csv_real_imag_and_mag_phase(tmp_path):
    w, H = _frf()
    p = tmp_path / "f.csv"
    np.savetxt(p, np.column_stack([w, H.real, H.imag]), delimiter=",", header="omega,real,imag", comments="", fmt="%.17g")
    d = bio.load_frequency_data(p)
    np.testing.assert_array_equal(d.omega, w)
    np.testing.assert_array_equal(d.H, H)
    assert d.Ts is None
    # magnitude in dB, phase in degrees, frequency in Hz
    q = tmp_path / "g.csv"
    np.savetxt(q, np.column_stack([w / (2 * np.pi), 20 * np.log10(np.abs(H)), np.rad2deg(np.angle(H))]),
               delimiter=",", header="frequency (Hz),magnitude (dB),phase (deg)", comments="", fmt="%.17g")
    d2 = bio.load_frequency_data(q)
    np.testing.assert_allclose(d2.omega, w, rtol=1e-14)
    np.testing.assert_allclose(d2.H, H, rtol=1e-12)
    # radians phase column, discrete time via Ts
    r = tmp_path / "h.csv"
    np.savetxt(r, np.column_stack([w, np.abs(H), np.angle(H)]), delimiter=",", header="w,mag,phase_rad", comments="",
               fmt="%.17g")
    d3 = bio.load_frequency_data(r, Ts=0.01)
    np.testing.assert_allclose(d3.H, H, rtol=1e-12)
    assert d3.Ts == 0.01


def test_freq_csv_mimo_columns(tmp_path):
    w = np.array([1.0, 2.0, 3.0])
    H = np.arange(12).reshape(2, 2, 3) * (1 + 1j)
    cols, names = [w], ["omega"]
    for i in range(2):
        for k in range(2):
            cols += [H[i, k].real, H[i, k].imag]
            names += [f"re_{i + 1}{k + 1}", f"im_{i + 1}{k + 1}"]
    p = tmp_path / "m.csv"
    np.savetxt(p, np.column_stack(cols), delimiter=",", header=",".join(names), comments="")
    np.testing.assert_array_equal(bio.load_frequency_data(p).H, H)


@pytest.mark.parametrize("text, match", [
    ("real,imag\n1,2\n", "no frequency column"),
    ("omega,foo\n1,2\n", "no response columns"),
    ("omega,real,imag\n1,2,3\n1,2,3\n", "unique"),
    ("omega,real,imag\n-1,2,3\n", "non-negative"),
])
def test_freq_csv_malformed(tmp_path, text, match):
    p = tmp_path / "x.csv"
    p.write_text(text)
    with pytest.raises(DataError, match=match):
        bio.load_frequency_data(p)


def test_freq_npz_plain_and_layout_orders(tmp_path):
    w, H = _frf()
    np.savez(tmp_path / "a.npz", omega=w, H=H)
    np.testing.assert_array_equal(bio.load_frequency_data(tmp_path / "a.npz").H, H)
    H3 = np.stack([np.stack([H, 2 * H, 3 * H]), np.stack([4 * H, 5 * H, 6 * H])])  # (2, 3, K)
    np.savez(tmp_path / "b.npz", w=w, G=H3.transpose(2, 0, 1))  # (K, p, m)
    np.testing.assert_array_equal(bio.load_frequency_data(tmp_path / "b.npz").H, H3)
    np.savez(tmp_path / "c.npz", omega=w, H=H[:-1])
    with pytest.raises(DataError, match="does not fit"):
        bio.load_frequency_data(tmp_path / "c.npz", layout="plain")


def test_freq_mat_mvfr_vertical_horizontal_ambiguous(tmp_path):
    K = 5
    w = np.linspace(1, 5, K)
    H = (np.arange(2 * 3 * K) + 1j * np.arange(2 * 3 * K)[::-1]).reshape(2, 3, K)
    vert = np.concatenate([H[:, :, k] for k in range(K)], axis=0)  # (K p) x m
    horiz = np.concatenate([H[:, :, k] for k in range(K)], axis=1)  # p x (K m)
    _savemat(tmp_path / "v.mat", omega=w, G=vert)
    _savemat(tmp_path / "h.mat", omega=w, G=horiz)
    np.testing.assert_array_equal(bio.load_frequency_data(tmp_path / "v.mat").H, H)
    np.testing.assert_array_equal(bio.load_frequency_data(tmp_path / "h.mat", layout="mvfr").H, H)
    # 10 x 10 with 5 frequencies: 2x10 blocks stacked, or 10x2 blocks side by side -> refused
    _savemat(tmp_path / "amb.mat", omega=w, G=np.ones((10, 10)))
    with pytest.raises(DataError, match="vertical"):
        bio.load_frequency_data(tmp_path / "amb.mat", layout="mvfr")
    d = bio.load_frequency_data(tmp_path / "amb.mat", layout="mvfr", orientation="horizontal")
    assert d.shape == (10, 2)


def test_freq_mat_freqfunc(tmp_path):
    w, H = _frf(12)
    amp, ph = np.abs(H), np.rad2deg(np.angle(H))
    # SISO FREQFUNC with s.d. columns and a spectrum column pair that must be refused or ignored
    codes = [101, 1, 51, 21, 71]
    F = np.vstack([codes, np.column_stack([w, amp, 0 * w, ph, 0 * w])])
    _savemat(tmp_path / "ff.mat", ff=F)
    d = bio.load_frequency_data(tmp_path / "ff.mat")
    np.testing.assert_allclose(d.H, H, rtol=1e-12)
    np.testing.assert_array_equal(d.omega, w)
    # 2 outputs x 1 input
    F2 = np.vstack([[101, 1, 21, 1101, 1001, 1021],
                    np.column_stack([w, amp, ph, w, 2 * amp, ph + 90])])
    _savemat(tmp_path / "ff2.mat", ff=F2)
    d2 = bio.load_frequency_data(tmp_path / "ff2.mat", layout="freqfunc")
    assert d2.shape == (2, 1)
    np.testing.assert_allclose(d2.H[1, 0], 2j * H, rtol=1e-12)
    _savemat(tmp_path / "bad.mat", ff=np.vstack([[101, 1], np.column_stack([w, amp])]))
    with pytest.raises(DataError, match="phase"):
        bio.load_frequency_data(tmp_path / "bad.mat", layout="freqfunc")


def test_freq_mat_varying(tmp_path):
    K = 7
    w = np.logspace(0, 1, K)
    H = np.arange(2 * 2 * K).reshape(2, 2, K) * (1 - 0.5j)
    V = np.zeros((2 * K + 1, 3), complex)
    for k in range(K):
        V[2 * k:2 * k + 2, :2] = H[:, :, k]
    V[:K, 2] = w
    V[-1, 0] = K
    V[-1, -1] = np.inf
    _savemat(tmp_path / "var.mat", sysg=V)
    d = bio.load_frequency_data(tmp_path / "var.mat")
    np.testing.assert_array_equal(d.H, H)
    np.testing.assert_array_equal(d.omega, w)
    V[-1, 0] = 4  # wrong point count
    _savemat(tmp_path / "var2.mat", sysg=V)
    with pytest.raises(DataError, match="multiple"):
        bio.load_frequency_data(tmp_path / "var2.mat", layout="varying")


# --------------------------------------------------------------------------------------------
# models and controllers
# --------------------------------------------------------------------------------------------
W = np.linspace(0.01, 3.1, 50)


def test_numden_matrix_descending_z():
    G = bio.load_lti([[0, 0.5], [1, -0.9]])  # ALGORITHMS §1.2 example: 0.5 / (z - 0.9)
    ref = control.tf([0.5], [1, -0.9], 1.0)
    _resp_equal(G, ref, W)
    # the same arrays read as ascending q^-1 (lfilter) give the same system
    _resp_equal(G, tf_q([0, 0.5], [1, -0.9], 1.0), W)
    assert G.dt == 1.0


def test_numden_padding_pitfall(tmp_path):
    """[0.5] over [1, -0.9] is 0.5/(z - 0.9) in descending z but 0.5/(1 - 0.9 q^-1) in lfilter order."""
    _savemat(tmp_path / "c.mat", num=np.array([[0.5]]), den=np.array([[1.0, -0.9]]), Ts=0.1)
    G = bio.load_lti(tmp_path / "c.mat")
    _resp_equal(G, control.tf([0.5], [1, -0.9], 0.1), W * 10)
    # exported again as [num; den]: equal-length rows, padded in front
    np.testing.assert_array_equal(bio._lti_arrays(G)["numden"], [[0, 0.5], [1, -0.9]])
    # the wrong (lfilter) reading has a different response: the test would catch a wrong pad
    wrong = tf_q([0.5], [1, -0.9], 0.1)
    assert np.max(np.abs(freqresp(G, W * 10) - freqresp(wrong, W * 10))) > 0.1
    # explicitly ascending q^-1 vectors are padded at the end
    H = bio.numden_to_tf([0.5], [1, -0.9], Ts=0.1, powers="q-1")
    _resp_equal(H, wrong, W * 10)
    # the simulated step response confirms the one-sample delay of 0.5/(z - 0.9)
    y = signal.dlsim((np.asarray(G.num[0][0]).ravel(), np.asarray(G.den[0][0]).ravel(), 0.1), np.ones(3))[1].ravel()
    np.testing.assert_allclose(y, [0, 0.5, 0.95])


def test_numden_improper_and_bad():
    with pytest.raises(DataError, match="improper"):
        bio.load_lti([[1, 0, 0], [0, 1, -0.5]])
    with pytest.raises(DataError, match="denominator is zero"):
        bio.load_lti([[1, 0], [0, 0]])
    with pytest.raises(DataError, match="2 rows"):
        bio.load_lti(np.ones((3, 3)))
    with pytest.raises(DataError, match="different lengths|rows of different"):
        bio.load_lti([[1, 2], [1, 2, 3]])
    with pytest.raises(DataError, match="not a number"):
        bio.load_lti("[1 2; 1 x]")
    with pytest.raises(DataError, match="NaN"):
        bio.load_lti([[0, 1], [1, np.nan]])


def test_text_matrix_and_abcd():
    G = bio.load_lti("[0 0.5; 1 -0.9]", Ts=0.5)
    _resp_equal(G, control.tf([0.5], [1, -0.9], 0.5), W * 2)
    A = np.array([[0.5, 0.1], [0.0, 0.3]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, -1.0], [0.0, 2.0]])
    D = np.array([[0.0], [0.1]])
    M = np.block([[A, B], [C, D]])
    S = bio.load_lti(M, form="abcd", nstates=2, Ts=1.0)
    np.testing.assert_array_equal(S.A, A)
    np.testing.assert_array_equal(S.D, D)
    assert (S.noutputs, S.ninputs) == (2, 1)
    with pytest.raises(DataError, match="nstates"):
        bio.load_lti(M, form="abcd")
    with pytest.raises(DataError, match="nstates must be"):
        bio.load_lti(M, form="abcd", nstates=5)
    # mu-tools SYSTEM packing: extra column with n on top, -inf corner
    Sm = np.zeros((5, 4))
    Sm[:4, :3] = M
    Sm[0, -1] = 2
    Sm[-1, -1] = -np.inf
    S2 = bio.load_lti(Sm)
    np.testing.assert_array_equal(S2.B, B)
    buf = io.BytesIO()
    sio.savemat(buf, {"sys": Sm})
    S3 = bio.load_lti(buf.getvalue(), filename="sys.mat")
    np.testing.assert_array_equal(S3.C, C)


def test_lti_from_mat_npz_text_files(tmp_path):
    A = np.array([[0.9]])
    _savemat(tmp_path / "s.mat", A=A, B=np.array([[1.0]]), C=np.array([[2.0]]), D=np.array([[0.0]]), Ts=0.01)
    S = bio.load_lti(tmp_path / "s.mat")
    assert S.dt == 0.01 and S.nstates == 1
    np.savez(tmp_path / "n.npz", numden=np.array([[0, 0.2, 0.1], [1, -1.2, 0.5]]))
    G = bio.load_lti(tmp_path / "n.npz", Ts=2.0)
    _resp_equal(G, tf_q([0, 0.2, 0.1], [1, -1.2, 0.5], 2.0), W / 2)
    (tmp_path / "c.txt").write_text("# form = abcd\n# nstates = 1\n# Ts = 0.5\n0.9 1\n2 0\n")
    S3 = bio.load_lti(tmp_path / "c.txt")
    assert S3.dt == 0.5 and S3.nstates == 1
    np.savez(tmp_path / "none.npz", foo=np.ones(3))
    with pytest.raises(DataError, match="holds no model"):
        bio.load_lti(tmp_path / "none.npz")


# --------------------------------------------------------------------------------------------
# export and re-import of every item kind
# --------------------------------------------------------------------------------------------
def _items(rng):
    u, y, r1 = _signals(rng, 100)
    di = DataItem(TimeData(u, y, r1=r1, Ts=0.05, name="exp"))
    w, H = _frf(30)
    fi = FrequencyItem(FreqData(w, H, name="frf"))
    fi_mimo = FrequencyItem(FreqData(w[:5], np.arange(20).reshape(2, 2, 5) + 1j, Ts=None, name="frf2"))
    ci = ControllerItem(tf_q([0.8, -0.6], [1, -1], 0.05), name="PI")
    est = ARX(2, 2, 1).fit(u, y, Ts=0.05)
    mi = ModelItem(est, name="arx")
    ss = control.ss([[0.5, 0.1], [0, 0.2]], [[1, 0], [0, 1]], [[1, 1]], [[0, 0]], 0.05)
    mi_mimo = ModelItem(Estimate(model=ss, method="imported"), name="ss")
    return di, fi, fi_mimo, ci, mi, mi_mimo


@pytest.mark.parametrize("fmt", ["mat", "npz", "csv"])
def test_export_reimport_every_kind(tmp_path, rng, fmt):
    di, fi, fi_mimo, ci, mi, mi_mimo = _items(rng)
    p = bio.save_item(di, tmp_path / f"d.{fmt}")
    d = bio.load_time_data(p)
    np.testing.assert_array_equal(d.u, di.data.u)
    np.testing.assert_array_equal(d.y, di.data.y)
    np.testing.assert_array_equal(d.r1, di.data.r1)
    assert d.Ts == pytest.approx(di.data.Ts, rel=1e-15)
    for f in (fi, fi_mimo):
        p = bio.save_item(f, tmp_path / f"f.{fmt}")
        g = bio.load_frequency_data(p)
        np.testing.assert_array_equal(g.omega, f.data.omega)
        np.testing.assert_array_equal(g.H, f.data.H)
    for it in (ci, mi, mi_mimo):
        p = bio.save_item(it, tmp_path / f"m.{fmt}")
        sys = bio.load_lti(p)
        assert sys.dt == bio.to_control(it).dt
        _resp_equal(sys, bio.to_control(it), W * 20, rtol=1e-10)
    assert not [q for q in os.listdir(tmp_path) if q.endswith(".tmp") or ".tmp" in q]


def test_export_mat_contents(tmp_path, rng):
    *_, mi, _ = _items(rng)
    bio.save_item(mi, tmp_path / "m.mat")
    v = sio.loadmat(tmp_path / "m.mat")
    np.testing.assert_array_equal(v["covariance"], mi.estimate.covariance)
    np.testing.assert_array_equal(v["parameters"].ravel(), mi.estimate.parameters)
    nd = v["numden"]
    assert nd.shape[0] == 2 and nd[1, 0] == 1.0  # [num; den], descending z, equal length
    with pytest.raises(DataError, match="fmt must be"):
        bio.item_bytes(mi, "xlsx")


def test_to_control():
    c = ControllerItem(tf_q([1.0], [1.0, -0.5], 1.0))
    assert isinstance(bio.to_control(c), control.TransferFunction)
    with pytest.raises(DataError):
        bio.to_control(DataItem(TimeData(np.ones(3), np.ones(3))))


def test_headerless_csv_with_column_roles(tmp_path):
    p = tmp_path / "raw.txt"
    p.write_text("0 1 2\n0.5 3 4\n1.0 5 6\n")
    with pytest.raises(DataError, match="no header row"):
        bio.load_time_data(p)
    d = bio.load_time_data(p, columns=["t", "u", "y"])
    assert d.Ts == 0.5
    np.testing.assert_array_equal(d.y, [2, 4, 6])


@pytest.mark.parametrize("ext", ["csv", "txt", "npz", "mat"])
def test_garbage_never_crashes(ext):
    """Random bytes and random text: every reader raises DataError, nothing else."""
    from boards import Session

    rng = np.random.default_rng(7)
    alphabet = np.array(list("0123456789.,;-+eE \n#=abcnaNinf[]uyt"))
    blobs = [rng.bytes(int(n)) for n in rng.integers(1, 400, 15)]
    blobs += ["".join(rng.choice(alphabet, int(n))).encode() for n in rng.integers(1, 300, 25)]
    # damaged real files: truncated / bit-flipped .mat and .npz
    buf = io.BytesIO()
    sio.savemat(buf, {"u": np.arange(20.0), "y": np.arange(20.0), "Ts": 1.0})
    good_mat = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, u=np.arange(20.0), y=np.arange(20.0), Ts=1.0)
    good_npz = buf.getvalue()
    for good in (good_mat, good_npz):
        for cut in (10, 60, len(good) // 2, len(good) - 5):
            blobs.append(good[:cut])
        for pos in rng.integers(0, len(good), 10):
            b = bytearray(good)
            b[int(pos)] ^= 0xFF
            blobs.append(bytes(b))
    for blob in blobs:
        for fn in (lambda: bio.load_time_data(blob, filename=f"x.{ext}", Ts=1.0),
                   lambda: bio.load_frequency_data(blob, filename=f"x.{ext}"),
                   lambda: bio.load_lti(blob, filename=f"x.{ext}"),
                   lambda: Session().import_file(blob, f"x.{ext}")):
            try:
                fn()
            except DataError:
                pass


@pytest.mark.parametrize("bad, words", [
    ("three,4", ["data row 21", "'u'", "'three'"]),        # text in a number
    ("3,4,5", ["data row 21", "3 fields"]),               # a row too long
    ("3,nan", ["data row 21", "'y'"]),                    # NaN
])
def test_csv_error_rows_are_counted_as_the_user_counts_data_rows(bad, words):
    """Issue 30 item 8: the 21st data row is "data row 21" (numpy's messages said "row 20")."""
    text = "u,y\n" + "".join(f"{i},{i % 3}\n" for i in range(20)) + bad + "\n"
    with pytest.raises(DataError) as ei:
        bio.load_time_data(text.encode(), filename="x.csv", Ts=1.0)
    for w in words:
        assert w in str(ei.value)
    assert "row 20" not in str(ei.value)


def test_csv_quoted_numbers_are_read():
    d = bio.load_time_data(b'u,y\n"1","2"\n"3","4"\n', filename="q.csv", Ts=1.0)
    np.testing.assert_array_equal(d.y, [2.0, 4.0])
