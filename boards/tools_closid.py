"""CLOSID's step 1 through the session ([CL] §2.0: construct signals, identify, compute the plant).

Steps 2 and 3 are one action, :meth:`~boards.session.Session.identify_closid` (journaled: a
script replays it). Step 1, :meth:`closid_signals`, only computes: the signals a method builds
from the data before it identifies its object, for the user to look at. It takes its inputs the
way :meth:`identify_closid` does (item ids, the slots as defaults, ``controller_id=False`` for
"no controller"), changes nothing in the session and therefore writes no journal line, no log
line and no undo step (an analysis, not an action): the script replays the identification, which
builds these signals again.
"""
from __future__ import annotations

from typing import Any, Literal

import numpy as np

from engines.data import DataError

from .board import SessionHost

__all__ = ["ClosidTools", "SIGNAL_NAMES"]

#: SISO data: the names of the constructed signals drawn in step 1, per method
SIGNAL_NAMES = {"two_stage": ("r (x = Ŝ r after stage 1)", "y"), "indirect": ("r", "y"),
                "tailor_made": ("r", "y"), "coprime": ("r", "y"), "dual_youla": ("r", "y"),
                "spectral": ("r", "y")}


class ClosidTools(SessionHost):
    """CLOSID step 1 (mixed into :class:`~boards.session.Session`)."""

    def closid_signals(self, method: str, data_id: str | None = None,
                       controller_id: str | Literal[False] | None = None, **options: Any) -> dict[str, Any]:
        """The signals of CLOSID's step 1 for ``method``: the object's input ``x`` and output ``z``.

        SISO data: ``x`` is the combined excitation ``r = r1 + C r2`` (prefiltered where the
        controller is unstable, ``engines.closid.combined_excitation``) and ``z`` the output ``y``.
        Multivariable data: the signals the method builds, ``engines.closid.construct_signals``
        (``options``: ``object=`` for the indirect method, ``auxiliary=`` for coprime and
        dual-Youla).

        Parameters
        ----------
        method : {"two_stage", "indirect", "tailor_made", "coprime", "dual_youla", "spectral"}
        data_id, controller_id : str, optional
            Default: the working data and the current controller slots; ``controller_id=False``
            means no controller (then the data must hold only r1 or only r2).

        Returns
        -------
        dict
            ``x``, ``z`` (arrays of N samples, one column per channel for multivariable data),
            ``x_name``, ``z_name``, ``Ts``, ``mimo`` (bool) and, for multivariable data,
            ``object`` (the identified object's name).

        Examples
        --------
        >>> from boards import Session
        >>> s = Session.demo()
        >>> sig = s.closid_signals("indirect")
        >>> sig["x_name"], sig["x"].shape == sig["z"].shape, len(s.journal)
        ('r', True, 0)
        """
        from engines.closid import combined_excitation, construct_signals

        from .session import CLOSID_METHODS

        if method not in CLOSID_METHODS:
            raise DataError(f"method must be one of {', '.join(map(repr, CLOSID_METHODS))}, got {method!r}")
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id, required=False)
        C = None if c is None else c.lti
        data = d.data
        allowed = set() if data.is_siso else {"object", "auxiliary"}
        if set(options) - allowed:
            raise DataError(f"closid_signals takes the options {sorted(allowed) or 'none'} for "
                            f"{'SISO' if data.is_siso else 'multivariable'} data, got {sorted(options)}")
        if data.is_siso:
            r, _L = combined_excitation(data, C)
            x_name, z_name = SIGNAL_NAMES[method]
            return {"x": r, "z": np.ravel(data.y), "x_name": x_name, "z_name": z_name, "Ts": data.Ts,
                    "mimo": False}
        sig = construct_signals(data, C, method, **options)
        return {**sig, "Ts": data.Ts, "mimo": True}
