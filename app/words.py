"""The user's words in error messages: an engine or board error names an argument (``Ts``,
``na``, ``n``, ``pass Ts=…``); the notification names the widget the user sets instead.

:func:`user_words` is applied to every DataError the app shows (``ClientUI.run``); a tool panel
may pass the labels of its own fields."""
from __future__ import annotations

import re
from typing import Mapping

#: phrases of the import functions and the place in the side panel that sets the value instead
PHRASES = (
    (re.compile(r"gives no sampling period: pass Ts=…, or add a time column t"),
     "gives no sampling time: set the sampling time Ts of the imported data in the side panel "
     "(File → 'Ts of imported data') and choose the file again, or add a time column t"),
    (re.compile(r"\bpass Ts=…"), "set the sampling time Ts of the imported data in the side panel (File)"),
    (re.compile(r"\bpass (data_id|controller_id|freq_id)\b"), "choose it at the top of the tool panel"),
)

#: argument names -> the side panel's or the panels' field names (where they differ)
FIELDS = {
    "Ts": "the sampling time Ts",
    "data_id": "the data field",
    "controller_id": "the controller field",
    "freq_id": "the frequency data field",
    "model_id": "the model field",
    "n": "number of functions n",
    "iterations": "max. iterations",
    "tol": "tolerance",
    "omega_min": "ω_min",
    "zeta_min": "ζ_min",
    "deg_q": "deg Q",
}


def user_words(text: object, fields: Mapping[str, str] | None = None) -> str:
    """``text`` with argument names replaced by the names of the fields that set them.

    Only an argument name at the start of the message or of a clause (``"Ts must be …"``,
    ``"…; n must be …"``) is replaced, so words inside a sentence stay as they are.

    Examples
    --------
    >>> user_words("Ts must be greater than 0.0, got -1.0")
    "'the sampling time Ts' must be greater than 0.0, got -1.0"
    >>> user_words("na must be an integer from 0 to 10, got -1", {"na": "poles na"})
    "'poles na' must be an integer from 0 to 10, got -1"
    """
    text = str(text)
    for pat, repl in PHRASES:
        text = pat.sub(repl, text)
    names = dict(FIELDS, **(fields or {}))
    if not names:
        return text
    alt = "|".join(sorted(map(re.escape, names), key=len, reverse=True))
    pat = re.compile(rf"(^|[:;]\s+)({alt})(?= must\b| is\b| has\b)")
    return pat.sub(lambda m: f"{m.group(1)}'{names[m.group(2)]}'", text)
