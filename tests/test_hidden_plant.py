"""Hidden plants (issue 28): students run experiments on a plant whose model never leaves the server.

A session gets a hidden plant with distinctive coefficients; experiments run on it, a model is
identified from the data, and every way out of the server is searched for the coefficients — as
printed floats at several precisions and as raw float64 bytes (little- and big-endian), inside
zip archives and base64 blobs too: the downloaded session file, the script and its npz, every
item's info, icon and exports (THETA included), the log, the predictions and the refusals, and
every websocket frame the app sends to a browser (a real server, a simulated browser).
The search itself is checked: the server-side session file holds the coefficients and is found.
"""
from __future__ import annotations

import base64
import binascii
import io
import re
import zipfile
import zlib

import numpy as np
import pytest

from boards.session import Session
from engines.data import DataError
from engines.estimate import ARX
from engines.lti import tf_q

B = (0.0, 0.73819, 0.26417)
A = (1.0, -1.31477, 0.58213)
NOISE_C = (1.0, 0.41937)
SECRETS = [0.73819, 0.26417, -1.31477, 0.58213, 0.41937]
PRBS = {"kind": "prbs", "n_bits": 7, "amplitude": 0.5}


def _needles():
    out = []
    for c in SECRETS:
        for v in (c, -c):
            for fmt in ("{!r}", "{:.5g}", "{:.6g}", "{:.8g}", "{:.12g}", "{:.5f}"):
                out.append(fmt.format(v).encode())
            out.append(np.float64(v).tobytes())
            out.append(np.array(v, ">f8").tobytes())
    return sorted(set(out))


NEEDLES = _needles()


def _expand(blob: bytes, depth: int = 0) -> list[bytes]:
    """The bytes and what is inside them: zip members, zlib streams, base64 blocks (recursively)."""
    out = [blob]
    if depth > 3:
        return out
    if blob[:2] == b"PK":
        try:
            with zipfile.ZipFile(io.BytesIO(blob)) as zf:
                for nm in zf.namelist():
                    out += _expand(zf.read(nm), depth + 1)
        except zipfile.BadZipFile:
            pass
    for m in re.finditer(rb"[A-Za-z0-9+/=\s]{400,}", blob):
        try:
            raw = base64.b64decode(b"".join(m.group().split()), validate=True)
        except (binascii.Error, ValueError):
            continue
        out += _expand(raw, depth + 1)
    return out


def leaks(blob: bytes | str) -> list[bytes]:
    data = blob.encode() if isinstance(blob, str) else bytes(blob)
    return sorted({n for part in _expand(data) for n in NEEDLES if n in part})


@pytest.fixture(scope="module")
def lab():
    s = Session.demo()
    plant = tf_q(B, A, 0.01)
    hid = s.add_hidden_plant(plant, noise=(0.05, tf_q(NOISE_C, [1.0], 0.01)), name="exercise 1")
    pi = s.controllers.by_name("PI controller").id
    d1 = s.run_experiment(hid, pi, PRBS, N=1500, seed=3)
    d2 = s.run_experiment(hid, None, {"kind": "multisine", "period": 256, "band": [1.0, 150.0],
                                      "amplitude": 0.8, "u_limit": 0.7}, N=2000, seed=4)
    m = s.identify_open_loop(ARX(2, 2, 1), data_id=d2.id)
    return s, hid, pi, d1, d2, m


def test_the_search_finds_the_coefficients_where_they_are(lab):
    s, *_ = lab
    # the server-side session file keeps the exercise (autosave, restart): the search must see it
    found = leaks(s.to_bytes())
    assert np.float64(0.73819).tobytes() in found
    assert leaks(repr(np.array(SECRETS))) and leaks(f"{-1.31477:.6g}")
    assert not leaks(b"nothing here 0.7 1.3")


def test_experiments_run_and_are_labelled(lab):
    s, hid, pi, d1, d2, m = lab
    assert s.hidden_plant_names() == {hid: "exercise 1"}
    assert d1.data.N == 1500 and d1.data.r1 is not None and d2.data.N == 2000
    assert "hidden plant 'exercise 1'" in d1.origin and "seed 3" in d1.origin and "prbs" in d1.origin
    assert "predicted" in d1.origin and "band of |G|" in d1.origin
    assert np.max(np.abs(d2.data.u)) <= 0.7 * 1.2   # the u limit holds for the excitation's part
    assert m.estimate.parameters.size == 4


