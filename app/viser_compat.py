"""Every use of viser's and plotly's internals, in one place.

The app talks to viser (pinned exactly, ``viser==1.1.1`` in pyproject.toml) and plotly through
their public API everywhere else. What the public API cannot do is here, as small functions, each
saying which private attribute, module or undocumented behaviour it relies on and why the app
needs it. ``tests/test_viser_compat.py`` pins each of those behaviours against the installed
versions (it fails when an upgrade changes one) and fails on a private viser/plotly name used
anywhere else in ``app/``. Upgrading viser or plotly is: change the pin, run that test file, fix
this module.
"""
from __future__ import annotations

import json

from typing import Any, Callable, Optional

# plotly's internals are used by the figures and listed there (figures/plotly_compat.py); named
# here too so that this module and that one are the whole list an upgrade must check
from figures.plotly_compat import figure_json as figure_json
from figures.plotly_compat import layout_keys as layout_keys
from figures.plotly_compat import set_template as set_template

#: the viser version the functions below were written against (the pin of pyproject.toml)
VISER_VERSION = "1.1.1"

#: rad: the nudge of the camera's fov that makes viser send it (see :func:`request_camera_report`);
#: larger than ``np.allclose``'s tolerance at a 30° fov (5.2e-6 rad), invisible on screen
CAMERA_NUDGE = 2e-5


# -- scene images: one encoding per icon content, shared by the tabs ----------------------------------
#: encoded icons kept (an icon is ≈ 5 kB as JPEG): the items of a few hundred sessions
IMAGE_CACHE_SIZE = 1024


class _SharedEncodings:
    """A bounded cache (least recently used out) of ``viser._scene_api._encode_image_binary``'s
    results, keyed by the image's content: every tab shows the demo session's icons, and each tab's
    desk encoded each of them again (about 50 JPEG encodings per connect, measured ≈ 1 ms each)."""

    def __init__(self, encode: Callable[..., Any], size: int = IMAGE_CACHE_SIZE) -> None:
        import collections
        import threading

        self.encode = encode
        self.size = size
        self.hits = 0
        self._done: collections.OrderedDict[tuple[Any, ...], Any] = collections.OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, image: Any, format: Any, jpeg_quality: Any = None) -> Any:
        import hashlib

        import numpy as np

        if not (isinstance(image, np.ndarray) and image.dtype == np.uint8):
            return self.encode(image, format, jpeg_quality)
        key = (hashlib.blake2b(np.ascontiguousarray(image).data, digest_size=16).digest(), image.shape,
               format, jpeg_quality)
        with self._lock:
            found = self._done.get(key)
            if found is not None:
                self._done.move_to_end(key)
                self.hits += 1
                return found
        found = self.encode(image, format, jpeg_quality)   # (format, bytes): immutable, shared as they are
        with self._lock:
            self._done[key] = found
            while len(self._done) > self.size:
                self._done.popitem(last=False)
        return found


def share_image_encodings() -> _SharedEncodings:
    """Make viser encode each scene image content once per process (:class:`_SharedEncodings`);
    idempotent. Returns the cache (tests count its hits).

    Relies on (viser 1.1.1): ``SceneApi.add_image`` encodes its array with the module-level
    function ``viser._scene_api._encode_image_binary(image, format, jpeg_quality)``, which returns
    ``(format, bytes)`` and depends on nothing but its arguments.
    """
    from viser import _scene_api

    current = _scene_api._encode_image_binary
    if isinstance(current, _SharedEncodings):
        return current
    shared = _SharedEncodings(current)
    _scene_api._encode_image_binary = shared
    return shared


# -- handles' property hints: computed once per props class --------------------------------------
def share_prop_hints() -> dict[type, dict[str, Any]]:
    """Make viser compute each props class's type hints once per process, not once per handle;
    idempotent. Returns the cache (one entry per props class: bounded by viser's ~60 classes).

    Every scene node and GUI element viser makes evaluates ``typing.get_type_hints`` of its props
    class on its first property write (forward references resolved anew each time): 27 % of the
    web process's CPU for a tab's connect (py-spy, ``bench.load --profile``; ~30 widgets and ~150
    scene nodes per desk). The hints of a class never change, and viser only reads them.

    Relies on (viser 1.1.1): ``AssignablePropsBase._prop_hints`` is a ``functools.cached_property``
    returning ``get_type_hints(type(self._impl.props))``.
    """
    import functools
    import threading
    from typing import get_type_hints

    from viser import _assignable_props_api as api

    current = api.AssignablePropsBase.__dict__.get("_prop_hints")
    if isinstance(current, property) and hasattr(current.fget, "shared"):
        return current.fget.shared  # type: ignore[union-attr]
    if not isinstance(current, functools.cached_property):
        raise RuntimeError(f"viser {VISER_VERSION}'s AssignablePropsBase._prop_hints is not a cached_property "
                           f"(found {type(current).__name__}): app/viser_compat.share_prop_hints needs review")
    shared: dict[type, dict[str, Any]] = {}
    lock = threading.Lock()

    def prop_hints(self: Any) -> dict[str, Any]:
        cls = type(self._impl.props)
        hints = shared.get(cls)
        if hints is None:
            hints = get_type_hints(cls)
            with lock:
                hints = shared.setdefault(cls, hints)
        return hints

    prop_hints.shared = shared  # type: ignore[attr-defined]
    api.AssignablePropsBase._prop_hints = property(prop_hints)  # type: ignore[assignment, method-assign]
    return shared


