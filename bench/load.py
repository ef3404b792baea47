"""Load test of the identboard server: N simulated browsers over viser's websocket on loopback.

Each simulated browser speaks viser 1.1.1's wire protocol (the same messages the bundled client
sends): it opens the websocket with the ``viser-v<version>`` subprotocol, sends a camera message
(which is what makes the server call ``on_client_connect``), answers the server's local-storage
requests (where the app keeps the tab's session token), and then works in a bounded loop:

``select``    click the data icon on the desk (SceneNodeClickMessage); done when its selection
              ring is toggled;
``drop``      drag the data icon onto the CLOSID zone (SceneNodeDragMessage start/update/end);
              done when the status line reports it (the first drop also opens the CLOSID panel);
``identify``  click "calculate and copy plant model" in the CLOSID panel (GuiUpdateMessage);
              done when the new model's icon is on the desk;
``rename``    type a name unique to this client into the name field and click "rename"; done when
              the icon's label shows it (this is what the cross-talk check looks for);
``view``      click "show views of the selected models"; done when the evaluation panel's plot
              has been sent.

Latency is measured from sending the action to receiving the server's message that shows its
result. Run::

    python -m bench.load --clients 40 --actions 3

and it prints p50/p90/p99 latency per action, errors, and the server's RSS before/after.
``--profile DIR`` samples the server process with py-spy (``pip install py-spy``; it must be on
PATH) during the connect phase and the action phase, writes each phase's collapsed stacks to DIR
and prints the functions with the most CPU per connect and per action (only samples of the thread
holding the GIL count, ``py-spy record --gil``: the web process's Python work; native code that
released the GIL is not seen).
Not part of the test run (tests/test_load.py runs a small version and asserts on it).
"""
from __future__ import annotations

import argparse
import asyncio
import glob
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
import uuid as uuidlib

import msgspec
import zstandard

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STORAGE_KEY = "identboard.tokens"
DATA_NAME = "maglev experiment"
# the CLOSID zone's centre on the desk (app.layout.AREA["closid"].center), read at import
try:
    sys.path.insert(0, ROOT) if ROOT not in sys.path else None
    from app import layout as _L

    CLOSID_XY = tuple(float(c) for c in _L.AREA["closid"].center)
except Exception:  # pragma: no cover - layout import failed; the drop will simply miss
    CLOSID_XY = (0.0, 0.0)


# ================================================================================================
# the server process
# ================================================================================================
class ServerProcess:
    """``python -m app`` on 127.0.0.1, port 0, with its own sessions directory."""

    def __init__(self, sessions_dir, extra_env=None, log_path=None, args=()):
        self.sessions_dir = sessions_dir
        env = dict(os.environ)
        env.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                    "PYTHONUNBUFFERED": "1"})
        env.update(extra_env or {})
        self.log_path = log_path or os.path.join(sessions_dir, "..", f"server-{os.getpid()}-{time.time_ns()}.log")
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app", "--host", "127.0.0.1", "--port", "0", "--sessions-dir", sessions_dir,
             *args],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=self._log)
        self.port = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline().decode(errors="replace")
            if not line:
                if self.proc.poll() is not None:
                    break
                continue
            m = re.search(r"serving on http://[^:]+:(\d+)", line)
            if m:
                self.port = int(m.group(1))
                break
        if self.port is None:
            self.kill()
            raise RuntimeError(f"identboard did not start; log: {self.log()}")

    @property
    def url(self):
        return f"ws://127.0.0.1:{self.port}"

    def _status(self, key):
        try:
            with open(f"/proc/{self.proc.pid}/status") as f:
                for line in f:
                    if line.startswith(key + ":"):
                        return int(line.split()[1])
        except OSError:
            pass
        return None

    def rss_mb(self):
        kb = self._status("VmRSS")
        return float("nan") if kb is None else kb / 1024.0

    def threads(self):
        """Threads of the server process now (each may hold a malloc arena: app.jobs)."""
        return self._status("Threads")

    def cpu_ms(self):
        """(server, workers): CPU milliseconds (user + system) used so far by the server process itself
        and by its live child processes (the worker pool, its manager), from /proc (Linux)."""
        tick = os.sysconf("SC_CLK_TCK")

        def own(pid):
            try:
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                return (int(fields[11]) + int(fields[12])) * 1e3 / tick   # utime, stime
            except (OSError, IndexError, ValueError):
                return 0.0
        children = 0.0
        for stat in glob.glob("/proc/[0-9]*/stat"):
            try:
                with open(stat) as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == self.proc.pid:
                children += own(stat.split("/")[2])
        return own(self.proc.pid), children

    def log(self):
        try:
            if not self._log.closed:
                self._log.flush()
            with open(self.log_path, "rb") as f:
                return f.read().decode(errors="replace")
        except OSError:
            return ""

    def kill(self, sig=signal.SIGKILL):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()

    def stop(self, timeout=30):
        """Stop as a service manager does: SIGTERM (the app writes its pending autosaves), then
        SIGKILL if it has not exited within ``timeout`` s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass
        self.kill()


def session_dir(sessions_dir, token):
    """Where the server autosaves the session of ``token`` (app.tokens.TokenRegistry.directory)."""
    return os.path.join(sessions_dir, hashlib.sha256(token.encode()).hexdigest()[:32])


# ================================================================================================
# one simulated browser
# ================================================================================================
def decode_frame(raw):
    """Messages of one server->client websocket frame (viser's hybrid zstd/msgpack wire format).

    Binary buffers (numpy arrays) are not needed by the simulated browser and are left out."""
    n_inner = int.from_bytes(raw[0:8], "little")
    n_comp = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + n_comp], max_output_size=n_inner)
    return msgspec.msgpack.decode(inner)["messages"]



def unwrap(text):
    """An icon's name as the desk wraps it (``app.layout.fit_text``: lines broken at spaces, or after
    ``. _ / , -`` inside a word) joined back into one line; a cut name keeps its trailing "…"."""
    lines = str(text).split("\n")
    out = lines[0]
    for ln in lines[1:]:
        out += ln if out[-1:] in "._/,-" else " " + ln
    return out


def _button_name(name):
    """The item name as the side panel's rename/download buttons write it (app.sidebar: cut at 28)."""
    return name if len(name) <= 28 else name[:27] + "…"