def test_nothing_leaves_the_server(lab, tmp_path):
    s, hid, pi, d1, d2, m = lab
    outputs: dict[str, bytes | str] = {"download": s.to_bytes(public=True), "script": s.to_script(),
                                       "log": "\n".join(s.log), "repr": repr(s) + repr(s.hidden_plants),
                                       "journal": repr(s.journal), "plants": repr(s.experiment_plants())}
    for p in s.to_script(tmp_path / "lab.py"):
        outputs[p.name] = p.read_bytes()
    assert (tmp_path / "lab.npz").is_file()   # the experiments' data travel in the npz
    for it in s.items():
        outputs[f"info {it.name}"] = it.info()
        outputs[f"icon {it.name}"] = it.icon_png()
        for fmt in ("mat", "npz", "csv") + (("theta", "theta_txt") if it.kind == "model" else ()):
            try:
                outputs[f"{fmt} {it.name}"] = s.export_item(it.id, fmt)[1]
            except DataError:
                pass
    assert "theta m" not in outputs and any(k.startswith("theta ") for k in outputs)
    pred = s.predict_experiment(hid, pi, PRBS, N=1000)
    assert pred.hidden and pred.band is None and pred.std is None and pred.relative_band.size == 100
    outputs["prediction"] = repr(pred) + pred.summary()
    outputs["prediction arrays"] = pred.relative_band.tobytes() + pred.omega.tobytes()
    with pytest.raises(DataError) as err:   # a refusal that would print the closed-loop poles
        s.run_experiment(hid, s.import_lti("[50 0; 1 -1]", kind="controller", Ts=0.01, name="too hot").id, PRBS)
    outputs["refusal"] = str(err.value)
    assert "hidden plant 'exercise 1'" in str(err.value)
    bad = {k: leaks(v) for k, v in outputs.items()}
    assert not {k: v for k, v in bad.items() if v}


def test_the_script_records_the_data_not_the_plant(lab, tmp_path):
    s, hid, pi, d1, d2, m = lab
    ops = [e.op for e in s.journal]
    assert "add_hidden_plant" not in ops and "run_experiment" not in ops[-3:]
    path = tmp_path / "replay.py"
    s.to_script(path)
    import runpy

    ns = runpy.run_path(str(path))
    r = ns["s"]
    assert not r.hidden_plants
    got = r.data.by_name(d1.name)
    np.testing.assert_array_equal(got.data.y, d1.data.y)
    assert np.allclose(r.models.by_name(m.name).estimate.parameters, m.estimate.parameters)


def test_session_files_keep_the_plant_on_the_server_and_withhold_it_in_downloads(lab):
    s, hid, pi, d1, *_ = lab
    back = Session.from_bytes(s.to_bytes())
    assert back.hidden_plants[hid].name == "exercise 1"
    np.testing.assert_array_equal(back.hidden_plants[hid].model.num[0][0], s.hidden_plants[hid].model.num[0][0])
    with zipfile.ZipFile(io.BytesIO(s.to_bytes(public=True))) as zf:
        doc = zf.read("session.json").decode()
    assert '"hidden": true' in doc and '"withheld": true' in doc
    assert not Session.from_bytes(s.to_bytes(public=True)).hidden_plants
    # an experiment on the restored plant gives the same data (same seed)
    d = back.run_experiment(hid, pi, PRBS, N=1500, seed=3)
    np.testing.assert_array_equal(d.data.y, d1.data.y)


def test_hidden_plant_input_is_checked():
    s = Session()
    with pytest.raises(DataError, match="model"):
        s.add_hidden_plant("not a model")
    with pytest.raises(DataError, match="strictly proper"):
        s.add_hidden_plant(tf_q([1.0, 0.5], [1.0, -0.5], 0.1))
    hid = s.add_hidden_plant(tf_q([0, 0.5], [1.0, -0.5], 0.1), noise=0.1)
    with pytest.raises(DataError, match="part of the exercise"):
        s.run_experiment(hid, None, PRBS, noise=0.2)
    with pytest.raises(DataError, match="named"):
        s.add_hidden_plant(tf_q([0, 0.5], [1.0, -0.5], 0.1), name="hidden plant 1")
    s.undo()   # adding a hidden plant is one undoable step
    assert not s.hidden_plants


# -- what a browser receives: a real server, a simulated browser, every frame searched ---------------------
def _markdown(c, start):
    return [str(g["props"].get("_markdown", g["props"].get("markdown", ""))) for _u, g in c.gui.items()
            if g["type"] == "GuiMarkdownMessage"
            and str(g["props"].get("_markdown", g["props"].get("markdown", ""))).startswith(start)]


