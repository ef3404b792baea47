"""FREQID's weighting-function editor as session actions ([FQ] §2.3; ALGORITHMS §3.7).

:meth:`weight_operation` is one operation of the editor (the inverse of a measured response, or
smooth / integrate / differentiate / shape over an interval, by ``engines.freqid.weights``): a
transaction, one log line naming its arguments, a journal entry (so a script replays the edits; a
later operation takes the earlier result as its source). The edited weight goes on the frequency
board with :meth:`~boards.session.Session.add` (the editor's "put weight on the frequency board").
"""
from __future__ import annotations

import numpy as np

from engines.data import DataError, FreqData

from .board import SessionHost
from .journal import action

__all__ = ["FreqidTools", "WEIGHT_OPERATIONS"]

#: the editor's operations: those on an interval [lo, hi] take it, "shape" also drag and level_db
WEIGHT_OPERATIONS = ("inverse", "smooth", "integrate", "differentiate", "shape")


class FreqidTools(SessionHost):
    """The weight editor's operations (mixed into :class:`~boards.session.Session`)."""

    @action
    def weight_operation(self, op: str, source: str | FreqData, lo: float | None = None, hi: float | None = None,
                         drag: float | None = None, level_db: float | None = None) -> FreqData:
        """One operation of the weight editor; returns the new weight (``FreqData``).

        Parameters
        ----------
        op : {"inverse", "smooth", "integrate", "differentiate", "shape"}
        source : str or FreqData
            A frequency item's id (for "inverse": the measured response; otherwise a weight), or
            the weight an earlier operation returned.
        lo, hi : float
            The interval in rad/s (all operations but "inverse").
        drag, level_db : float
            For "shape": the dragged frequency and its level in dB.
        """
        from engines.freqid import weights as fw
        if op not in WEIGHT_OPERATIONS:
            raise DataError(f"the weight operation must be one of {', '.join(map(repr, WEIGHT_OPERATIONS))}, "
                            f"got {op!r}")
        if isinstance(source, FreqData):
            w, what = source, "the edited weight"
        else:
            it = self._find_kind(source, "frequency", "the weight source")
            w, what = it.data, f"'{it.name}'"
        with self.transaction(f"weight {op}"):
            out: FreqData | np.ndarray  # the engines return the kind of weight they were given
            if op == "inverse":
                out = fw.inverse_weight(w)
            else:
                if lo is None or hi is None:
                    raise DataError(f"the weight operation {op!r} needs the interval lo, hi (rad/s)")
                if op == "shape":
                    if drag is None or level_db is None:
                        raise DataError("the weight operation 'shape' needs drag (rad/s) and level_db")
                    out = fw.shape(w, lo, hi, drag, level_db)
                else:
                    out = getattr(fw, op)(w, lo, hi)
            if not isinstance(out, FreqData):  # the engine returns the weight's values on the data's grid
                out = FreqData(w.omega, np.asarray(out).reshape(np.shape(w.H)), Ts=w.Ts, name=w.name or "weight")
            args = "" if op == "inverse" else f" interval [{lo:g}, {hi:g}] rad/s" + (
                f" drag {drag:g} level {level_db:g} dB" if op == "shape" else "")
            self._log(f"weight_operation {op} of {what}{args}")
            self._pending = True
        return out
