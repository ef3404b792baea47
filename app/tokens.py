"""Session tokens: which autosave directory belongs to which browser tab.

Each tab gets a random token (``secrets.token_urlsafe``) kept in the browser's local storage
(viser's ``client.local_storage``). Local storage is shared by the tabs of one browser, so it
holds a short list of tokens; a connecting tab takes the first one no connected tab is using,
or a new one. A reload therefore gets its own session back, a second tab gets a session of its
own, and a server restart restores every tab from its autosave directory.

The directory name is a hash of the token, so the token itself is never written to disk or to
a log; without the token no one can open the session.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import threading

STORAGE_KEY = "identboard.tokens"
MAX_TOKENS = 8
_TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{20,100}$")


def new_token():
    return secrets.token_urlsafe(24)


def parse_tokens(stored):
    """The valid tokens of the stored JSON list (anything malformed is ignored)."""
    if not stored:
        return []
    try:
        lst = json.loads(stored)
    except (ValueError, TypeError):
        return []
    if not isinstance(lst, list):
        return []
    return [t for t in lst if isinstance(t, str) and _TOKEN_RE.match(t)][:MAX_TOKENS]


class TokenRegistry:
    """Tokens in use by connected clients, and the token -> directory map."""

    def __init__(self, sessions_dir):
        self.sessions_dir = os.path.abspath(os.path.expanduser(sessions_dir))
        self._in_use = set()
        self._lock = threading.Lock()

    def claim(self, stored_tokens):
        """Pick a token for a connecting tab; returns (token, tokens_to_store)."""
        with self._lock:
            for t in stored_tokens:
                if t not in self._in_use:
                    self._in_use.add(t)
                    rest = [x for x in stored_tokens if x != t]
                    return t, [t] + rest
            t = new_token()
            self._in_use.add(t)
            return t, ([t] + list(stored_tokens))[:MAX_TOKENS]

    def release(self, token):
        with self._lock:
            self._in_use.discard(token)

    def in_use(self, token):
        with self._lock:
            return token in self._in_use

    def directory(self, token):
        digest = hashlib.sha256(token.encode()).hexdigest()[:32]
        return os.path.join(self.sessions_dir, digest)
