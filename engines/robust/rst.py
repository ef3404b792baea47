"""RST controllers and the affine plant parametrisations of the Holmberg procedure ([HVB] §2; ALGORITHMS §5.2)."""
from __future__ import annotations

from dataclasses import dataclass
import control
import numpy as np
from scipy import signal
from ..checks import MAX_SAMPLES, as_choice, as_int, as_real_array
from ..data import DataError, TimeData
from ..lti import check_lti, q_coeffs, tf_q
from ..poly import is_stable_poly as _stable, padd as _padd, pmul as _pmul
from ..poly import trim as _trimb
from ..types import ArrayLike, FloatArray, JSONDict, LTIModel, StructureSpec


#: samples dropped from the start of every filtered sum (filter start-up, ALGORITHMS §5.11)
SKIP = 10

# --------------------------------------------------------------------------------------------
# polynomial helpers (ascending powers of q^-1)
# --------------------------------------------------------------------------------------------
def _poly(name: str, p: ArrayLike, monic: bool = False, min_len: int = 1) -> FloatArray:
    p = as_real_array(name, p, ndim=1, min_len=min_len, atleast_1d=True)
    if p.size == 0:
        raise DataError(f"{name} must have at least one coefficient")
    if monic and p[0] == 0:
        raise DataError(f"{name} must have a nonzero constant term (it is normalised to 1), got {p.tolist()}")
    return p


#: work bounds of design() (see there) and sample_check(): every call ends in seconds
DESIGN_MAX_EVALUATIONS = 6000
DESIGN_MAX_WORK = 6_000_000
DESIGN_MAX_CHECK = 50_000_000
SAMPLE_CHECK_MAX = 1_000_000


