"""Crash without loss: the server is killed (SIGKILL) while simulated browsers work and their
sessions are being autosaved, restarted on the same sessions directory, and every tab comes
back with its token to its last autosaved state: every autosave loads, nothing is corrupted,
and at most the action in flight when the server died is missing."""
import asyncio
import glob
import os
import re
import time

import numpy as np
import pytest

pytest.importorskip("websockets")
# the module's tests share one server run (module fixture): under pytest-xdist they stay on one
# worker, so the run happens once
pytestmark = pytest.mark.xdist_group("crash")
from bench.load import DATA_NAME, ServerProcess, SimClient, Worker, session_dir, shows  # noqa: E402
from boards.session import Session  # noqa: E402

N_CLIENTS = 4
#: autosaves are written in the background (boards.autosave): a change seen on screen is on disk
#: once the write that followed it returned — milliseconds for these sessions; this bound (s) is
#: generous for a loaded 2-core machine
SAFE_AFTER = 0.5
OWN = re.compile(r"^c(\d+)-m(\d+)$")


@pytest.fixture(scope="module")
def crashed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("crash")
    sdir = str(tmp / "sessions")
    rng = np.random.default_rng(7)
    server = ServerProcess(sdir, log_path=str(tmp / "server1.log"))
    workers = [Worker(server.url, k, n_actions=50, timeout=30.0) for k in range(N_CLIENTS)]
    killed = {}

    async def go():
        loop = asyncio.get_running_loop()
        tasks = [asyncio.create_task(w.run()) for w in workers]
        # let every client finish an iteration, then kill at a random moment of the work
        while min(w.done_actions for w in workers) < 1:
            if all(t.done() for t in tasks):
                break
            await asyncio.sleep(0.05)
        await asyncio.sleep(float(rng.uniform(0.1, 0.8)))
        killed["progress"] = [(len(w.latency["identify"]), list(w.renamed)) for w in workers]
        killed["t"] = time.monotonic()
        await loop.run_in_executor(None, server.kill)  # SIGKILL
        killed["tmp_files"] = glob.glob(os.path.join(sdir, "*", ".session.idb.*.tmp"))
        await asyncio.gather(*tasks, return_exceptions=True)
        await asyncio.gather(*(w.c.close() for w in workers), return_exceptions=True)
    asyncio.run(go())
    assert server.proc.returncode == -9
    # the state on disk at the moment of the kill, per client
    on_disk = {}
    for w in workers:
        tok = w.c.token()
        on_disk[w.index] = Session.load(os.path.join(session_dir(sdir, tok), "session.idb"))
    return workers, sdir, tmp, killed, on_disk


def test_the_clients_were_working_when_the_server_was_killed(crashed):
    workers, _sdir, _tmp, killed, _on_disk = crashed
    why = [(w.c.name, n, w.done_actions, w.errors[:2]) for w, (n, _) in zip(workers, killed["progress"])]
    assert all(n >= 1 for n, _ in killed["progress"]), why
    # the kill interrupted every client's loop (none finished its 50 iterations)
    assert all(w.done_actions < 50 for w in workers), why


def test_every_autosave_loads_and_holds_everything_the_client_saw(crashed):
    workers, sdir, _tmp, killed, on_disk = crashed
    demo_models = len(Session.demo().boards["model"].items)
    assert len(os.listdir(sdir)) == N_CLIENTS
    for w, (n_identified, renamed) in zip(workers, killed["progress"]):
        s = on_disk[w.index]
        models = [it.name for it in s.boards["model"].items]
        # every rename the client had seen on screen in time for its write is on disk
        safe = killed["t"] - SAFE_AFTER
        assert {n for n, t in zip(w.renamed, w.renamed_at) if t < safe} <= set(models), w.c.name
        assert {n for n in models if OWN.match(n)} <= {f"{w.c.name}-m{i}" for i in range(50)}
        # every identification seen in time is on disk; at most the one in flight is extra
        n_ident = len(w.latency["identify"])
        n_safe = sum(t < safe for t in w.identified_at)
        assert n_safe <= len(models) - demo_models <= n_ident + 1, w.c.name


def test_restart_restores_every_tab_with_its_token(crashed):
    workers, sdir, tmp, _killed, on_disk = crashed
    server = ServerProcess(sdir, log_path=str(tmp / "server2.log"))

    async def go():
        out = {}
        for w in workers:  # the same tab (its sessionStorage holds the token) reconnects
            c = SimClient(server.url, name=w.c.name, storage=w.c.storage, session_storage=w.c.session_storage)
            await c.connect(timeout=30.0)
            await c.wait(lambda: DATA_NAME in c.items().values() or not on_disk[w.index].boards["data"].items, 30)
            out[w.index] = (c.status(), sorted(c.items().values()), c.token())
            await c.close()
        # a browser without a token (or with a made-up one) gets a new session, nobody else's
        for storage in ({}, {"identboard.tokens": '["' + "x" * 32 + '"]'}):
            c = SimClient(server.url, name="stranger", storage=storage)
            await c.connect(timeout=30.0)
            out[("stranger", len(storage))] = (c.status(), c.token())
            await c.close()
        return out
    try:
        seen = asyncio.run(go())
    finally:
        server.stop()
    for w in workers:
        status, labels, token = seen[w.index]
        assert "session restored" in status, w.c.name
        assert token == w.c.token()
        before = on_disk[w.index]
        names = sorted(it.name for it in before.items())
        assert len(labels) == len(names), w.c.name
        for label in labels:   # every label shows one item's name (whole, or cut with "…" by the desk)
            match = next((n for n in names if shows(label, n)), None)
            assert match is not None, (w.c.name, label)
            names.remove(match)
        after = Session.load(os.path.join(session_dir(sdir, token), "session.idb"))
        assert after == before, w.c.name   # reopened to exactly its last autosaved state
    for key in (("stranger", 0), ("stranger", 1)):
        status, token = seen[key]
        assert "new session" in status
        assert token not in {w.c.token() for w in workers}
    assert not glob.glob(os.path.join(sdir, "*", "session.damaged.*"))
    assert not glob.glob(os.path.join(sdir, "*", ".session.idb.*.tmp"))  # cleaned on restore
