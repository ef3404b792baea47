"""The app's one fault path: what the user reads about an exception, and what the server log keeps.

A session action rolls back on any exception and re-raises it unchanged (:mod:`boards.session`).
Here the two kinds part:

* a :class:`engines.data.DataError` is a refusal of bad input: its message, in the words of the
  app's fields (:func:`app.words.user_words`), is the user's message; nothing is logged;
* anything else is a bug: the user reads ``internal error (id 3f9c02ab) — the session is
  unchanged`` and the server log (logger ``identboard``, level ERROR) gets the full traceback
  under the same id, so that a report from the user finds its traceback.

Every place in ``app/`` that catches an exception from a session or engine call goes through
:func:`report_fault` (the client's :meth:`app.client.ClientUI.fault` adds the notification).
A failure of a purely cosmetic viser call (lights, a panel width, a progress bar) is not a fault
of the session: :func:`cosmetic` logs it at DEBUG and the app goes on.
"""
from __future__ import annotations

import logging
import secrets

from engines.data import DataError

from .words import user_words

__all__ = ["LOGGER", "log", "report_fault", "is_refusal", "cosmetic", "new_fault_id", "configure_server_log"]

#: name of the logger of the app's server log
LOGGER = "identboard"
log = logging.getLogger(LOGGER)


def new_fault_id() -> str:
    """A short random id (8 hex digits) that ties a user's message to its traceback in the log."""
    return secrets.token_hex(4)


def is_refusal(exc: BaseException) -> bool:
    """True for a refusal of bad input (a ``DataError``): shown as it is, not logged."""
    return isinstance(exc, DataError)


def report_fault(exc: BaseException, fields: dict[str, str] | None = None, unchanged: bool | None = True,
                 where: str = "") -> str:
    """The user's text for ``exc``; an internal error is logged with its traceback.

    Parameters
    ----------
    exc : BaseException
        The exception caught (with its ``__traceback__``).
    fields : dict, optional
        Argument name -> field label of the panel, for a refusal (:func:`app.words.user_words`).
    unchanged : bool or None
        Whether the session is as it was before the failed call (true for a failed session action,
        which rolls back); an internal error says so, or says that a change may have been made
        (None: it says neither, e.g. when there is no session yet).
    where : str
        What was being done (a notification title, a panel), written to the log line.

    Returns
    -------
    str
        The refusal's message, or ``"internal error (id …) — the session is unchanged"``.
    """
    if is_refusal(exc):
        return user_words(exc, fields)
    fid = new_fault_id()
    log.error("internal error (id %s)%s: %s: %s", fid, f" in {where}" if where else "", type(exc).__name__, exc,
              exc_info=(type(exc), exc, exc.__traceback__))
    if unchanged is None:
        return f"internal error (id {fid})"
    tail = "the session is unchanged" if unchanged else "the session may have changed before it (Undo takes a change back)"
    return f"internal error (id {fid}) — {tail}"


def cosmetic(what: str) -> None:
    """Log (DEBUG, with the traceback) the failure of a cosmetic viser call; call it in an ``except``."""
    log.debug("cosmetic viser call failed: %s", what, exc_info=True)


def configure_server_log(level: int = logging.INFO) -> None:
    """Send the ``identboard`` logger to stderr (the server log) with time and level, once.

    Called by :func:`app.server.serve`; a program that configured logging itself keeps its own.
    """
    if log.handlers or logging.getLogger().handlers:
        return
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(level)