# -- plotly figures ------------------------------------------------------------------------------
def set_plotly_figure(handle: Any, figure: Any) -> None:
    """``handle.figure = figure`` with the figure's JSON from ``figures.plotly_compat.figure_json``
    (the same string as the setter's ``figure.to_json()``, without its deep copy).

    Relies on (viser 1.1.1): the ``GuiPlotlyHandle.figure`` setter stores the figure in ``_figure``,
    merges ``_config`` (when not None) into the JSON's "config", and assigns the string to the
    ``_plotly_json_str`` prop, which sends it.
    """
    from viser import GuiPlotlyHandle

    if not isinstance(handle, GuiPlotlyHandle):   # the tests' stand-in GUI: the public setter
        handle.figure = figure
        return
    json_str = figure_json(figure)
    if handle._config is not None:
        plot = json.loads(json_str)
        plot["config"] = {**plot.get("config", {}), **handle._config}
        json_str = json.dumps(plot)
    handle._figure = figure
    handle._plotly_json_str = json_str


# -- GUI handles ---------------------------------------------------------------------------------
def handle_uuid(handle: Any) -> Optional[str]:
    """The uuid viser gives a GUI handle, the one its messages carry (e.g. an upload's
    ``source_component_uuid``); None for an object that is not a viser handle (tests' mocks).

    Relies on: viser 1.1.1 keeps it as ``handle._impl.uuid`` (no public accessor).
    """
    return getattr(getattr(handle, "_impl", None), "uuid", None)


# -- uploads -------------------------------------------------------------------------------------
def guard_uploads(client: Any, limit_of: Callable[[Optional[str]], int],
                  on_refused: Callable[[str, int, int], None]) -> bool:
    """Refuse an oversized upload while it arrives, not once it is all in memory.

    viser buffers every part of an upload before the button's ``on_upload`` fires (no public hook
    sees the declared size or the bytes so far). Two handlers are registered on this client's
    connection, after viser's own: a transfer whose declared size, or whose bytes received so
    far, exceed ``limit_of(button uuid)`` is dropped from viser's buffer (viser then ignores its
    later parts and never calls ``on_upload``) and ``on_refused(filename, size, limit)`` is
    called once per transfer.

    The browser's "Uploading X" notification is closed here too, once the transfer is in or
    refused: viser's page finishes it from the upload button's own component when the last part's
    acknowledgement arrives, but the import button is made anew after every upload
    (``app.sidebar``), so that component is gone before it can, and a refused transfer gets no
    acknowledgement at all; either way the spinner stayed forever (issue 30 item 1). What the
    upload led to is said by the import's own notification or icon.

    Relies on (viser 1.1.1): ``client._websock_connection.register_handler`` runs handlers in the
    order registered (after viser's own, which acknowledges a part and, at the last one, pops the
    transfer's state); the messages ``viser._messages.FileTransferStartUpload`` (``size_bytes``,
    ``transfer_uuid``, ``filename``, ``source_component_uuid``, ``part_count``) and
    ``FileTransferPart``; ``client.gui._current_file_upload_states``, a dict transfer uuid -> state
    with ``"transferred_bytes"`` and ``"filename"``, from which a popped transfer is ignored; the
    page's notification id ``"upload-" + transfer_uuid`` (``client/src/components/UploadButton.tsx``)
    and ``RemoveNotificationMessage(uuid)``, which hides a notification by id.

    Returns
    -------
    bool
        False (nothing registered) for an object that is not a viser client (tests' mocks).
    """
    try:
        from viser import _messages as vm

        conn = client._websock_connection
        states = client.gui._current_file_upload_states
        if not isinstance(states, dict):
            return False
    except Exception:  # not a real viser client
        return False
    refused: set[str] = set()
    arriving: set[str] = set()   # transfers whose "Uploading" notification is still up

    def finish_notification(transfer_uuid: str) -> None:
        if transfer_uuid in arriving:
            arriving.discard(transfer_uuid)
            conn.queue_message(vm.RemoveNotificationMessage(uuid="upload-" + transfer_uuid))

    def refuse(transfer_uuid: str, filename: str, size: int, limit: int) -> None:
        states.pop(transfer_uuid, None)
        finish_notification(transfer_uuid)
        if transfer_uuid in refused:
            return
        refused.add(transfer_uuid)
        on_refused(filename, size, limit)

    def on_start(_client_id: int, m: vm.FileTransferStartUpload) -> None:
        arriving.add(m.transfer_uuid)
        limit = limit_of(m.source_component_uuid)
        if m.size_bytes > limit or m.size_bytes < 0:
            refuse(m.transfer_uuid, m.filename, m.size_bytes, limit)
        elif m.transfer_uuid not in states:   # an empty file: viser finished it already
            finish_notification(m.transfer_uuid)

    def on_part(_client_id: int, m: vm.FileTransferPart) -> None:
        st = states.get(m.transfer_uuid)
        if st is None:   # the last part came in (viser popped the state), or a refused transfer
            finish_notification(m.transfer_uuid)
            return
        limit = limit_of(m.source_component_uuid)
        if st["transferred_bytes"] > limit:  # a client that sends more than it declared
            refuse(m.transfer_uuid, st["filename"], st["transferred_bytes"], limit)

    conn.register_handler(vm.FileTransferStartUpload, on_start)
    conn.register_handler(vm.FileTransferPart, on_part)
    return True


