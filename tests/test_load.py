"""Concurrency: 8 simulated browsers work at once on one server over viser's websocket
(bench/load.py speaks the browser's protocol). No errors, no cross-talk between sessions: each
tab's session, on screen and in its autosave, holds its own actions and nobody else's."""
import asyncio
import os
import re

import pytest

pytest.importorskip("websockets")
# the module's tests share one server run (module fixture): under pytest-xdist they stay on one
# worker, so the run happens once
pytestmark = pytest.mark.xdist_group("load")
from bench.load import ServerProcess, close_all, drive, session_dir  # noqa: E402
from boards.session import Session  # noqa: E402

N_CLIENTS = 8
N_ACTIONS = 2
OWN = re.compile(r"^c(\d+)-m(\d+)$")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("load")
    sdir = str(tmp / "sessions")
    server = ServerProcess(sdir, log_path=str(tmp / "server.log"))

    async def go():
        ws = await drive(server.url, N_CLIENTS, N_ACTIONS, timeout=45.0)
        await close_all(ws)
        return ws
    try:
        workers = asyncio.run(go())
    finally:
        server.stop()
    return workers, sdir, server.log()


def test_every_client_finished_without_errors(run):
    workers, _sdir, log = run
    errors = [e for w in workers for e in w.errors]
    assert errors == []
    assert [w.done_actions for w in workers] == [N_ACTIONS] * N_CLIENTS
    for w in workers:
        for k in ("select", "drop", "identify", "rename", "view"):
            assert len(w.latency[k]) == N_ACTIONS, (w.c.name, k)
    assert "Traceback" not in log


def test_each_tab_has_its_own_token_and_session(run):
    workers, sdir, _log = run
    tokens = [w.c.token() for w in workers]
    assert all(t is not None for t in tokens) and len(set(tokens)) == N_CLIENTS
    dirs = sorted(os.listdir(sdir))
    assert len(dirs) == N_CLIENTS
    assert not any(t in d for t in tokens for d in dirs)  # directories are hashes, not tokens


def test_no_cross_talk_on_screen_or_in_the_autosaves(run):
    workers, sdir, _log = run
    demo_models = {it.name for it in Session.demo().boards["model"].items}
    for w in workers:
        mine = set(w.renamed)
        assert len(mine) == N_ACTIONS
        # what the tab shows: its own renamed models, nobody else's
        shown = {t for t in w.c.items().values() if OWN.match(t)}
        assert shown == mine, w.c.name
        # what the server autosaved for this tab's token
        s = Session.load(os.path.join(session_dir(sdir, w.c.token()), "session.idb"))
        names = [it.name for it in s.boards["model"].items]
        assert {n for n in names if OWN.match(n)} == mine, w.c.name
        assert set(names) - mine <= demo_models
        assert len(names) == len(demo_models) + N_ACTIONS
        # the data item kept its name (no rename landed on the wrong item)
        assert "maglev experiment" in [it.name for it in s.boards["data"].items]
        assert s.slots["working_data"] is not None


# -- uploads from anyone in the room: limits, data only, refusals are notifications ---------------
def _red(c, since):
    return [n["props"] for n in c.notifications[since:] if n["props"].get("color") == "red"]


def test_uploads_are_limited_and_parsed_as_data_only(tmp_path):
    import io

    import numpy as np

    sdir = str(tmp_path / "sessions")
    server = ServerProcess(sdir, log_path=str(tmp_path / "server.log"))
    from bench.load import SimClient

    async def go():
        c = SimClient(server.url)
        await c.connect()
        path = os.path.join(session_dir(sdir, c.token()), "session.idb")
        before = Session.load(path)
        btn = c.widget("GuiUploadButtonMessage", "import file")
        results = {}

        async def refused(what, send):
            k = len(c.notifications)
            await send()
            await c.wait(lambda: _red(c, k), 20)
            results[what] = _red(c, k)[0]
            assert Session.load(path) == before, what   # the session is unchanged

        # 1) declared too large: refused at the first message, before the bytes arrive
        big = 60 * 2**20
        await refused("declared", lambda: c.send({
            "type": "FileTransferStartUpload", "source_component_uuid": btn, "transfer_uuid": "t-big",
            "filename": "big.csv", "mime_type": "text/csv", "part_count": big // (512 * 1024), "size_bytes": big}))
        # 2) a client that declares 1 kB and keeps sending: refused once past the limit
        chunk = b"1,2\n" * (128 * 1024)  # 512 kB

        async def liar():
            await c.send({"type": "FileTransferStartUpload", "source_component_uuid": btn, "transfer_uuid": "t-liar",
                          "filename": "small.csv", "mime_type": "text/csv", "part_count": 120, "size_bytes": 1024})
            for i in range(120):
                await c.send({"type": "FileTransferPart", "source_component_uuid": btn, "transfer_uuid": "t-liar",
                              "part_index": i, "content": chunk})
        await refused("liar", liar)
        # 3) a pickled array in an .npz: refused, never unpickled
        buf = io.BytesIO()
        np.savez(buf, y=np.array([{"a": 1}, None], dtype=object), u=np.arange(3.0))
        await refused("pickle", lambda: c.upload(btn, "evil.npz", buf.getvalue()))
        # the import button is made anew after every completed upload (issue 13: the same file again)
        await c.wait(lambda: c.widget("GuiUploadButtonMessage", "import file") != btn, 20)
        btn = c.widget("GuiUploadButtonMessage", "import file")
        # 4) a .mat with a cell array instead of numbers: refused
        import scipy.io as sio

        buf = io.BytesIO()
        sio.savemat(buf, {"u": np.array([["a", "b"]], dtype=object), "y": np.arange(4.0)})
        await refused("mat-cell", lambda: c.upload(btn, "cells.mat", buf.getvalue()))
        await c.wait(lambda: c.widget("GuiUploadButtonMessage", "import file") != btn, 20)
        btn = c.widget("GuiUploadButtonMessage", "import file")
        # 5) a good file still goes in
        n0 = len(c.items())
        t = np.arange(200)
        csv = "t,u,y\n" + "\n".join(f"{0.01 * k:.2f},{np.sin(0.1 * k):.6f},{np.cos(0.1 * k):.6f}" for k in t)
        await c.upload(btn, "good.csv", csv.encode())
        await c.wait(lambda: "good.csv" in (c.status() or ""), 20)
        assert "imported good.csv" in c.status(), (c.status(), c.notifications[-1:])
        await c.wait(lambda: len(c.items()) == n0 + 1, 20)
        token = c.token()
        await c.close()
        return results, token
    try:
        results, token = asyncio.run(go())
    finally:
        server.stop()
    assert "at most 50 MB" in results["declared"]["body"]
    assert "at most 50 MB" in results["liar"]["body"]
    assert "pickle" in results["pickle"]["body"] or "object" in results["pickle"]["body"]
    assert "numeric" in results["mat-cell"]["body"]
    log = server.log()
    assert token not in log and "Traceback" not in log   # tokens are never logged