def shows(label, name):
    """True if the desk label ``label`` (unwrapped) shows the item name ``name``: whole, or cut with
    "…" in the middle (the desk keeps the distinguishing end: ``app.layout.fit_name``) or at the end."""
    if label == name:
        return True
    if "…" not in label:
        return False
    head, tail = label.split("…", 1)
    head, tail = head.rstrip(), tail.lstrip()
    return name.startswith(head) and name.endswith(tail) and len(head) + len(tail) < len(name)

class SimClient:
    """A browser tab as the server sees it: its GUI widgets, scene nodes, local storage."""

    def __init__(self, url, name="client", storage=None, camera_aspect=1.6, session_storage=None):
        self.url = url
        self.name = name
        self.storage = dict(storage or {})    # the browser's local storage (shared by its tabs)
        self.session_storage = dict(session_storage or {})  # the tab's own (survives a reload of this tab)
        self.aspect = camera_aspect
        self.gui = {}          # uuid -> {"type", "props", "container"}
        self.scene = {}        # name -> {"type", "props", "visible"}
        self.notifications = []
        self.owner = None      # this client's scene scope id (stamped on its scene messages)
        self.version = 0       # count of received messages
        self.bytes_in = 0
        self._changed = asyncio.Event()
        self.ws = None
        self.errors = []

    # -- connection ----------------------------------------------------------------------------------
    async def connect(self, timeout=60.0):
        import websockets
        import viser

        self.ws = await websockets.connect(self.url, subprotocols=[f"viser-v{viser.__version__}"],
                                           max_size=None, compression=None, open_timeout=timeout,
                                           ping_interval=None)
        self._reader = asyncio.create_task(self._read())
        await self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
                         "position": [0.0, 0.0, 10.0], "fov": 0.5, "near": 0.01, "far": 1000.0,
                         "image_height": 800, "image_width": int(800 * self.aspect),
                         "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 1.0, 0.0]})
        # connected once the app has built the desk and the status line says so
        await self.wait(lambda: self.status() is not None and ("session" in self.status()), timeout)

    async def close(self):
        if self.ws is not None:
            await self.ws.close()
            try:
                await asyncio.wait_for(self._reader, 5)
            except (asyncio.TimeoutError, Exception):
                pass

    async def send(self, msg):
        await self.ws.send(msgspec.msgpack.encode(msg))

    async def _read(self):
        try:
            async for raw in self.ws:
                self.bytes_in += len(raw)
                for m in decode_frame(raw):
                    await self._handle(m)
                self._changed.set()
        except Exception as e:  # connection closed: recorded only if unexpected
            if not type(e).__name__.startswith("ConnectionClosed"):
                self.errors.append(f"reader: {type(e).__name__}: {e}")
        finally:
            self._changed.set()

    async def _handle(self, m):
        t = m.get("type")
        self.version += 1
        if t == "LocalStorageGetItemRequestMessage":
            await self.send({"type": "LocalStorageGetItemResponseMessage", "value": self.storage.get(m["key"]),
                             "error": None, "request_uuid": m["request_uuid"]})
        elif t == "LocalStorageSetItemMessage":
            self.storage[m["key"]] = m["value"]
        elif t == "GuiUpdateMessage":
            g = self.gui.get(m["uuid"])
            if g is not None:
                g["props"].update(m["updates"])
                g["updated"] = self.version
        elif t in ("GuiRemoveMessage", "GuiPanelRemoveMessage"):
            self._remove_gui(m["uuid"])
        elif t == "SceneNodeUpdateMessage":
            n = self.scene.get(m["name"])
            if n is not None:
                n["props"].update(m["updates"])
        elif t == "SetSceneNodeVisibilityMessage":
            n = self.scene.get(m["name"])
            if n is not None:
                n["visible"] = bool(m["visible"])
        elif t == "SetPositionMessage":
            n = self.scene.get(m["name"])
            if n is not None:
                n["position"] = tuple(m["position"])
        elif t in ("SetSceneNodeClickBindingsMessage", "SetSceneNodeDragBindingsMessage"):
            n = self.scene.get(m["name"])
            if n is not None:  # the browser lets a node be clicked / dragged only from now on
                n["click" if "Click" in t else "drag"] = bool(m["bindings"])
        elif t == "RemoveSceneNodeMessage":
            self.scene.pop(m["name"], None)
        elif t == "NotificationShowMessage":
            self.notifications.append(m)
        elif "uuid" in m and "props" in m and t.startswith("Gui"):
            if t == "GuiHtmlMessage":  # the app's per-tab scripts (app.tokens), as a browser runs them
                from app.tokens import emulate

                emulate(m["props"].get("content", ""), self.storage, self.session_storage)
            self.gui[m["uuid"]] = {"type": t, "props": dict(m["props"]), "container": m.get("container_uuid"),
                                   "created": self.version, "updated": self.version}
        elif "name" in m and "props" in m and "owner" in m:
            if m.get("owner"):
                self.owner = m["owner"]
            self.scene[m["name"]] = {"type": t, "props": dict(m["props"]), "visible": True,
                                     "owner": m.get("owner", "")}

    def _remove_gui(self, uuid):
        # the browser removes a container with everything in it (tabs hold their children in
        # "tab containers" named in the tab group's props)
        gone = {uuid}
        while True:
            doomed = [u for u, g in self.gui.items() if u in gone or g["container"] in gone]
            if not doomed:
                return
            for u in doomed:
                g = self.gui.pop(u)
                gone.add(u)
                gone.update(g["props"].get("_tab_container_ids", ()) or ())

    async def wait(self, predicate, timeout=30.0):
        """Wait until ``predicate()`` holds (checked after each received frame)."""
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return
            if self._reader.done():
                raise ConnectionError(f"{self.name}: connection closed while waiting")
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{self.name}: timed out waiting for the server")
            self._changed.clear()
            try:
                await asyncio.wait_for(self._changed.wait(), left)
            except asyncio.TimeoutError:
                pass

    # -- what the tab shows ------------------------------------------------------------------------------
    def token(self):
        from app.tokens import TAB_KEY

        return self.session_storage.get(TAB_KEY)

    def widgets(self, type_=None, label=None, exact=False):
        def match(text):
            return label is None or (text == label if exact else text.startswith(label))
        return [(u, g) for u, g in self.gui.items()
                if (type_ is None or g["type"] == type_) and match(str(g["props"].get("label", "")))]

    def widget(self, type_, label, exact=False):
        found = self.widgets(type_, label, exact)
        if not found:
            raise LookupError(f"{self.name}: no {type_} {label!r}")
        return found[-1][0]

    def status(self):
        """The status line (the markdown of the side panel's "Status" folder)."""
        folder = [u for u, g in self.gui.items() if g["type"] == "GuiFolderMessage"
                  and g["props"].get("label") == "Status"]
        if not folder:
            return None
        for u, g in self.gui.items():
            if g["type"] == "GuiMarkdownMessage" and g["container"] == folder[0]:
                return g["props"].get("_markdown", g["props"].get("markdown", ""))
        return None

    def items(self):
        """Desk icons: item id -> label text (the desk's wrapped lines joined again, see :func:`unwrap`)."""
        out = {}
        for name, n in self.scene.items():
            m = re.fullmatch(r"/desk/items/([^/]+)/name", name)
            if m:
                out[m.group(1)] = unwrap(n["props"].get("text", ""))
        return out

    def item_id(self, label):
        for iid, text in self.items().items():
            if text == label:
                return iid
        raise LookupError(f"{self.name}: no desk icon labelled {label!r}")

    def ring_visible(self, iid):
        n = self.scene.get(f"/desk/items/{iid}/ring")
        return bool(n and n["visible"] and n["props"].get("visible", True) is not False)

    # -- the browser's gestures -----------------------------------------------------------------------------
    async def click_node(self, name, timeout=30.0):
        # as in the browser: a node is clickable once the server has sent its click bindings
        await self.wait(lambda: self.scene.get(name, {}).get("click"), timeout)
        await self.send({"type": "SceneNodeClickMessage", "name": name, "instance_index": None,
                         "ray_origin": [0.0, 0.0, 10.0], "ray_direction": [0.0, 0.0, -1.0],
                         "screen_pos": [0.5, 0.5], "modifier": None, "owner": self.scene[name]["owner"]})

    async def drag_node(self, name, start_xy, end_xy, steps=3, timeout=30.0):
        await self.wait(lambda: self.scene.get(name, {}).get("drag"), timeout)
        owner = self.scene[name]["owner"]
        sx, sy = start_xy
        ex, ey = end_xy
        for k in range(steps + 1):
            phase = "start" if k == 0 else ("end" if k == steps else "update")
            f = k / steps
            px, py = sx + f * (ex - sx), sy + f * (ey - sy)
            await self.send({"type": "SceneNodeDragMessage", "phase": phase, "name": name, "instance_index": None,
                             "start_position": [sx, sy, 0.02], "start_screen_pos": [0.5, 0.5],
                             "end_position": [px, py, 0.02], "end_screen_pos": [0.5, 0.5],
                             "button": "left", "modifier": None, "owner": owner})

    async def set_value(self, uuid, value):
        self.gui[uuid]["props"]["value"] = value
        await self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    async def click_button(self, uuid):
        await self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})

    async def upload(self, button_uuid, filename, content, part_size=512 * 1024):
        tid = str(uuidlib.uuid4())
        parts = [content[i:i + part_size] for i in range(0, len(content), part_size)]
        await self.send({"type": "FileTransferStartUpload", "source_component_uuid": button_uuid,
                         "transfer_uuid": tid, "filename": filename, "mime_type": "application/octet-stream",
                         "part_count": len(parts), "size_bytes": len(content)})
        for i, p in enumerate(parts):
            await self.send({"type": "FileTransferPart", "source_component_uuid": button_uuid,
                             "transfer_uuid": tid, "part_index": i, "content": p})


