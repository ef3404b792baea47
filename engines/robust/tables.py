"""The rows the robust results show in Jupyter (their ``_repr_html_``, built with :mod:`engines.display`)."""
from __future__ import annotations

from typing import Any

import numpy as np

from .. import display as dsp
from ..lti import stable_poles


def poles_row(label: str, p: Any) -> tuple[str, str]:
    """``(label, "stable: 0.9, 0.5±0.1j")``: discrete-time poles, rounded, with the verdict of the
    engines' stability predicate."""
    p = np.ravel(np.asarray(p, complex))
    n_bad = int(np.count_nonzero(~stable_poles(p, discrete=True)))
    verdict = "stable" if n_bad == 0 else f"{n_bad} unstable"
    return label, f"{verdict}: {dsp.nums(np.round(p, 4), 4)}"


def poly_text(a: Any) -> str:
    """A polynomial in q^-1 as its coefficients ``[1, -1.5, 0.7]`` (ascending powers)."""
    return "[" + ", ".join(dsp.num(x, 5) for x in np.ravel(np.asarray(a, float))) + "]"


def rst_rows(controller: Any) -> list[tuple[str, str]]:
    """``R``, ``S``, ``T`` rows of an RST controller (none for None)."""
    if controller is None:
        return [("controller", "—")]
    return [(k, poly_text(getattr(controller, k))) for k in ("R", "S", "T")]
