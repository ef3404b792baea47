"""Regenerate docs/notebook.png: the CLOSID cells of docs/notebook.ipynb, executed.

    python docs/make_notebook_png.py

Executes the notebook in a fresh kernel (nbclient, in a temporary directory), writes its cells as
a plain page — inputs as code, rich outputs as they are (the tables' HTML, the figures drawn by
plotly.js from their JSON) — and saves a screenshot of the top of it with Debian's headless
Chromium (Playwright). No notebook front end is needed.
"""
import html
import json
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import nbclient  # noqa: E402
import nbformat  # noqa: E402
from plotly.offline import get_plotlyjs  # noqa: E402

from tests.browser_util import launch_chromium  # noqa: E402

CSS = ("body{font-family:sans-serif;font-size:13px;max-width:820px;margin:16px auto}"
       ".in{background:#f5f5f5;border:1px solid #e0e0e0;padding:6px 8px;font:12px monospace;white-space:pre}"
       ".cell{margin:10px 0}.prompt{color:#307fc1;font:11px monospace}")


def markdown(src):
    """The little markdown the notebook uses: headings, paragraphs, `code`."""
    parts = []
    for block in src.split("\n\n"):
        text = re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(block))
        level = len(block) - len(block.lstrip("#"))
        parts.append(f"<h{level + 1}>{text[level:].strip()}</h{level + 1}>" if level else f"<p>{text}</p>")
    return "".join(parts)


def page(nb, cells):
    out, k = [], 0
    for c in (nb.cells[i] for i in cells):
        if c.cell_type == "markdown":
            out.append(f"<div class='cell'>{markdown(c.source)}</div>")
            continue
        out.append(f"<div class='cell'><div class='prompt'>In [{c.execution_count}]:</div>"
                   f"<div class='in'>{html.escape(c.source)}</div>")
        for o in c.outputs:
            data = o.get("data", {})
            if "application/vnd.plotly.v1+json" in data:
                k += 1
                spec = json.dumps(data["application/vnd.plotly.v1+json"])
                out.append(f"<div id='p{k}'></div><script>var f={spec};f.layout.width=760;"
                           f"Plotly.newPlot('p{k}',f.data,f.layout,{{displayModeBar:false}});</script>")
            elif "text/html" in data:
                out.append(data["text/html"])
            elif "text/plain" in data:
                out.append(f"<pre>{html.escape(data['text/plain'])}</pre>")
        out.append("</div>")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><style>{CSS}</style>"
            f"<script>{get_plotlyjs()}</script></head><body>{''.join(out)}</body></html>")


def main(out=ROOT / "docs" / "notebook.png", cells=(2, 3, 4)):
    nb = nbformat.read(ROOT / "docs" / "notebook.ipynb", as_version=4)
    with tempfile.TemporaryDirectory() as tmp:
        nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": tmp}}).execute()
        doc = Path(tmp) / "notebook.html"
        doc.write_text(page(nb, cells), encoding="utf-8")
        with launch_chromium() as b:
            ctx = b.new_context(viewport={"width": 860, "height": 840})
            p = ctx.new_page()
            p.goto(doc.as_uri(), timeout=180_000)
            p.wait_for_timeout(1500)
            p.screenshot(path=str(out), full_page=False)
            ctx.close()
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
