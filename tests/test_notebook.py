"""The example notebook docs/notebook.ipynb runs top to bottom (issue 29): executed with nbclient
in a fresh kernel, its figures are plotly figures and its last cell writes the report."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "notebook.ipynb"


def test_the_notebook_has_no_outputs_committed():
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in nb.cells if c.cell_type == "code")


@pytest.mark.slow   # a kernel start and the whole demo: tens of seconds
def test_the_notebook_runs_top_to_bottom(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()   # raises CellExecutionError on the first failing cell
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    plots = [o for o in outputs if "application/vnd.plotly.v1+json" in o.get("data", {})]
    tables = [o for o in outputs if "identboard-repr" in o.get("data", {}).get("text/html", "")]
    assert len(plots) >= 6 and len(tables) >= 3        # the figures, and the session / estimate / scan tables
    assert "maglev experiment" in (tmp_path / "identboard-report.html").read_text(encoding="utf-8")
