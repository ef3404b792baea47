"""The README's headless example runs as written."""
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.slow   # runs every headless block of the README (the lab's robust design): the full run
def test_readme_python_blocks_run(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # the examples write files (the report): not into the checkout
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has a headless example"
    spaces = []
    for code in blocks:
        ns = {}
        exec(compile(code, "README.md", "exec"), ns)
        spaces.append(ns)
    out = capsys.readouterr().out
    assert "RST(" in out  # the robust design printed its controller
    # the lab: the least costly experiment, run and identified, gives a robust design
    lab = next(ns for ns in spaces if "best" in ns)
    assert lab["best"].feasible and lab["lab"].N == lab["best"].N and lab["new"].margin >= 1.0
    # the figures block: the desk's figures of a model item, and the session's report
    fig = next(ns for ns in spaces if "figures" in ns and "m" in ns)
    assert "maglev experiment" in (tmp_path / "report.html").read_text(encoding="utf-8")
    assert fig["figures"].bode(fig["m"], bands=True).data


def test_readme_has_the_two_commands():
    text = (ROOT / "README.md").read_text()
    bash = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    assert [b.strip() for b in bash[:2]] == ["pip install -e . && identboard", "bash scripts/test.sh"]
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
