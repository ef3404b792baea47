"""identboard in JupyterLab / JupyterHub: the ``jupyter-server-proxy`` server process.

pyproject.toml names :func:`setup_identboard` as the ``identboard`` entry point of the
``jupyter_serverproxy_servers`` group, so with ``pip install identboard jupyter-server-proxy`` in
the environment of a Jupyter server (a JupyterHub single-user server included), JupyterLab's
launcher shows an "identboard" tile. Opening it starts ``identboard`` on a free loopback port and
proxies it under the user's prefix: ``/identboard/`` on a plain Jupyter server,
``/user/NAME/identboard/`` on a hub. The Jupyter server does the authentication (its token or the
hub's login); identboard listens on 127.0.0.1 only.

The path prefix: viser's browser client connects its websocket to the page's own URL with the
query and ONE trailing slash removed (:func:`app.viser_compat.client_websocket_url`). For a page
at ``…/identboard/`` that is ``…/identboard``, which jupyter-server-proxy answers with a redirect
to ``…/identboard/`` (its ``AddSlashHandler``), and a websocket does not follow redirects. The
page is therefore opened as ``…/identboard/index.html`` (viser serves its client there too), whose
websocket URL ``…/identboard/index.html`` is proxied to identboard like any other path (viser
accepts a websocket on every path). The launcher opens that page, and :func:`redirect_root` (the
process's ``rewrite_response``) sends a browser that opens ``…/identboard/`` there. Everything else is already relative to the page: the client is
one self-contained HTML page (no asset URLs), uploads and downloads travel over the websocket
(downloads become blob URLs in the page), and a tab's session lives in the browser's
localStorage / sessionStorage of the Jupyter server's origin (:mod:`app.tokens`).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from .viser_compat import CLIENT_PAGE

#: the path under the Jupyter server's base URL (also the server process's name)
NAME = "identboard"
#: the page the launcher opens, relative to the process's prefix (see the module docstring)
PAGE = CLIENT_PAGE
#: seconds jupyter-server-proxy waits for the port to answer: identboard imports numpy, scipy,
#: python-control and viser first (about 3 s on an idle machine, much more on a loaded hub node)
START_TIMEOUT = 120.0
ICON = Path(__file__).resolve().parent.parent / "assets" / "identboard.svg"


def command(port: str = "{port}") -> list[str]:
    """The command jupyter-server-proxy runs (it substitutes ``{port}``).

    The Python of the Jupyter server itself (where identboard is installed next to
    jupyter-server-proxy); ``-P`` keeps the working directory (the user's notebook folder, which
    may hold a folder named ``app``) off ``sys.path``.
    """
    return [sys.executable, "-P", "-m", "app", "--host", "127.0.0.1", "--port", port]


def redirect_root(response: Any, path: str, request: Any) -> None:
    """jupyter-server-proxy ``rewrite_response``: send ``…/identboard/`` (``path`` ``/`` as seen
    behind the prefix) to ``…/identboard/index.html``, keeping the query (a Jupyter token);
    ``response``, ``path`` and ``request`` (the browser's tornado request) are passed by name.

    A relative ``Location`` resolves against the prefix the browser used, so the hub's
    ``/user/NAME/`` never needs to be known here.
    """
    if path not in ("", "/") or response.code != 200:
        return
    query = getattr(request, "query", "")
    for key in list(response.headers.keys()):  # viser's Content-Type / Content-Encoding of the page
        del response.headers[key]
    response.code = 302
    response.reason = "Found"
    response.headers["Location"] = PAGE + ("?" + query if query else "")
    response.body = b""


def setup_identboard() -> dict[str, Any]:
    """The ``jupyter-server-proxy`` server process of identboard (the entry point's function).

    Returns
    -------
    dict
        ``command`` (with ``{port}``), ``timeout``, ``absolute_url`` False (identboard serves its
        page at ``/``: the proxy strips the prefix), ``launcher_entry`` (title, SVG icon, the page
        to open), ``new_browser_tab`` and ``rewrite_response`` (:func:`redirect_root`).
    """
    entry: dict[str, Any] = {"enabled": True, "title": "identboard", "path_info": f"{NAME}/{PAGE}"}
    if os.path.isfile(ICON):
        entry["icon_path"] = str(ICON)
    return {
        "command": command(),
        "timeout": START_TIMEOUT,
        "absolute_url": False,
        "launcher_entry": entry,
        "new_browser_tab": True,
        "rewrite_response": redirect_root,
    }
