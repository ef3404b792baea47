"""The desk: one client's 3D scene seen from above, with the boards' icons and the drop zones.

The desk only draws and reports gestures; what a click or a drop means is decided by the
callbacks it is given (``on_select(item_id, add)``, ``on_drop(item_id, zone_key)``,
``on_background()``), which call the session. It redraws from the session on ``refresh()``.
"""
from __future__ import annotations

import asyncio
import collections
import threading
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from engines.data import DataError

from . import layout as L
from .faults import cosmetic
from .guide import Guide
from .viser_compat import request_camera_report

if TYPE_CHECKING:  # names for the annotations only
    import viser

    from boards.items import Item
    from boards.session import Session
    from engines.types import FloatArray

# viser draws images y-down facing -z; rotate 180° about x for a camera looking down -z, +y up
FACE_UP = (0.0, 1.0, 0.0, 0.0)
AMBIENT = 2.1
LIFT = 0.35          # z while an icon is being dragged (reads as "picked up")
SELECT_COLOR = (255, 140, 0)
REFIT_TOL = 0.003    # relative change of the canvas aspect that refits the camera


def _rgb(hex_color: str) -> tuple[int, ...]:
    h = hex_color.lstrip("#")
    return tuple(int(h[i:i + 2], 16) for i in (0, 2, 4))