# ================================================================================================
# the work loop of one client
# ================================================================================================
class Worker:
    """One simulated user: connects, then repeats select / drop / identify / rename / view."""

    def __init__(self, url, index, n_actions, timeout=60.0, storage=None, think=0.0):
        import random

        self.c = SimClient(url, name=f"c{index}", storage=storage)
        self.think = float(think)              # mean pause before each timed action (s)
        self._rng = random.Random(index)
        self.index = index
        self.n_actions = n_actions
        self.timeout = timeout
        self.latency = {k: [] for k in ("connect", "select", "drop", "identify", "rename", "view")}
        self.errors = []
        self.renamed = []          # names this client gave to its models, in order
        self.renamed_at = []       # time.monotonic() when each rename was seen on screen
        self.identified_at = []    # time.monotonic() when each new model was seen on screen
        self.done_actions = 0      # completed iterations

    async def _timed(self, what, act, done):
        if self.think > 0:  # a user looks at the screen before the next click
            await asyncio.sleep(self.think * self._rng.uniform(0.5, 1.5))
        self.stage = what
        t0 = time.perf_counter()
        await act()
        await self.c.wait(done, self.timeout)
        self.latency[what].append((time.perf_counter() - t0) * 1e3)
        self.stage = f"after {what}"

    async def run(self, stop_event=None, on_iteration=None):
        c = self.c
        try:
            t0 = time.perf_counter()
            await c.connect(self.timeout)
            self.latency["connect"].append((time.perf_counter() - t0) * 1e3)
            for i in range(self.n_actions):
                if stop_event is not None and stop_event.is_set():
                    break
                await self.iteration(i)
                self.done_actions += 1
                if on_iteration is not None:
                    on_iteration(self, i)
        except Exception as e:
            self.errors.append(f"{c.name} ({getattr(self, 'stage', 'connect')}): {type(e).__name__}: {e}")
        self.errors.extend(c.errors)
        bad = [n for n in c.notifications if n.get("props", n).get("color") == "red"]
        self.errors.extend(f"{c.name}: notification {n.get('props', n).get('title')!r}: "
                           f"{n.get('props', n).get('body')!r}" for n in bad)

    async def iteration(self, i):
        c = self.c
        # icons are re-made when a board's grid changes: wait for the data icon to be back
        await c.wait(lambda: DATA_NAME in c.items().values(), self.timeout)
        data = c.item_id(DATA_NAME)
        icon = f"/desk/items/{data}/icon"

        # select: a click toggles the icon's selection ring
        was = c.ring_visible(data)
        await self._timed("select", lambda: c.click_node(icon), lambda: c.ring_visible(data) != was)
        if not c.ring_visible(data):  # keep it selected (the views use the selected data)
            await c.click_node(icon)
            await c.wait(lambda: c.ring_visible(data), self.timeout)

        # drop the data onto the CLOSID zone: it becomes the panel's input (the status line says so), the panel opens
        before = c.status()
        home = c.scene[f"/desk/items/{data}"].get("position", (0.0, 0.0, 0.0))[:2]

        def dropped():
            s = c.status() or ""
            return s != before and "is its input now" in s.splitlines()[-1] and self._panel_built()
        await self._timed("drop", lambda: c.drag_node(icon, home, CLOSID_XY), dropped)

        # identify: Run in the CLOSID panel; a new model icon appears on the desk
        known = set(c.items())
        run = self._run_button()
        await self._timed("identify", lambda: c.click_button(run),
                          lambda: any(k not in known for k in c.items()) and "CLOSID indirect" in (c.status() or ""))
        new = [k for k in c.items() if k not in known][0]
        self.identified_at.append(time.monotonic())

        # rename the new model with a name only this client uses
        name = f"{c.name}-m{i}"
        field = c.widget("GuiTextMessage", "name", exact=True)
        label = c.items()[new]
        self.stage = "select new model"
        await c.click_node(f"/desk/items/{new}/icon")        # select it: the name field follows
        # as a user does: wait until the side panel shows the model (ring and name field)
        try:
            # the rename button names the item it acts on: wait for it too, as a user reads it
            # (the desk may show the name cut with "…"; the field and the button carry it whole)
            def shown():
                full = c.gui[field]["props"].get("value") or ""
                return (c.ring_visible(new) and shows(label, full)
                        and c.widgets("GuiButtonMessage", f"rename '{_button_name(full)}'", exact=True))
            await c.wait(shown, self.timeout)
        except TimeoutError:
            raise TimeoutError(f"{c.name}: model {label!r} ring {c.ring_visible(new)}, name field "
                               f"{c.gui[field]['props'].get('value')!r}, status {c.status()!r}") from None

        full = c.gui[field]["props"].get("value")

        async def rename():
            await c.set_value(field, name)
            await c.click_button(c.widget("GuiButtonMessage", f"rename '{_button_name(full)}'", exact=True))
        await self._timed("rename", rename, lambda: name in c.items().values())
        self.renamed.append(name)
        self.renamed_at.append(time.monotonic())

        # view: "show views of the selected models" opens the evaluation panel and draws them
        btn = c.widget("GuiButtonMessage", "show views")
        mark = c.version

        def drawn():
            return any(c.gui[u]["created"] > mark and c.gui[u]["props"].get("visible") is True
                       for u in self._eval_plots())
        await self._timed("view", lambda: c.click_button(btn), drawn)
        # close the panel again (the next view opens it anew) and deselect the model
        plots = self._eval_plots()
        await c.click_button(self._eval_close())
        await c.wait(lambda: not any(u in c.gui for u in plots), self.timeout)
        await c.click_node(f"/desk/items/{new}/icon")
        await c.wait(lambda: not c.ring_visible(new), self.timeout)

    def _panel_built(self):
        """The CLOSID panel is complete: its Run button and, made after it, the panel's "close panel"
        button (its callbacks are attached once the whole panel is built; a click that arrives
        before would find no callback)."""
        run = self._run_button()
        if run is None:
            return False
        t = self.c.gui[run]["created"]
        return any(g["created"] >= t for _u, g in self.c.widgets("GuiButtonMessage", "close panel"))

    def _run_button(self):
        found = self.c.widgets("GuiButtonMessage", "calculate and copy plant model")
        return found[-1][0] if found else None

    def _eval_container(self):
        btns = self.c.widgets("GuiButtonMessage", "update views")
        return btns[-1][1]["container"] if btns else None

    def _eval_close(self):
        cont = self._eval_container()
        return next(u for u, g in self.c.widgets("GuiButtonMessage", "close panel") if g["container"] == cont)

    def _eval_plots(self):
        """Plot widgets of the evaluation panel (those after its "update views" button)."""
        c = self.c
        btns = c.widgets("GuiButtonMessage", "update views")
        if not btns:
            return []
        cont = btns[-1][1]["container"]
        # the views sit in the panel or in the tabs of its tab group (app.panel_eval)
        inside = {cont} | {t for g in c.gui.values() if g["type"] == "GuiTabGroupMessage" and g["container"] == cont
                           for t in g["props"].get("_tab_container_ids", ())}
        return [u for u, g in c.gui.items() if g["type"] == "GuiPlotlyMessage" and g["container"] in inside]