# -- camera --------------------------------------------------------------------------------------
def request_camera_report(camera: Any, fov: float, nudged: bool) -> None:
    """Ask the browser for a camera report (with its current canvas size) now.

    viser has no request for the canvas size; its client sends one on its own when the canvas's
    CSS box changes (a ResizeObserver) and when the camera moves. The desk asks once more after a
    layout change and after each refit (``app.desk``) so that a report taken while the canvas was
    still changing is followed by one of its final size.

    Relies on (viser 1.1.1): the browser client answers a non-initial ``SetCameraFovMessage`` by
    sending its camera (``client/src/MessageHandler.tsx``: ``case "SetCameraFovMessage"`` calls
    ``sendCamera``), whose ``image_width``/``image_height`` give ``camera.aspect``; the server's
    ``CameraHandle.fov`` setter sends nothing for a value ``np.allclose`` to the current one, so
    the fov alternates between ``fov`` and ``fov + CAMERA_NUDGE`` (``nudged``).
    """
    camera.fov = float(fov) + (CAMERA_NUDGE if nudged else 0.0)


# -- under a path prefix (a reverse proxy: jupyter-server-proxy, app.jupyter) ---------------------
#: the client page viser serves besides ``/``: the page to open under a path prefix
CLIENT_PAGE = "index.html"


def client_websocket_url(page_url: str) -> str:
    """The websocket URL viser's browser client opens for a page at ``page_url``.

    Behind a prefix ``…/P/`` the page ``…/P/`` connects to ``…/P``, outside the prefix (a reverse
    proxy such as jupyter-server-proxy answers it with a redirect to ``…/P/``, which a websocket
    does not follow); the page ``…/P/index.html`` (:data:`CLIENT_PAGE`) connects to
    ``…/P/index.html``, inside it. So :mod:`app.jupyter` opens that page.

    Relies on (viser 1.1.1): the client's ``getDefaultServerFromUrl`` (``client/src/App.tsx``)
    takes the page's URL, ``http://`` → ``ws://`` (``https://`` → ``wss://``), drops the query,
    then drops ONE trailing slash; the server (``infra/_infra.py``) accepts a websocket upgrade on
    every path and serves its page at ``/index.html`` as at ``/``. tests/test_jupyter_proxy.py pins
    all three.
    """
    url = page_url.replace("http://", "ws://", 1).replace("https://", "wss://", 1)  # JS replace: the first only
    url = url.split("?")[0]
    return url[:-1] if url.endswith("/") else url



# -- a docked panel as wide as the window ----------------------------------------------------------
#: px of canvas viser's client keeps beside the docked regions however wide they are set: when
#: their widths add up to more than the window less this, it draws them scaled down to fit
#: (``MIN_CANVAS_PX`` of ``client/src/dock/types.ts``, used by ``squeezeRendered`` in
#: ``client/src/dock/DockManager.tsx``)
DOCK_MIN_CANVAS_PX = 120
#: px: a dock width wider than any window (see :func:`fill_window`)
DOCK_FILL_PX = 100_000


def fill_window(panel: Any) -> None:
    """Dock ``panel`` as wide as the window allows: the desk's canvas becomes a strip of
    :data:`DOCK_MIN_CANVAS_PX` at the left, the panel takes the rest, also after the user resizes
    the window (the client refits it; the server never knows the window's width).

    Relies on (viser 1.1.1): ``PanelHandle.set_width`` accepts any positive width and the client
    has no upper bound on a docked region's width (``client/src/dock/widthReconciliation.ts``);
    its render-time guard draws the regions at the window's width less :data:`DOCK_MIN_CANVAS_PX`
    and keeps the width set, so a later ``set_width`` restores the normal width.
    """
    panel.set_width(DOCK_FILL_PX)


def window_size(normal_aspect: float, filled_aspect: float, normal_dock_px: float) -> tuple[float, float]:
    """The browser window's (width, height) in CSS px from two canvas reports: the canvas aspect
    (width / height) with the docked regions ``normal_dock_px`` wide, and the aspect with a panel
    filling the window (:func:`fill_window`, the canvas then :data:`DOCK_MIN_CANVAS_PX` wide).

    viser reports the canvas in drawing-buffer pixels, which its client scales with the device
    pixel ratio and with its adaptive resolution (seen: 1126 for a 1155 px canvas): only the
    aspect is in CSS terms. The canvas takes the window's full height.
    """
    h = DOCK_MIN_CANVAS_PX / float(filled_aspect)
    return float(normal_aspect) * h + float(normal_dock_px), h