def _numbers(name: str, value: ArrayLike, kinds: str) -> np.ndarray:
    """``value`` as a numeric array of dtype kind in ``kinds`` (NaN allowed: internal callers
    pass roots of polynomials), size-checked; DataError otherwise."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise DataError(f"{name} must be an array of numbers ({exc})") from None
    if arr.dtype == object or arr.dtype.kind not in kinds:
        raise DataError(f"{name} must be an array of {'real ' if 'c' not in kinds else ''}numbers, "
                        f"got dtype {arr.dtype}")
    if arr.size > MAX_SAMPLES:
        raise DataError(f"{name} has {arr.size} elements; at most {MAX_SAMPLES} are accepted")
    return arr


# --------------------------------------------------------------------------------------------
# RST controller
# --------------------------------------------------------------------------------------------
class RST:
    """RST controller ``R(q^-1) u = -S(q^-1) y + T(q^-1) r`` ([HVB] eq. 1).

    Parameters
    ----------
    R : array_like
        ``1 + r1 q^-1 + ...``; a nonzero ``R[0]`` is normalised to 1 (S and T scaled with it).
    S : array_like
        ``s0 + s1 q^-1 + ...``.
    T : array_like or float, optional
        Feedforward polynomial (the paper uses a constant ``t0``). Default ``S(1)`` (1 if
        ``S(1) = 0``): the same static reference response as a unity-feedback loop with the
        reference in front of C.

    Notes
    -----
    As a python-control controller it is ``C = S/R`` (negative feedback, :meth:`to_lti`); the
    Holmberg reference enters the Delft loop as ``r1 = (T/R) r`` (:meth:`reference_filter`).
    ``eta`` is the paper's ``(r1 .. r_degR, s0 .. s_degS, t0 ..)``.

    Examples
    --------
    >>> K = RST([1, -0.11], [0.1344, -0.091], 0.0499)     # eta_i of [HVB] §6.1
    >>> C = K.to_lti(0.005)
    >>> RST.from_lti(C, T=0.0499).eta.round(4).tolist()
    [-0.11, 0.1344, -0.091, 0.0499]
    """

    __slots__ = ("R", "S", "T")
    R: FloatArray
    S: FloatArray
    T: FloatArray

    def __init__(self, R: ArrayLike, S: ArrayLike, T: ArrayLike | None = None) -> None:
        R = _poly("R", R, monic=True)
        S = _poly("S", S)
        if T is None:   # S(1), or 1 when S(1) = 0 (S with a differentiator)
            T = np.atleast_1d(S.sum() if abs(S.sum()) > 1e-12 * max(1.0, np.abs(S).max()) else 1.0)
        else:
            T = _poly("T", T)
        r0 = R[0]
        R, S, T = _trimb(R / r0), _trimb(S / r0), _trimb(T / r0)
        for a in (R, S, T):
            a.flags.writeable = False
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "S", S)
        object.__setattr__(self, "T", T)

    def __setattr__(self, k, v):
        raise AttributeError("RST is immutable")

    def __reduce__(self):
        # pickling (a process pool's worker): __init__ again; R is monic already, so R, S, T come back equal
        return (type(self), (self.R, self.S, self.T))

    def __repr__(self):
        f = lambda a: "[" + ", ".join(f"{x:.6g}" for x in a) + "]"  # noqa: E731
        return f"RST(R={f(self.R)}, S={f(self.S)}, T={f(self.T)})"

    def __eq__(self, other):
        return (isinstance(other, RST) and self.R.shape == other.R.shape and self.S.shape == other.S.shape
                and self.T.shape == other.T.shape and np.array_equal(self.R, other.R)
                and np.array_equal(self.S, other.S) and np.array_equal(self.T, other.T))

    __hash__ = None  # type: ignore[assignment]  # compared by value: unhashable on purpose

    @property
    def eta(self) -> FloatArray:
        """The paper's controller vector ``(r1 .. r_degR, s0 .. s_degS, t0 ..)``."""
        return np.concatenate([self.R[1:], self.S, self.T])

    @property
    def deg_R(self) -> int:
        return self.R.size - 1

    @property
    def deg_S(self) -> int:
        return self.S.size - 1

    def to_lti(self, Ts: float = 1.0) -> LTIModel:
        """The feedback part ``C = S/R`` as a python-control TransferFunction (dt = Ts)."""
        return tf_q(self.S, self.R, Ts)

    def reference_filter(self, Ts: float = 1.0) -> LTIModel:
        """``T/R``: the Holmberg reference r enters the Delft loop as ``r1 = (T/R) r``."""
        return tf_q(self.T, self.R, Ts)

    @classmethod
    def from_lti(cls, C: LTIModel, T: ArrayLike | None = None) -> RST:
        """RST controller with ``S/R = C`` (``R`` monic) from a discrete SISO python-control model.

        Parameters
        ----------
        C : control.TransferFunction or control.StateSpace
            Discrete-time SISO controller (negative feedback).
        T : array_like or float, optional
            Feedforward polynomial; default ``S(1)`` (see :class:`RST`).
        """
        check_lti("C", C, discrete=True, siso=True)
        S, R = q_coeffs(C)
        return cls(_trimb(R), _trimb(S), T)

    def to_dict(self) -> JSONDict:
        """JSON-serialisable form for session files."""
        return {"kind": "RST", "R": self.R.tolist(), "S": self.S.tolist(), "T": self.T.tolist()}

    @classmethod
    def from_dict(cls, d: JSONDict) -> RST:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, dict) or d.get("kind", "RST") != "RST" or not {"R", "S", "T"} <= set(d):
            raise DataError("an RST dict needs the keys 'R', 'S', 'T' (and kind 'RST'), got "
                            f"{sorted(d) if isinstance(d, dict) else type(d).__name__}")
        return cls(d["R"], d["S"], d["T"])


def as_rst(name: str, controller: RST | LTIModel, Ts: float | None = None) -> RST:
    """The controller as an :class:`RST`: an RST as is, a discrete SISO python-control model via
    :meth:`RST.from_lti`; ``name`` is the argument named in the DataError otherwise."""
    if isinstance(controller, RST):
        return controller
    if isinstance(controller, control.LTI):
        check_lti(name, controller, Ts=Ts, discrete=True, siso=True)
        return RST.from_lti(controller)
    raise DataError(f"{name} must be an RST controller or a discrete SISO python-control model, "
                    f"got {type(controller).__name__}")


