"""Session tokens: which autosave directory belongs to which browser tab.

A session is named by a random token (``secrets.token_urlsafe``); its autosave directory is a
hash of the token, so the token itself is never written to disk or to a log.

Per tab, not per browser. viser 1.1.1 gives the server the browser's ``localStorage`` only, which
all tabs of a browser share (a list of tokens there let a reload take another tab's token). A
tab's own store, ``sessionStorage``, survives a reload of that tab only. viser's ``add_html``
does not run ``<script>``, but it does run an HTML event attribute: an ``<img src="data:,">``
whose ``onerror`` handler runs this module's small scripts (verified in Chromium,
tests/test_browser_sessions.py). Two of them, both keyed by a one-time nonce so tabs never race:

* :func:`hello_html` — the tab writes ``identboard.hello.<nonce>`` into localStorage: its token
  from sessionStorage (empty in a fresh tab) and the tokens of this browser's sessions (one
  localStorage key ``identboard.session.<token>`` each, so tabs adding sessions at the same time
  cannot lose one another's). The server reads it with ``client.local_storage.get_item``.
* :func:`tab_html` — the tab stores the token the server chose in its sessionStorage and
  acknowledges with ``identboard.ack.<nonce>``.

So a reload (or viser's reconnect after a server restart) brings back the tab's own session
whatever other tabs opened and closed meanwhile; a fresh tab gets a new token and the demo; a
duplicated tab (whose sessionStorage is a copy) gets a new token when its original is connected.
A tab in the background renders nothing (Chromium throttles it), so it answers once it is
shown: the server waits for the hello as long as the client is connected (on a thread of its
own), so that after a server restart every tab gets its own session back when the user returns
to it. A browser that blocks local storage gets a new session on every load. A simulated browser
(bench/load.py) runs the snippets with :func:`emulate`.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import threading
from typing import MutableMapping, TypeGuard

#: localStorage key of the list of tokens written by earlier versions (read once, migrated)
STORAGE_KEY = "identboard.tokens"
#: one localStorage key per session of this browser: prefix + token
SESSION_PREFIX = "identboard.session."
HELLO_PREFIX = "identboard.hello."
ACK_PREFIX = "identboard.ack."
#: the tab's token in its sessionStorage
TAB_KEY = "identboard.tab"
#: viser's prefix of the localStorage keys its server-side API reads and writes (viser 1.1.1)
VISER_PREFIX = "viser-user:"
MAX_TOKENS = 64
#: after this many seconds without a hello the server log says so (and goes on waiting)
HELLO_TIMEOUT = 20.0
_TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{20,100}$")


def new_token() -> str:
    return secrets.token_urlsafe(24)


def valid_token(t: object) -> TypeGuard[str]:
    return isinstance(t, str) and bool(_TOKEN_RE.match(t))


def parse_tokens(stored: str | bytes | None) -> list[str]:
    """The valid tokens of a stored JSON list (anything malformed is ignored)."""
    if not stored:
        return []
    try:
        lst = json.loads(stored)
    except (ValueError, TypeError):
        return []
    if not isinstance(lst, list):
        return []
    return [t for t in lst if valid_token(t)][:MAX_TOKENS]


# -- the tab's scripts -----------------------------------------------------------------------------
def _img(js: str) -> str:
    # the handler is an attribute in double quotes: the scripts use single quotes only; tokens
    # and nonces are [A-Za-z0-9_-] (checked), so they cannot break out of the quotes
    return f'<img src="data:," alt="" style="display:none" onerror="try{{{js}}}catch(e){{}}this.remove()">'


def hello_html(nonce: str) -> str:
    """The snippet with which a tab tells the server its token and this browser's sessions."""
    assert valid_token(nonce)
    p = VISER_PREFIX
    js = (f"var P='{p}{SESSION_PREFIX}',s=[];"
          "for(var i=0;i<localStorage.length;i++){var k=localStorage.key(i);"
          "if(k&&k.indexOf(P)==0)s.push(k.slice(P.length))}"
          f"localStorage.setItem('{p}{HELLO_PREFIX}{nonce}',JSON.stringify({{tab:sessionStorage.getItem('{TAB_KEY}')||'',"
          f"sessions:s,legacy:localStorage.getItem('{p}{STORAGE_KEY}')}}));")
    return _img(js)