class Desk:
    """The scene of one client.

    Parameters
    ----------
    client : viser.ClientHandle
    session : boards.session.Session
    on_select, on_drop, on_background : callables (see module docstring); they are called from a
        worker thread, never on the event loop, so they may run a long session action.
    """

    def __init__(self, client: viser.ClientHandle, session: Session, on_select: Callable[[str, bool], object],
                 on_drop: Callable[[str, str], object], on_background: Callable[[], object] | None = None) -> None:
        self.client = client
        self.scene = client.scene
        self.session = session
        self.on_select = on_select
        self.on_drop = on_drop
        self.on_background = on_background
        self._nodes: dict[str, dict[str, Any]] = {}  # item id -> dict(frame, image, label, ring or None, key)
        self.zone_hints: dict[str, viser.LabelHandle] = {}  # zone key -> its hint label (app.guide hides it)
        self._positions: dict[str, tuple[float, float]] = {}  # item id -> home position (x, y)
        self._drag: dict[str, tuple[float, float]] = {}  # item id -> grab offset during a drag
        self._slot_nodes: dict[str, dict[str, Any]] = {}  # slot -> dict(key, handles)
        # a full board has pages (layout.board_grid): the page each board shows, its page controls,
        # and the ids already seen (a new item turns its board to the item's page)
        self.pages: dict[str, int] = {k: 0 for k in L.BOARD_KINDS}
        self._pager_nodes: dict[str, dict[str, Any]] = {}
        self._known: set[str] | None = None
        self._lock = threading.RLock()
        self.closed = False
        self._probe_flip = False
        self._on_canvas_change: list[Callable[[], object]] = []  # one-shot callbacks of after_canvas_change
        # camera positions set by refits (see _is_stale)
        self._fits: collections.deque[FloatArray] = collections.deque(maxlen=16)
        self._build_static()
        self.refresh()
        self.guide = Guide(self)  # the first-run guide (app/guide.py) draws itself on this desk

    # -- static scene: background, areas, zones, titles ---------------------------------------
    def _build_static(self) -> None:
        sc = self.scene
        # flat, unshaded colours: no environment map, no directional lights, one ambient light
        try:
            sc.configure_environment_map(None)
            sc.configure_default_lights(enabled=False, cast_shadow=False)
            sc.add_light_ambient("/desk/light", intensity=AMBIENT)
        except Exception:  # lights are cosmetic
            cosmetic("desk lights")
        bg = sc.add_box("/desk/background", color=(226, 230, 238),
                        dimensions=(L.DESK_W + 0.4, L.DESK_H + 0.4, 0.02),
                        position=(L.DESK_W / 2, L.DESK_H / 2, -0.03), cast_shadow=False, receive_shadow=False)

        @bg.on_drag
        async def _bg_drag(event: viser.SceneNodeDragEvent[viser.BoxHandle]) -> None:
            return None  # keeps a missed grab from orbiting the camera

        @bg.on_click
        def _bg_click(event: viser.SceneNodePointerEvent[viser.BoxHandle]) -> None:
            if self.on_background is not None:
                self.on_background()

        for a in L.AREAS:
            w, h = a.size
            cx, cy = a.center
            z = 0.0 if a.kind == "board" else 0.005
            r, g, b = a.color
            edge = (int(r * 0.72), int(g * 0.72), int(b * 0.72))
            sc.add_box(f"/desk/edge/{a.key}", color=edge, dimensions=(w + 0.08, h + 0.08, 0.02),
                       position=(cx, cy, z - 0.02), cast_shadow=False, receive_shadow=False)
            box = sc.add_box(f"/desk/area/{a.key}", color=a.color, dimensions=(w, h, 0.02),
                             position=(cx, cy, z - 0.01), cast_shadow=False, receive_shadow=False)

            @box.on_drag
            async def _area_drag(event: viser.SceneNodeDragEvent[viser.BoxHandle]) -> None:
                return None

            @box.on_click
            def _area_click(event: viser.SceneNodePointerEvent[viser.BoxHandle]) -> None:
                if self.on_background is not None:
                    self.on_background()

            # titles and hints fitted to the zone's width (layout.zone_texts): they never run out of it
            for (text, fh, x, y), part in zip(L.zone_texts(a), ("title", "hint")):
                lab = sc.add_label(f"/desk/area/{a.key}/{part}", text, position=(x - cx, y - cy, 0.03),
                                   font_size_mode="scene", font_scene_height=fh, anchor="top-left", depth_test=False)
                if part == "hint":
                    self.zone_hints[a.key] = lab  # the first-run guide hides the hint of the zone it covers
        sc.add_label("/desk/hint", "drag an icon onto a zone (onto its own board: copy) · click: select · "
                     "every drag has a button in the side panel",
                     position=(L.DESK_W - 0.2, -0.15, 0.02), font_size_mode="scene", font_scene_height=0.24,
                     anchor="top-right")  # right-aligned: viser's axes gizmo sits at the bottom left

    def set_camera(self, aspect: float | None = None) -> None:
        """Top-down camera fitting the whole desk into the canvas; refits when the canvas shape
        changes (a tool panel docked on the left narrows the canvas, closing it widens it again)."""
        if not getattr(self, "_camera_hooked", False):
            self._camera_hooked = True
            self._aspect = None
            self._camera_lock = threading.Lock()
            self.client.camera.on_update(self._camera_moved)
        if aspect is None:
            aspect = self._client_aspect() or 1.3
        self._aspect = aspect
        pos, look, fov = L.camera_for(aspect)
        self._fits.append(np.asarray(pos, float))
        cam = self.client.camera
        with self.client.atomic():
            cam.up_direction = (0.0, 1.0, 0.0)
            cam.fov = np.radians(fov)
            cam.position = pos
            cam.look_at = look

    def probe_canvas(self) -> None:
        """Ask the browser for its canvas size once more, after a layout change (a panel docks or
        closes).

        The browser reports its canvas by itself when the canvas changes, but a report can carry
        the size of a canvas still changing, and then no later report follows (seen: the desk at
        the old scale, about 1 open in 20). So each layout change asks once, and each refit in
        :meth:`_camera_moved` asks once more: the answer refits again if the shape changed, and
        the chain ends at the first answer that confirms the fit. No timers: every request
        follows an event (the layout change, or the browser's camera report).
        """
        self._probe_once()

    def after_canvas_change(self, fn: Callable[[], object]) -> None:
        """Call ``fn()`` once, on the first camera report that shows the canvas changed shape: the
        browser has laid out the change (e.g. the dock region of a new panel exists). Called from
        viser's thread pool: ``fn`` must be short (an exception it raises is ignored)."""
        with self._lock:
            self._on_canvas_change.append(fn)

    def _probe_once(self) -> None:
        if self.closed:
            return
        self._probe_flip = not self._probe_flip
        _pos, _look, fov = L.camera_for(self._aspect or 1.3)
        try:
            request_camera_report(self.client.camera, np.radians(fov), self._probe_flip)
        except Exception:  # the client left, or has not reported a camera yet
            pass

    def _is_stale(self, aspect: float) -> bool:
        """True when the browser reports the camera at a pose the server set before (an earlier fit, or
        the initial camera) instead of the fit for this canvas: seen in browser runs as the desk at
        the scale of the full canvas behind an open panel, with no later change of the canvas to
        trigger a refit. A pose the user zoomed to is none of these and is left alone."""
        try:
            pos = np.asarray(self.client.camera.position, float)
        except Exception:
            return False
        fitted = np.asarray(L.camera_for(aspect)[0], float)
        if np.allclose(pos, fitted, rtol=1e-4, atol=1e-3):
            return False
        earlier = list(self._fits) + [np.asarray(L.camera_for()[0], float)]
        return any(np.allclose(pos, q, rtol=1e-4, atol=1e-3) for q in earlier)

    def canvas_aspect(self) -> float | None:
        """The canvas aspect (width / height) the browser reported last, or None."""
        return self._client_aspect()

    def _client_aspect(self) -> float | None:
        """The canvas aspect (w/h) the browser reported last, or None."""
        try:
            a = float(self.client.camera.aspect)
        except Exception:
            return None
        return a if np.isfinite(a) and a > 0 else None

    def _camera_moved(self, _cam: viser.CameraHandle) -> None:
        # Camera callbacks run in viser's thread pool and may run out of order (many arrive while a
        # docked panel eases in): fitting the aspect an event carried could end with a stale one
        # (desk cut off or too small). Under the lock, fit the aspect reported LAST instead.
        with self._camera_lock:
            a = self._client_aspect()
            # refit on any real change of the canvas shape: the fit leaves only a 2 % margin, so a
            # tolerance as large as that would cut the desk off
            changed = a is not None and (self._aspect is None or abs(a - self._aspect) / self._aspect > REFIT_TOL)
            refit = changed or (a is not None and self._is_stale(a))
            if refit:
                self.set_camera(a)
        if changed:  # the browser has laid out a change of the canvas
            with self._lock:
                waiting, self._on_canvas_change = self._on_canvas_change, []
            for fn in waiting:
                try:
                    fn()
                except Exception:  # a caller's hook must not stop the refit chain
                    pass
        if refit:  # the canvas may still be changing: make sure its final size is reported too
            self._probe_once()

    # -- items ----------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Bring the scene in line with the session: add, move, restyle and remove icons."""
        with self._lock:
            s = self.session
            seen = set()
            known = self._known
            ids = {it.id for it in s.items()}
            if known is not None and ids and known.isdisjoint(ids):  # another session: its first page
                known = None
                self.pages = {k: 0 for k in L.BOARD_KINDS}
            for kind in L.BOARD_KINDS:
                board = s.boards[kind]
                items = list(board.items)
                grid = L.board_grid(kind, len(items))
                pos, scale = L.grid_positions(kind, len(items))
                fresh = [k for k, it in enumerate(items) if known is not None and it.id not in known]
                if fresh:  # follow the work: show the page of the newest item
                    self.pages[kind] = fresh[-1] // grid.per_page
                page = min(max(0, self.pages.get(kind, 0)), grid.pages - 1)
                self.pages[kind] = page
                shown = items[page * grid.per_page:(page + 1) * grid.per_page]
                selected = set(board.selected)
                for item, (x, y) in zip(shown, pos):
                    seen.add(item.id)
                    self._positions[item.id] = (float(x), float(y))
                    self._place(item, kind, float(x), float(y), scale, item.id in selected)
                self._refresh_pager(kind, page, grid.pages)
            self._known = ids
            for iid in list(self._nodes):
                if iid not in seen:
                    for h in self._nodes.pop(iid)["handles"]:
                        try:
                            h.remove()
                        except Exception:
                            cosmetic("desk: remove icon")
                    self._positions.pop(iid, None)
            self._refresh_slots()

    def set_page(self, kind: str, page: int) -> None:
        """Show page ``page`` (0-based, clipped to the pages there are) of a board."""
        with self._lock:
            self.pages[kind] = int(page)
        self.refresh()

    def show_item(self, item_id: str) -> None:
        """Turn the item's board to the page that holds it (no-op for an unknown id)."""
        for kind in L.BOARD_KINDS:
            items = self.session.boards[kind].items
            for k, it in enumerate(items):
                if it.id == item_id:
                    self.set_page(kind, k // L.board_grid(kind, len(items)).per_page)
                    return

    def _refresh_pager(self, kind: str, page: int, pages: int) -> None:
        """The page controls of a board ("‹ 2/3 ›" in its title row), only while it has pages."""
        key = (page, pages)
        old = self._pager_nodes.get(kind)
        if old is not None and old["key"] == key:
            return
        if old is not None:
            for h in old["handles"]:
                try:
                    h.remove()
                except Exception:
                    cosmetic("desk: remove page controls")
            self._pager_nodes.pop(kind)
        if pages <= 1:
            return
        sc = self.scene
        base = f"/desk/pager/{kind}"
        prev, nxt, (lx, ly) = L.pager_geometry(kind)
        handles: list[Any] = [sc.add_label(f"{base}/page", f"{page + 1}/{pages}", position=(lx, ly, 0.03),
                                           font_size_mode="scene", font_scene_height=L.PAGER_H,
                                           anchor="top-center", depth_test=False)]
        for name, box, step, glyph in (("prev", prev, -1, "‹"), ("next", nxt, 1, "›")):
            active = 0 <= page + step < pages
            btn = sc.add_box(f"{base}/{name}", color=(150, 160, 180) if active else (205, 208, 214),
                             dimensions=(box[2] - box[0], box[3] - box[1], 0.02),
                             position=((box[0] + box[2]) / 2, (box[1] + box[3]) / 2, 0.01),
                             cast_shadow=False, receive_shadow=False)
            lab = sc.add_label(f"{base}/{name}/glyph", glyph, position=(0, (box[3] - box[1]) / 2, 0.03),
                               font_size_mode="scene", font_scene_height=box[3] - box[1] - 0.08,
                               anchor="top-center", depth_test=False)
            target = page + step

            @btn.on_drag
            async def _no_orbit(event: viser.SceneNodeDragEvent[viser.BoxHandle]) -> None:
                return None

            @btn.on_click
            def _turn(event: viser.SceneNodePointerEvent[viser.BoxHandle], kind: str = kind,
                      target: int = target) -> None:
                self.set_page(kind, target)

            handles += [lab, btn]
        self._pager_nodes[kind] = {"key": key, "handles": handles}

    def _place(self, item: Item, kind: str, x: float, y: float, scale: float, selected: bool) -> None:
        icon = item.icon_rgb()
        key = (item.name, item.color, id(icon), round(scale, 3))
        node = self._nodes.get(item.id)
        if node is not None and node["key"] != key and node["key"][1:] == key[1:]:
            # renamed, nothing else: the label's text changes, the icon stays (one message, not 4
            # removals and 4 new nodes with their callbacks)
            name, _fh, _dy = L.icon_label(item.name, scale)
            node["label"].text = name
            node["text"] = name
            node["key"] = key
        if node is not None and node["key"] != key:
            for h in node["handles"]:
                h.remove()
            node = None
        if node is None:
            node = self._make_icon(item, kind, icon, x, y, scale)
            node["key"] = key
            node["at"] = (x, y)
            self._nodes[item.id] = node
        elif item.id not in self._drag and node.get("at") != (x, y):
            # set only when it moved: viser compares every assignment with np.allclose (measured:
            # a tenth of a redraw's cost for a desk of 50 unmoved icons)
            node["frame"].position = (x, y, 0.02)
            node["at"] = (x, y)
        if node.get("ring_on") != bool(selected):
            if node["ring"] is not None:
                node["ring"].visible = bool(selected)
            elif selected:   # made at the icon's first selection: most icons are never selected
                node["ring"] = self._make_ring(node["base"], scale)
                node["handles"].insert(len(node["handles"]) - 1, node["ring"])   # removed before its frame
            node["ring_on"] = bool(selected)

    def _make_ring(self, base: str, scale: float) -> Any:
        """The selection ring under an icon (a box a little larger than the icon)."""
        return self.scene.add_box(f"{base}/ring", color=SELECT_COLOR,
                                  dimensions=((L.ICON_W + 0.16) * scale, (L.ICON_H + 0.16) * scale, 0.01),
                                  position=(0, 0, -0.005), cast_shadow=False, receive_shadow=False)

    def _make_icon(self, item: Item, kind: str, icon: np.ndarray, x: float, y: float,
                   scale: float) -> dict[str, Any]:
        sc = self.scene
        base = f"/desk/items/{item.id}"
        frame = sc.add_frame(base, show_axes=False, position=(x, y, 0.02))
        img = sc.add_image(f"{base}/icon", icon, L.ICON_W * scale, L.ICON_H * scale, wxyz=FACE_UP,
                           position=(0, 0, 0.01), cast_shadow=False, receive_shadow=False)
        # the name fitted to the cell (two lines, then "…"; the full name is in the side panel's info)
        name, fh, dy = L.icon_label(item.name, scale)
        label = sc.add_label(f"{base}/name", name, position=(0, -dy, 0.02),
                             font_size_mode="scene", font_scene_height=fh, anchor="top-center")
        iid = item.id

        @img.on_click
        def _click(event: viser.SceneNodePointerEvent[viser.ImageHandle]) -> None:
            self.on_select(iid, True)

        @img.on_drag
        async def _drag(event: viser.SceneNodeDragEvent[viser.ImageHandle]) -> None:
            # async: phases arrive in order on the event loop; the drop itself goes to a thread
            if event.phase == "start":
                fx, fy, _ = frame.position
                px, py, _ = event.end_position
                self._drag[iid] = (fx - px, fy - py)
                frame.position = (fx, fy, LIFT)
            elif event.phase == "update":
                ox, oy = self._drag.get(iid, (0.0, 0.0))
                px, py, _ = event.end_position
                frame.position = (px + ox, py + oy, LIFT)
            else:
                ox, oy = self._drag.pop(iid, (0.0, 0.0))
                px, py, _ = event.end_position
                cx, cy = px + ox, py + oy
                home = self._positions.get(iid, (cx, cy))
                frame.position = (home[0], home[1], 0.02)  # snap back; a refresh moves it if it changed
                zone = L.drop_target(kind, cx, cy)
                moved = np.hypot(cx - home[0], cy - home[1]) > 0.3
                if zone is not None and moved:
                    loop = asyncio.get_running_loop()
                    loop.run_in_executor(None, self.on_drop, iid, zone)

        return {"frame": frame, "image": img, "label": label, "ring": None, "text": name, "base": base,
                "handles": [label, img, frame]}

    def _refresh_slots(self) -> None:
        """Show the slotted item's icon and name inside each slot zone."""
        s = self.session
        for slot in ("working_data", "validation_data", "current_controller"):
            iid = s.slots.get(slot)
            item = None
            if iid is not None:
                try:
                    item = s.find(iid)
                except DataError:  # deleted meanwhile
                    item = None
            key = None if item is None else (item.id, item.name, id(item.icon_rgb()))
            old = self._slot_nodes.get(slot)
            if old is not None and old["key"] == key:
                continue
            if old is not None:
                for h in old["handles"]:
                    h.remove()
                self._slot_nodes.pop(slot)
            if item is None:
                continue
            (cx, cy), name, (lx, ly), fh = L.slot_geometry(slot, item.name)
            sc = self.scene
            base = f"/desk/slot/{slot}"
            img = sc.add_image(f"{base}/icon", item.icon_rgb(), L.ICON_W * L.SLOT_ICON, L.ICON_H * L.SLOT_ICON,
                               wxyz=FACE_UP, position=(cx, cy, 0.015), cast_shadow=False, receive_shadow=False)
            lab = sc.add_label(f"{base}/name", name, position=(lx, ly, 0.03),
                               font_size_mode="scene", font_scene_height=fh, anchor="top-center")
            self._slot_nodes[slot] = {"key": key, "handles": [lab, img]}

    # -- for tests: where an item is drawn ------------------------------------------------------
    def icon_position(self, item_id: str) -> tuple[float, float] | None:
        return self._positions.get(item_id)