# --------------------------------------------------------------------------------------------
# plant parametrizations (affine in theta)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PlantStructure:
    """Plant model ``A(theta) y = B_d(theta) u`` affine in ``theta``.

    ``A = A0 + sum_k theta_k dA[k]`` and ``B_d = B0 + sum_k theta_k dB[k]``, with ``A0[0] = 1``,
    ``dA[:, 0] = 0`` (A monic for every theta) and ``B_d`` strictly causal (``B0[0] = dB[:, 0] =
    0``), so that ``A_c = A R + B_d S`` has constant term 1 for every theta (needed by
    :func:`robust_margin`). Build with :meth:`general` or :meth:`maglev`.
    """

    name: str
    A0: np.ndarray
    B0: np.ndarray
    dA: np.ndarray
    dB: np.ndarray
    names: tuple

    @property
    def n(self) -> int:
        return len(self.names)

    @classmethod
    def general(cls, na: int, nb: int, d: int = 1) -> PlantStructure:
        """[HVB] §2.1: ``theta = (a1 .. a_na, b_d .. b_(d+nb-1))``.

        ``A = 1 + a1 q^-1 + .. + a_na q^-na``, ``B_d = b_d q^-d + .. + b_(d+nb-1) q^-(d+nb-1)``
        (nb coefficients from delay d >= 1, the SITB nb/nk convention).
        """
        na = as_int("na", na, 0)
        nb = as_int("nb", nb, 1)
        d = as_int("d", d, 1)
        n = na + nb
        dA = np.zeros((n, na + 1))
        dB = np.zeros((n, d + nb))
        for k in range(na):
            dA[k, k + 1] = 1.0
        for k in range(nb):
            dB[na + k, d + k] = 1.0
        names = tuple(f"a{k + 1}" for k in range(na)) + tuple(f"b{d + k}" for k in range(nb))
        return cls(f"general({na},{nb},{d})", np.eye(1, na + 1)[0], np.zeros(d + nb), dA, dB, names)

    @classmethod
    def maglev(cls) -> PlantStructure:
        """[HVB] (14): ``A = 1 - beta q^-1 + q^-2``, ``B_d = gamma (q^-1 + q^-2)``, theta = (beta, gamma)."""
        return cls("maglev", np.array([1.0, 0.0, 1.0]), np.zeros(3),
                   np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 0.0]]),
                   np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]]), ("beta", "gamma"))

    def polys(self, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(A, B_d)`` for a parameter vector theta."""
        theta = self.check_theta("theta", theta)
        return self.A0 + theta @ self.dA, self.B0 + theta @ self.dB

    def check_theta(self, name: str, theta: ArrayLike) -> FloatArray:
        theta = as_real_array(name, theta, ndim=1, atleast_1d=True)
        if theta.size != self.n:
            raise DataError(f"{name} must have {self.n} entries {self.names} for the {self.name} structure, "
                            f"got {theta.size}")
        return theta

    def model(self, theta: ArrayLike, Ts: float = 1.0) -> LTIModel:
        """The plant model ``B_d/A`` as a python-control TransferFunction."""
        A, B = self.polys(theta)
        return tf_q(B, A, Ts)

    def to_dict(self) -> JSONDict:
        if self.name == "maglev":
            return {"structure": "maglev"}
        na = self.dA.shape[1] - 1
        nb = self.n - na
        d = self.dB.shape[1] - nb
        return {"structure": "general", "na": na, "nb": nb, "d": d}

    @classmethod
    def from_dict(cls, d: JSONDict | StructureSpec) -> PlantStructure:
        return _as_structure("structure", d)


def _as_structure(name: str, spec: StructureSpec) -> PlantStructure:
    if isinstance(spec, PlantStructure):
        return spec
    if isinstance(spec, str):
        as_choice(name, spec, ("maglev",))
        return PlantStructure.maglev()
    if isinstance(spec, dict):
        kind = spec.get("structure")
        if kind == "maglev":
            return PlantStructure.maglev()
        if kind == "general":
            # general() validates the orders: a missing one (None) is a DataError there
            return PlantStructure.general(spec.get("na"), spec.get("nb"), spec.get("d", 1))  # type: ignore[arg-type]
        raise DataError(f"{name}: dict must have structure 'maglev' or 'general', got {kind!r}")
    if isinstance(spec, (tuple, list)) and len(spec) in (2, 3):
        return PlantStructure.general(*spec)
    raise DataError(f"{name} must be 'maglev', a tuple (na, nb, d) or a PlantStructure, got {spec!r}")


def _affine_ac(structure, rst, theta):
    """A_c(theta', eta) = c0 + sum_k (theta'_k - theta_k) G[k]: coefficients c0 (L,), G (n, L)."""
    return _affine_ac_rs(structure, rst.R, rst.S, theta)


def _affine_ac_rs(structure, R, S, theta):
    A = structure.A0 + theta @ structure.dA
    B = structure.B0 + theta @ structure.dB
    c0 = _padd(_pmul(A, R), _pmul(B, S))
    G = np.array([_padd(_pmul(structure.dA[k], R), _pmul(structure.dB[k], S), np.zeros(c0.size))
                  for k in range(structure.n)])
    L = max(c0.size, G.shape[1])
    c0 = np.pad(c0, (0, L - c0.size))
    G = np.pad(G, ((0, 0), (0, L - G.shape[1])))
    # trailing coefficients that are zero for every theta carry no roots
    keep = np.flatnonzero((np.abs(c0) > 0) | np.any(np.abs(G) > 0, axis=0))
    L = keep[-1] + 1 if keep.size else 1
    return c0[:L], G[:, :L]


def closed_loop_poly(theta: ArrayLike, controller: RST | LTIModel, structure: StructureSpec = "maglev") -> FloatArray:
    """``A_c(theta, eta) = A(theta) R(eta) + B_d(theta) S(eta)`` ([HVB] eq. 3), ascending q^-1.

    Examples
    --------
    >>> K = RST([1, -0.11], [0.1344, -0.091], 0.0499)
    >>> closed_loop_poly([2.0203, 0.9217], K).round(6).tolist()
    [1.0, -2.006424, 1.262235, -0.193875]
    """
    structure = _as_structure("structure", structure)
    rst = as_rst("controller", controller)
    A, B = structure.polys(theta)
    return _trimb(_padd(_pmul(A, rst.R), _pmul(B, rst.S)))


def _reference(data, rst, reference):
    """Holmberg's r: given, or rebuilt from the Delft signals by T r = R r1 + S r2."""
    if reference is not None:
        r = as_real_array("reference", reference, ndim=1)
        if r.size != data.N:
            raise DataError(f"reference has {r.size} samples but the data have {data.N}")
        return r
    if data.r1 is None and data.r2 is None:
        raise DataError("the data carry neither r1 nor r2; give the reference r explicitly (reference=...)")
    acc = np.zeros(data.N)
    if data.r1 is not None:
        acc += signal.lfilter(rst.R, [1.0], np.asarray(data.r1, float).reshape(data.N, -1)[:, 0])
    if data.r2 is not None:
        acc += signal.lfilter(rst.S, [1.0], np.asarray(data.r2, float).reshape(data.N, -1)[:, 0])
    if rst.T[0] == 0:
        raise DataError("T has a zero constant term: r cannot be rebuilt from r1/r2; give the reference explicitly")
    if rst.T.size == 1:
        return acc / rst.T[0]
    if not _stable(rst.T):
        raise DataError("T has roots on or outside the unit circle: r cannot be rebuilt from r1/r2; "
                        "give the reference explicitly")
    return signal.lfilter([1.0], rst.T, acc)


def _siso_data(data):
    if not isinstance(data, TimeData):
        raise DataError(f"data must be a TimeData, got {type(data).__name__}")
    if data.nu != 1 or data.ny != 1:
        raise DataError(f"the Holmberg procedure is SISO; the data have {data.ny} outputs x {data.nu} inputs")
    return np.asarray(data.u, float).reshape(-1), np.asarray(data.y, float).reshape(-1)


def unmodeled_response(data: TimeData, controller: RST | LTIModel, theta: ArrayLike,
                       structure: StructureSpec = "maglev",
                       reference: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
    """``e_u = y - y_m`` with ``y_m = B_d T / A_c r`` ([HVB] eq. 4-5) for the model theta.

    Returns
    -------
    e_u, y_m : ndarray
        Unmodeled and modeled responses (zero initial state).
    """
    _, y = _siso_data(data)
    structure = _as_structure("structure", structure)
    rst = as_rst("controller", controller, data.Ts)
    r = _reference(data, rst, reference)
    Ac = closed_loop_poly(theta, rst, structure)
    if not _stable(Ac):
        raise DataError("A_c(theta, eta) is unstable: the model does not stabilise with this controller")
    _, B = structure.polys(theta)
    ym = signal.lfilter(_pmul(B, rst.T), Ac, r)
    return y - ym, ym