def _pick(options, prefix):
    found = [o for o in options if str(o).startswith(prefix)]
    assert found, f"no option {prefix!r} in {options}"
    return found[0]


def _downloads_complete(inner_frames):
    """Names of the files whose download (start and every part) is in ``inner_frames`` (the
    decompressed msgpack of server frames)."""
    import msgspec

    starts, parts = {}, {}
    for raw in inner_frames:
        for m in msgspec.msgpack.decode(raw)["messages"]:
            if m.get("type") == "FileTransferStartDownload":
                starts[m["transfer_uuid"]] = m
            elif m.get("type") == "FileTransferPart":
                parts.setdefault(m["transfer_uuid"], set()).add(m["part_index"])
    return {m["filename"] for t, m in starts.items() if len(parts.get(t, ())) == m["part_count"]}


@pytest.mark.app   # a real server and websocket client (not in --quick)
def test_no_websocket_message_holds_the_plant(tmp_path, monkeypatch):
    pytest.importorskip("websockets")
    import asyncio

    import viser
    import zstandard

    import bench.load as load
    from app.server import IdentboardApp

    teacher = Session.demo()
    teacher.add_hidden_plant(tf_q(B, A, 0.01), noise=(0.05, tf_q(NOISE_C, [1.0], 0.01)), name="exercise 1")
    path = tmp_path / "exercise.idb"
    teacher.save(path)
    assert leaks(path.read_bytes())   # the teacher's file, on the server, holds the plant

    frames: list[bytes] = []
    decode = load.decode_frame

    def recording(raw):
        n_inner, n_comp = int.from_bytes(raw[0:8], "little"), int.from_bytes(raw[8:16], "little")
        frames.append(zstandard.ZstdDecompressor().decompress(raw[16:16 + n_comp], max_output_size=n_inner))
        frames.append(bytes(raw[16 + n_comp:]))   # binary buffers after the messages
        return decode(raw)
    monkeypatch.setattr(load, "decode_frame", recording)
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = IdentboardApp(srv, session_file=str(path), sessions_dir=str(tmp_path / "sessions"))
    seen = {}

    async def go():
        c = load.SimClient(f"ws://127.0.0.1:{srv.get_port()}")
        await c.connect()
        try:
            await c.wait(lambda: "PI loop" in c.items().values())
            await c.click_button(c.widget("GuiButtonMessage", "experiment: design, predict, run"))
            await c.wait(lambda: c.widgets("GuiButtonMessage", "run the experiment") and _markdown(c, "**predicted**"),
                         120)
            plant = c.widget(None, "plant", exact=True)
            await c.set_value(plant, _pick(c.gui[plant]["props"]["options"], "hidden:"))
            ctrl = c.widget(None, "controller in the loop", exact=True)
            await c.set_value(ctrl, _pick(c.gui[ctrl]["props"]["options"], "PI controller"))
            await c.wait(lambda: any("indirect" in m for m in _markdown(c, "**predicted**")), 120)
            n = len(c.items())
            await c.click_button(c.widget("GuiButtonMessage", "run the experiment"))
            await c.wait(lambda: len(c.items()) == n + 1 and _markdown(c, "**experiment on exercise 1"), 120)
            new = [i for i, t in c.items().items() if t.startswith("experiment on")]
            assert new, list(c.items().values())
            new = new[0]
            await c.click_node(f"/desk/items/{new}/icon")      # its info in the side panel
            await c.wait(lambda: any("samples: 1000" in m for m in _markdown(c, "")), 60)
            k = len(frames)
            await c.click_button(c.widget("GuiButtonMessage", "download session file"))
            await c.click_button(c.widget("GuiButtonMessage", "session as Python script"))
            # wait for both files, every part (not a frame count: the two downloads may share a
            # frame, and no other traffic is due after them since the app has no timers)
            want = {"identboard-session.idb", "identboard-session.py"}
            await c.wait(lambda: _downloads_complete(frames[k::2]) >= want, 30)
            ui = next(iter(app.clients.values()))
            seen["download"] = ui.actions.session_bytes()
            seen["hidden"] = dict(ui.session.hidden_plants)
        finally:
            await c.close()
    try:
        asyncio.run(go())
    finally:
        srv.stop()
    assert len(seen["hidden"]) == 1     # the plant was there all along, on the server
    assert not leaks(seen["download"])
    bad = {i: leaks(f) for i, f in enumerate(frames) if f}
    # the search covered the whole session's traffic: the two downloads (waited for above) and the
    # panel's prediction text; the number of frames depends on how the server batches messages
    assert any(b"predicted" in f for f in frames) and not {i: v for i, v in bad.items() if v}
