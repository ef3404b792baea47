"""App-level tests (stand-in viser client) of the order-scan panels, bands and residual view, --dask."""
import pytest

from app.scan_controls import parse_range
from engines.data import DataError
from tests.test_app import FakeGui, _by_name, _gate, _shown


@pytest.fixture
def mock_ui():
    """A ClientUI on a stand-in viser client (tests/test_app.py's FakeGui) with the demo session."""
    from unittest.mock import MagicMock

    from app.client import ClientUI
    from boards.session import Session

    ui = ClientUI(MagicMock(client_id=11, gui=FakeGui()), Session.demo())
    yield ui
    ui.close()


def test_parse_range():
    assert parse_range("na", "1:5") == range(1, 6)
    assert parse_range("na", " 2:10:4 ") == range(2, 11, 4)
    assert parse_range("nk", "3") == 3 and parse_range("nb", "1,2,4") == [1, 2, 4]
    for bad in ("", "a", "1:", "1:5:0", "1:2:3:4"):
        with pytest.raises(DataError, match="range must look like"):
            parse_range("na", bad)


def _wait(ui):
    """Wait until the client's worker has run everything queued so far."""
    ui.run(lambda: None).result(timeout=120)


def test_open_loop_panel_split_scan_keep_and_residual_view(mock_ui):
    ui = mock_ui
    s = ui.session
    p = ui.open_tool("openloop")
    assert p.data.value.startswith("maglev experiment")
    p.data.value = next(o for o in p.data.options if o.startswith("PI loop"))
    p._split()
    _wait(ui)
    est = _by_name(s, "data", "PI loop (estimation)")
    assert s.slots["validation_data"] == _by_name(s, "data", "PI loop (validation)").id
    p.refresh()
    assert p.data.value.startswith("PI loop (estimation)") and p.validation.value.startswith("PI loop (validation)")
    c = p.controls
    c.family.value = "ARX"
    c.visibility()
    assert c.ranges["na"].visible and not c.ranges["nf"].visible
    c.ranges["na"].value, c.ranges["nb"].value, c.ranges["nk"].value = "1:3", "1:3", "1"
    c.criterion.value = "validation"
    c.start()
    _wait(ui)
    assert c.scan is not None and c.scan.meta["data_id"] == est.id and _shown(p, "scan")
    assert "★" in c.table.content and c.row.value == c.scan.best_index
    n = len(s.boards["model"].items)
    c.keep()
    _wait(ui)
    _wait(ui)  # the residual test queued by the keep
    assert len(s.boards["model"].items) == n + 1 and _shown(p, "resid")


def test_scan_cancel_from_another_thread(mock_ui):
    ui = mock_ui
    p = ui.open_tool("openloop")
    c = p.controls
    c.family.value, c.criterion.value = "OE", "mdl"
    c.ranges["nb"].value, c.ranges["nf"].value, c.ranges["nk"].value = "1:4", "1:4", "1"
    gate = _gate(ui)   # the worker is busy: the scan waits in the queue
    c.start()
    c.cancel()         # the cancel button (viser's callback thread) while the scan is queued / running
    gate.set()
    _wait(ui)
    assert c.scan is not None and c.scan.cancelled and "cancelled" in c.table.content
    assert sum(r["error"] == "cancelled" for r in c.scan.table) >= 1


def test_closid_panel_scan_of_the_object(mock_ui):
    ui = mock_ui
    p = ui.open_tool("closid")
    p.data.value = next(o for o in p.data.options if o.startswith("PI loop"))
    p.controller.value = next(o for o in p.controller.options if o.startswith("PI controller"))
    sc = p.scan_controls
    sc.ranges["na"].value, sc.ranges["nb"].value, sc.ranges["nk"].value = "1:4", "1:4", "1"
    sc.start()
    _wait(ui)
    assert sc.scan is not None and sc.scan.meta["method"] == "indirect" and _shown(p, "object_scan")
    n = len(ui.session.boards["model"].items)
    sc.keep()
    _wait(ui)
    assert len(ui.session.boards["model"].items) == n + 1
    assert ui.session.boards["model"].items[-1].estimate.method == "closid.indirect"
    assert "is on the model board" in p.result.content


def test_evaluation_bands_and_residual_view(mock_ui):
    ui = mock_ui
    a = ui.actions
    from engines.estimate import OE
    m = ui.session.identify_open_loop(OE(2, 2, 1), data_id=_by_name(ui.session, "data", "PI loop").id, name="oe")
    a.select(m.id, add=False)
    for k in ("bode", "pz", "resid", "compare"):
        ui.sidebar.checks[k].value = True
    ui.session.set_slot("working_data", _by_name(ui.session, "data", "PI loop").id)
    p = ui.open_tool("evaluate")
    p.bands.value = True
    p.draw(True)
    assert _shown(p, "resid")
    assert any((t.name or "").startswith("oe: fit") for t in p.plots["compare"].figure.data)
    names = [t.name for t in p.plots["bode"].figure.data]
    assert "oe bounds" in names
    assert any("regions" in (t.name or "") for t in p.plots["pz"].figure.data)
    p.bands.value = False
    p.draw(True)
    assert "oe bounds" not in [t.name for t in p.plots["bode"].figure.data]


def test_cli_dask_option_and_dead_scheduler(tmp_path):
    pytest.importorskip("distributed")
    from app.__main__ import build_parser
    from app.server import serve
    from engines.estimate import select as select
    assert build_parser().parse_args([]).dask is None
    assert build_parser().parse_args(["--dask", "tcp://h:8786"]).dask == "tcp://h:8786"
    old = select.DASK_TIMEOUT
    select.DASK_TIMEOUT = 1.0
    try:
        assert serve(port=0, sessions_dir=str(tmp_path), block=False, dask="tcp://127.0.0.1:9") == 2
    finally:
        select.DASK_TIMEOUT = old


def test_app_scans_run_on_the_dask_scheduler(tmp_path):
    distributed = pytest.importorskip("distributed")
    from app.server import serve

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        server, app = serve(port=0, sessions_dir=str(tmp_path), block=False, dask=cluster.scheduler_address)
        try:
            ex = app.batch()
            assert type(ex).__module__.startswith("distributed") and "Dask" in app.batch.describe()
            from boards.session import Session
            s = Session.demo()
            sc = s.scan_orders("ARX", na=range(1, 3), nb=range(1, 3), nk=1, executor=ex)
            ref = s.scan_orders("ARX", na=range(1, 3), nb=range(1, 3), nk=1)
            assert sc.table == ref.table
        finally:
            server.stop()
            app.batch.shutdown()


def test_local_batch_is_a_process_pool():
    from concurrent.futures import ProcessPoolExecutor

    from app.batch import Batch
    b = Batch()
    try:
        assert isinstance(b(), ProcessPoolExecutor) and b() is b()
    finally:
        b.shutdown()