def tab_html(token: str, nonce: str) -> str:
    """The snippet that stores ``token`` as the tab's own (sessionStorage) and acknowledges it."""
    assert valid_token(token) and valid_token(nonce)
    return _img(f"sessionStorage.setItem('{TAB_KEY}','{token}');"
                f"localStorage.setItem('{VISER_PREFIX}{ACK_PREFIX}{nonce}','1');")


def emulate(html: str, local: MutableMapping[str, str], session: MutableMapping[str, str]) -> None:
    """What a browser does with the snippets above, for a simulated browser (bench/load.py):
    ``local`` and ``session`` are dicts standing for localStorage (keys without viser's prefix)
    and sessionStorage."""
    m = re.search(re.escape(HELLO_PREFIX) + r"([A-Za-z0-9_-]+)'", html)
    if m:
        sessions = [k[len(SESSION_PREFIX):] for k in local if k.startswith(SESSION_PREFIX)]
        local[HELLO_PREFIX + m.group(1)] = json.dumps({"tab": session.get(TAB_KEY, ""), "sessions": sessions,
                                                       "legacy": local.get(STORAGE_KEY)})
    m = re.search(r"sessionStorage\.setItem\('" + re.escape(TAB_KEY) + r"','([A-Za-z0-9_-]+)'\);.*"
                  + re.escape(ACK_PREFIX) + r"([A-Za-z0-9_-]+)'", html)
    if m:
        session[TAB_KEY] = m.group(1)
        local[ACK_PREFIX + m.group(2)] = "1"


def parse_hello(text: str | bytes) -> tuple[str | None, list[str]]:
    """(the tab's token or None, this browser's session tokens) from a hello message."""
    try:
        doc = json.loads(text)
    except (ValueError, TypeError):
        return None, []
    if not isinstance(doc, dict):
        return None, []
    tab = doc.get("tab")
    sessions = [t for t in doc.get("sessions") or [] if valid_token(t)]
    for t in parse_tokens(doc.get("legacy")):  # a browser of an earlier version: its list migrates
        if t not in sessions:
            sessions.append(t)
    return (tab if valid_token(tab) else None), sessions[:MAX_TOKENS]


class TokenRegistry:
    """Tokens in use by connected clients, and the token -> directory map."""

    def __init__(self, sessions_dir: str) -> None:
        self.sessions_dir = os.path.abspath(os.path.expanduser(sessions_dir))
        self._in_use: set[str] = set()
        self._lock = threading.Lock()

    def claim(self, tab_token: str | None = None) -> tuple[str, bool]:
        """The token of a connecting tab: its own (from its sessionStorage) unless another connected
        tab holds it (a duplicated tab), else a new one. Returns (token, is_own)."""
        with self._lock:
            if valid_token(tab_token) and tab_token not in self._in_use:
                self._in_use.add(tab_token)
                return tab_token, True
            t = new_token()
            self._in_use.add(t)
            return t, False

    def acquire(self, token: str) -> bool:
        """Take ``token`` for a tab that opens that session; False if another tab holds it."""
        with self._lock:
            if token in self._in_use:
                return False
            self._in_use.add(token)
            return True

    def release(self, token: str) -> None:
        with self._lock:
            self._in_use.discard(token)

    def in_use(self, token: str) -> bool:
        with self._lock:
            return token in self._in_use

    def directory(self, token: str) -> str:
        digest = hashlib.sha256(token.encode()).hexdigest()[:32]
        return os.path.join(self.sessions_dir, digest)
