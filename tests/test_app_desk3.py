"""Issue 30 (the desk, third pass): the weight editor's band, the FREQID dialog and weight, the
ORTTOOL initial-condition indices and the smaller items, on a stand-in viser client
(tests/test_app.py's FakeGui) with the demo session."""
import numpy as np
import pytest

from engines.data import DataError, FreqData
from tests.test_app import FakeGui


@pytest.fixture
def mock_ui():
    from unittest.mock import MagicMock

    from app.client import ClientUI
    from boards.session import Session

    ui = ClientUI(MagicMock(client_id=13, gui=FakeGui()), Session.demo())
    yield ui
    ui.close()


# -- item 2: the weight editor's band ----------------------------------------------------------------
def test_weight_band_is_drawn_at_the_fields_omega(mock_ui):
    p = mock_ui.open_tool("freqid")
    p.wa.value, p.wb.value = 14.05, 140.5
    p._edit_weight("load")
    fig = p.plots["weight"].figure
    assert fig.layout.xaxis.type == "log"
    # plotly places a shape on a log axis in data units (ω), an annotation in log10(ω)
    rects = [s for s in fig.layout.shapes if s.type == "rect"]
    assert len(rects) == 1 and (rects[0].x0, rects[0].x1) == (14.05, 140.5)
    assert sorted(s.x0 for s in fig.layout.shapes if s.type == "line") == [14.05, 140.5]
    label = [a for a in fig.layout.annotations if a.text == "interval 1"]
    assert len(label) == 1 and 10 ** label[0].x == pytest.approx(14.05)


# -- item 8: the FREQID panel's defaults ---------------------------------------------------------------
def test_default_shape_omega_lies_inside_the_default_interval(mock_ui):
    p = mock_ui.open_tool("freqid")
    assert p.wa.value < p.wdrag.value < p.wb.value
    p._edit_weight("shape")   # the first click on *shape* works
    assert p.weight.value == "advanced" and p.weight_fd is not None


def test_freqid_dialog_does_not_prefill_the_previous_description(mock_ui):
    p = mock_ui.open_tool("freqid")
    runs = []
    mock_ui.run = lambda fn, *a, **k: runs.append((fn, a, k))
    confirm = p._model_dialog(p.chosen(p.data), 4, 2, "ls", p.options())
    p.desc.value = "four poles, first try"
    confirm()
    assert runs[-1][2]["description"] == "four poles, first try"
    p._model_dialog(p.chosen(p.data), 6, 2, "ls", p.options())
    assert p.desc.value == ""


def _second_frf(ui):
    """A second frequency response on other frequencies than the demo's, on the board."""
    fd0 = ui.session.frequency.items[0].data
    omega = np.logspace(np.log10(fd0.omega.min()), np.log10(fd0.omega.max()), fd0.K // 2)
    H = 1.0 / (1j * omega + 1.0)
    return ui.actions.add_weight(FreqData(omega, H, name="other frf"), name="other frf")


def test_advanced_weight_of_one_frf_is_not_kept_for_the_next(mock_ui):
    p = mock_ui.open_tool("freqid")
    p._edit_weight("load")
    p._edit_weight("smooth")
    assert p.weight.value == "advanced"
    other = _second_frf(mock_ui)
    p.data.value = next(o for o in p.data.options if o.startswith("other frf"))
    p.refresh()
    assert p.weight_fd is None and p.weight.value == "inverse"
    assert p.options(p.chosen(p.data))["weight"] == "inverse"
    assert other.id == p.chosen(p.data)


def test_advanced_weight_on_other_frequencies_is_refused_before_the_dialog(mock_ui):
    p = mock_ui.open_tool("freqid")
    fid = p.chosen(p.data)
    p._edit_weight("load")
    p._edit_weight("smooth")
    other = _second_frf(mock_ui)
    p.weight_fd = other.data   # a weight on another grid, e.g. chosen as the "weight item"
    with pytest.raises(DataError, match="advanced weighting: the weight has .* frequencies"):
        p.options(fid)
    dialogs = []
    p._model_dialog = lambda *a: dialogs.append(a)
    errors = []
    mock_ui.fault = lambda e, title="", **k: errors.append(str(e))
    p._run()
    assert not dialogs and errors and "load a weight made for this data" in errors[0]


# -- item 7: initial-condition indices read from 1 ----------------------------------------------------
def test_initial_conditions_are_numbered_from_1_where_the_user_reads_them(mock_ui):
    p = mock_ui.open_tool("orttool")
    p.src.value = "Laguerre"
    p.n.value = 4
    p._ic_test()
    # the plot numbers the conditions from 1 (its bars' x) ...
    assert list(p.plots["ic"].figure.data[0].x)[0] == 1
    p.ic.value, p.ic_idx.value = "chosen", "1, 3, 4"
    assert p.ic_option() == [0, 2, 3]   # the engine's indices
    item = mock_ui.actions.orttool(data_id=p.chosen(p.data), poles=p.basis_poles(), n=4,
                                   initial_conditions=p.ic_option())
    # ... the model information as the field ...
    info = item.info()
    assert "initial conditions (numbered from 1) = [1, 3, 4]" in info
    assert "initial_conditions = [0, 2, 3]" not in info
    # ... and the script keeps the engine's indices, saying so
    script = mock_ui.session.to_script()
    lines = script.splitlines()
    k = next(i for i, line in enumerate(lines) if "fit_orttool(" in line)
    assert "initial_conditions=[0, 2, 3]" in lines[k]
    assert lines[k - 1].startswith("# initial_conditions: the engine's indices, from 0") and "1, 3, 4" in lines[k - 1]


# -- item 8: the command line's help names export-script -------------------------------------------------
def test_help_lists_export_script(capsys):
    from app.__main__ import main

    with pytest.raises(SystemExit) as ei:
        main(["--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    assert "identboard export-script SESSION.idb -o FILE.py" in out


def test_readme_says_how_to_open_a_session_file_headless(tmp_path):
    import pathlib
    import re

    from boards import Session

    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    said = re.search(r'`s = Session\.load\("my-session\.idb"\)`', text)
    assert said, "the README names Session.load for an .idb file"
    # what it says works: a saved session opens headless with its boards
    path = tmp_path / "my-session.idb"
    Session.demo().save(path)
    s = Session.load(path)
    assert {"data", "frequency", "controller", "model"} <= set(s.boards)
    assert s.boards["data"].items[0].data.N > 0 and s.boards["controller"].items[0].lti is not None


# -- item 8: a cancelled scan's table says how many candidates ran ------------------------------------
def test_cancelled_scan_table_says_how_many_candidates_ran():
    from app.scan_controls import ScanControls
    from engines.estimate.select import scan
    from tests.test_select import oe_data

    sc = scan(oe_data(3, 300), "OE", nb=range(1, 4), nf=range(1, 4), nk=1, progress=lambda f, m: False)
    ran = sum(r["error"] != "cancelled" for r in sc.table)
    assert sc.cancelled and 1 <= ran < 9
    head = ScanControls.summary(sc).splitlines()[0]
    assert f"**cancelled** after {ran} of 9 candidates" in head