# ================================================================================================
# the bench
# ================================================================================================
def percentiles(xs):
    import numpy as np

    if not xs:
        return (float("nan"),) * 3
    return tuple(float(v) for v in np.percentile(np.asarray(xs), [50, 90, 99]))


async def drive(url, n_clients, n_actions, timeout=60.0, stagger=0.05, think=0.0):
    """Run ``n_clients`` workers at once; returns the workers."""
    workers = [Worker(url, k, n_actions, timeout=timeout, think=think) for k in range(n_clients)]

    async def start(w, k):
        await asyncio.sleep(stagger * k)
        await w.run()
    await asyncio.gather(*(start(w, k) for k, w in enumerate(workers)))
    return workers


async def close_all(workers):
    await asyncio.gather(*(w.c.close() for w in workers), return_exceptions=True)


async def close_all_clients(clients):
    await asyncio.gather(*(c.close() for c in clients), return_exceptions=True)


def settle(server, quiet_ms=30.0, limit_s=60.0):
    """Wait until the server and its workers are idle (their CPU grows by < quiet_ms in 0.5 s)."""
    deadline = time.monotonic() + limit_s
    last = sum(server.cpu_ms())
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = sum(server.cpu_ms())
        if now - last < quiet_ms:
            return
        last = now


class Sampler:
    """``py-spy record`` of one process for one phase of the bench (stopped by :meth:`stop`).

    Writes py-spy's "raw" format (collapsed stacks, one ``frame;frame;... count`` line each)."""

    RATE = 200   # samples per second: one sample is 5 ms of the GIL held

    def __init__(self, pid, path):
        import shutil

        exe = shutil.which("py-spy")
        if exe is None:
            raise RuntimeError("--profile needs py-spy on PATH (pip install py-spy)")
        self.path = path
        self.proc = subprocess.Popen([exe, "record", "--pid", str(pid), "--format", "raw", "--rate", str(self.RATE),
                                      "--nonblocking", "--gil", "-o", path],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(0.5)   # attached before the phase starts

    def stop(self):
        self.proc.send_signal(signal.SIGINT)   # py-spy writes its file on SIGINT
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        return self.path


def _frame_name(frame):
    """``function (path/to/file.py:LINE)`` -> ``file.py:function`` (lines merged: per function)."""
    m = re.match(r"(.*) \((.*?):\d+\)$", frame.strip())
    if not m:
        return frame.strip()
    fn, path = m.groups()
    parts = path.replace("\\", "/").split("/")
    tail = "/".join(parts[-2:]) if parts[-2:-1] and parts[-2] in ("app", "boards", "figures", "engines", "viser",
                                                                     "plotly", "_gui_api", "_scene_api") else parts[-1]
    return f"{tail}:{fn}"


def profile_table(path, per, rate=Sampler.RATE, top=25):
    """Top functions of a py-spy raw file by inclusive CPU (each stack counts a function once),
    in ms per ``per`` (a connect or an action); also each function's own (self) time."""
    from collections import Counter

    incl, own = Counter(), Counter()
    total = 0
    try:
        lines = open(path).read().splitlines()
    except OSError:
        return f"(no profile at {path})"
    for line in lines:
        stack, _, n = line.rpartition(" ")
        if not stack or not n.isdigit():
            continue
        frames = [_frame_name(f) for f in stack.split(";") if not f.startswith("thread (")
                  and not f.startswith("process ")]
        if not frames:
            continue
        count = int(n)
        total += count
        for f in set(frames):
            incl[f] += count
        own[frames[-1]] += count
    ms = 1e3 / rate / max(per, 1)
    out = [f"total {total * ms:.0f} ms per unit ({total} samples at {rate}/s, {per} units)",
           f"{'inclusive ms':>12} {'self ms':>8}  function"]
    for f, c in incl.most_common(top):
        out.append(f"{c * ms:>12.1f} {own[f] * ms:>8.1f}  {f}")
    out.append("top self:")
    for f, c in own.most_common(top // 2):
        out.append(f"{incl[f] * ms:>12.1f} {c * ms:>8.1f}  {f}")
    return "\n".join(out)


def cpu_table(cpu, n_clients, counts):
    """The server's CPU per connect and per action (the web process; the pool's workers apart), from
    the process's own CPU times before and after each phase: independent of the machine's load."""
    (s0, w0), (s1, w1), (s2, w2) = cpu
    per_connect = (s1 - s0) / max(n_clients, 1)
    n_actions = max(sum(counts), 1)
    # the drive's clients connect too: their connects are taken off at the measured rate
    per_action = max(s2 - s1 - per_connect * n_clients, 0.0) / n_actions
    workers_action = (w2 - w1) / n_actions
    return (f"server CPU: per connect {per_connect:.0f} ms (web process; workers {(w1 - w0) / max(n_clients, 1):.0f} ms), "
            f"per action {per_action:.0f} ms (web process; workers {workers_action:.0f} ms; "
            f"{n_actions} actions of select/drop/identify/rename/view)")


def crash_rounds(n_rounds, n_clients=4, seed=7, log=print):
    """SIGKILL the server while clients work, restart it, check every tab comes back; n times.

    Returns a dict of counts. The same check as tests/test_crash.py, repeated with random kill
    moments on one sessions directory (sessions accumulate over the rounds)."""
    import random
    import tempfile

    from boards.session import Session

    rng = random.Random(seed)
    out = {"kills": 0, "tmp_files_at_kill": 0, "sessions_checked": 0, "restored_equal": 0,
           "unreadable": 0, "lost_seen_actions": 0}
    with tempfile.TemporaryDirectory(prefix="identboard-crash-") as tmp:
        sdir = os.path.join(tmp, "sessions")
        storages = [dict() for _ in range(n_clients)]   # each browser keeps its local storage
        for r in range(n_rounds):
            server = ServerProcess(sdir, log_path=os.path.join(tmp, f"server{r}.log"))
            workers = [Worker(server.url, k, 200, timeout=30.0, storage=storages[k]) for k in range(n_clients)]
            for w in workers:  # names unique over the rounds
                w.c.name = f"c{w.index}r{r}"

            async def go():
                tasks = [asyncio.create_task(w.run()) for w in workers]
                while min(w.done_actions for w in workers) < 1 and not all(t.done() for t in tasks):
                    await asyncio.sleep(0.05)
                await asyncio.sleep(rng.uniform(0.05, 1.5))
                await asyncio.get_running_loop().run_in_executor(None, server.kill)
                tmp_files = glob.glob(os.path.join(sdir, "*", ".session.idb.*.tmp"))
                await asyncio.gather(*tasks, return_exceptions=True)
                await asyncio.gather(*(w.c.close() for w in workers), return_exceptions=True)
                return tmp_files
            tmp_files = asyncio.run(go())
            out["kills"] += 1
            out["tmp_files_at_kill"] += len(tmp_files)
            on_disk = {}
            for w in workers:
                storages[w.index].update(w.c.storage)
                path = os.path.join(session_dir(sdir, w.c.token()), "session.idb")
                try:
                    on_disk[w.index] = Session.load(path)
                except Exception:
                    out["unreadable"] += 1
                    continue
                names = {it.name for it in on_disk[w.index].items()}
                out["lost_seen_actions"] += len(set(w.renamed) - names)
            # restart, reconnect every browser with its token, compare
            server = ServerProcess(sdir, log_path=os.path.join(tmp, f"server{r}b.log"))

            async def back():
                for w in workers:
                    c = SimClient(server.url, name=w.c.name, storage=storages[w.index])
                    await c.connect(timeout=30.0)
                    await c.close()
                    after = Session.load(os.path.join(session_dir(sdir, c.token()), "session.idb"))
                    out["sessions_checked"] += 1
                    out["restored_equal"] += int(c.token() == w.c.token() and after == on_disk.get(w.index))
            try:
                asyncio.run(back())
            finally:
                server.stop()
            log(f"round {r + 1}: killed after {[w.done_actions for w in workers]} iterations, "
                f"{len(tmp_files)} autosave(s) being written at the kill")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--clients", type=int, default=40)
    p.add_argument("--actions", type=int, default=3, help="loop iterations per client")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for one action's result")
    p.add_argument("--rounds", type=int, default=1, help="run the clients this many times (memory after each)")
    p.add_argument("--think", type=float, default=0.0,
                   help="mean pause before each action, s (0: every client clicks as fast as the server answers)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="the server's --workers (default: its own, one per core; 0: engine work in the server)")
    p.add_argument("--profile", default=None, metavar="DIR",
                   help="sample the server with py-spy in the connect and action phases (first round); "
                        "collapsed stacks to DIR, top functions printed")
    p.add_argument("--crash", type=int, default=0, metavar="N",
                   help="instead: kill (SIGKILL) and restart the server N times while --clients work")
    args = p.parse_args(argv)
    import tempfile

    if args.crash:
        res = crash_rounds(args.crash, n_clients=args.clients)
        print("crash test:", ", ".join(f"{k} {v}" for k, v in res.items()))
        ok = res["unreadable"] == 0 and res["lost_seen_actions"] == 0 and res["restored_equal"] == res["sessions_checked"]
        return 0 if ok else 1

    with tempfile.TemporaryDirectory(prefix="identboard-load-") as tmp:
        sdir = os.path.join(tmp, "sessions")
        extra = () if args.workers is None else ("--workers", str(args.workers))
        server = ServerProcess(sdir, log_path=os.path.join(tmp, "server.log"), args=extra)
        rounds = []
        try:
            settle(server)    # the pool's workers import the engines at start: not counted below

            async def warm_up():
                # one tab's iteration first: the one-time costs (imports, shared assets, the worker
                # pool's start at the first action) are not counted in the CPU or latency figures
                w = Worker(server.url, 10_000, 1, timeout=max(args.timeout, 120.0))
                await w.run()
                await w.c.close()
            asyncio.run(warm_up())
            settle(server)
            rss0, threads0 = server.rss_mb(), server.threads()
            for _ in range(args.rounds):
                # CPU per connect: the clients connect and leave, nothing else (then per action: the rest)
                profiling = args.profile is not None and not rounds
                if profiling:
                    os.makedirs(args.profile, exist_ok=True)
                    sampler = Sampler(server.proc.pid, os.path.join(args.profile, "connect.txt"))
                cpu0 = server.cpu_ms()

                async def connect_only():
                    ws = [SimClient(server.url, name=f"probe{k}") for k in range(args.clients)]
                    await asyncio.gather(*(w.connect(args.timeout) for w in ws))
                    await close_all_clients(ws)
                asyncio.run(connect_only())
                time.sleep(1.0)
                cpu1 = server.cpu_ms()
                if profiling:
                    sampler.stop()
                    sampler = Sampler(server.proc.pid, os.path.join(args.profile, "actions.txt"))
                t0 = time.perf_counter()

                async def go():
                    ws = await drive(server.url, args.clients, args.actions, timeout=args.timeout, think=args.think)
                    rss_peak = server.rss_mb(), server.threads()
                    await close_all(ws)
                    return ws, rss_peak
                workers, (rss1, threads1) = asyncio.run(go())
                wall = time.perf_counter() - t0
                time.sleep(2.0)
                cpu2 = server.cpu_ms()
                if profiling:
                    sampler.stop()
                rounds.append((workers, wall, rss1, server.rss_mb(), (cpu0, cpu1, cpu2), threads1))
        finally:
            log = server.log()
            server.stop()
        for r, (workers, wall, rss1, rss2, cpu, threads1) in enumerate(rounds):
            errors = [e for w in workers for e in w.errors]
            print(f"identboard load, round {r + 1}: {args.clients} clients x {args.actions} iterations, "
                  f"think {args.think:g} s, wall {wall:.1f} s")
            print(f"{'action':<10} {'n':>5} {'p50 ms':>9} {'p90 ms':>9} {'p99 ms':>9}")
            for k in ("connect", "select", "drop", "identify", "rename", "view"):
                xs = [x for w in workers for x in w.latency[k]]
                p50, p90, p99 = percentiles(xs)
                print(f"{k:<10} {len(xs):>5} {p50:>9.0f} {p90:>9.0f} {p99:>9.0f}")
            done = sum(w.done_actions for w in workers)
            print(f"iterations completed {done}/{args.clients * args.actions}, errors {len(errors)}")
            for e in errors[:10]:
                print("  ", e)
            print(f"server RSS: at start {rss0:.0f} MB, with clients {rss1:.0f} MB, after they left {rss2:.0f} MB; "
                  f"per client {(rss1 - rss0) / max(args.clients, 1):.1f} MB; threads {threads0} at start, "
                  f"{threads1} with clients")
            print(cpu_table(cpu, args.clients, [len(w.latency[k]) for w in workers
                                                for k in ("select", "drop", "identify", "rename", "view")]))
        if args.profile is not None and rounds:
            workers = rounds[0][0]
            n_act = sum(len(w.latency[k]) for w in workers for k in ("select", "drop", "identify", "rename", "view"))
            print(f"profile per connect (web process, py-spy):")
            print(profile_table(os.path.join(args.profile, "connect.txt"), args.clients))
            print(f"profile per action (web process, py-spy; the drive's {args.clients} connects included):")
            print(profile_table(os.path.join(args.profile, "actions.txt"), n_act))
        print(f"server tracebacks in log: {log.count('Traceback')}")
        return 0 if not any(w.errors for ws, *_ in rounds for w in ws) else 1


if __name__ == "__main__":
    sys.exit(main())
