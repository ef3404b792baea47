"""A session as one self-contained HTML document: the report a student hands in (issue 29).

:func:`report_html` writes, for the session's boards: the data sets (summary, time series and
spectra), the frequency data, each model (origin, method and settings, parameters ± std, fit on
its working data and on the validation data, Bode with band, pole-zero with ellipses, and the
closed-loop views with the controller it was identified with), each controller, the robust
procedure (the ellipse of HVB Fig. 3a and the D-region of Fig. 3b for each robust plant model and
the controllers designed from it) and, as an appendix, the session's script. A table of contents
links the sections; plotly.js is embedded once, so the file opens offline; every figure is one of
the desk's (:mod:`figures`), drawn at a fixed width for print, its data decimated to what a page
shows (time series at most :data:`MAX_POINTS` points per signal: the full arrays are in the script's
``.npz``). Hidden plants stay hidden: they are on no board and not in the script.

Examples
--------
>>> from boards import Session
>>> s = Session.demo()
>>> html = s.report()
>>> html.startswith("<!DOCTYPE html>") and "Table of contents" in html and "maglev experiment" in html
True
"""
from __future__ import annotations

import datetime as _dt
import html as _html
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, cast

import numpy as np

import figures
from engines.data import DataError

if TYPE_CHECKING:  # annotations only
    from .items import ControllerItem, DataItem, FrequencyItem, Item, ModelItem
    from .session import Session

__all__ = ["report_html", "write_report", "MAX_POINTS", "FIGURE_WIDTH"]

#: points per signal in the report's time-series plots (a printed page shows no more)
MAX_POINTS = 1500
#: px: every figure's width (an A4 page at 96 dpi with margins holds about 720 px)
FIGURE_WIDTH = 700
#: the views drawn for a model with its controller
LOOP_VIEWS = ("cl_transfers", "cl_poles", "steps")

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;font-size:13px;color:#222;
     max-width:760px;margin:24px auto;padding:0 12px}
h1{font-size:22px;margin-bottom:4px} h2{font-size:18px;border-bottom:1px solid #ccc;margin-top:32px}
h3{font-size:15px;margin:22px 0 6px} .meta{color:#666}
table.kv{border-collapse:collapse;margin:4px 0} table.kv th,table.kv td{text-align:left;vertical-align:top;
     padding:1px 12px 1px 0} table.kv th{color:#555;font-weight:normal}
.figure{margin:8px 0;page-break-inside:avoid;break-inside:avoid} .note{color:#a33}
pre{font-size:10px;white-space:pre-wrap;word-break:break-all;background:#f6f6f6;padding:8px}
nav ol{columns:2} section.item{page-break-inside:auto}
@media print{body{margin:0;max-width:none} h2{page-break-before:always} h2.first{page-break-before:avoid}
     nav{page-break-after:always} a{color:inherit;text-decoration:none}}
"""


def _esc(x: Any) -> str:
    return _html.escape(str(x))


def _anchor(item: Item) -> str:
    return f"{item.kind}-{item.id}"


def _kv(rows: Iterator[tuple[str, Any]] | list[tuple[str, Any]]) -> str:
    return "<table class='kv'>" + "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in rows) + "</table>"


class _Figures:
    """Draws the report's figures: each at the print width, without plotly's mode bar; a view that
    cannot be drawn for this item (a DataError) becomes a short note saying why."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, make: Callable[[], Any], what: str) -> str:
        try:
            fig = make()
        except DataError as e:
            return f"<p class='note'>{_esc(what)}: not drawn ({_esc(e)})</p>"
        # the builders' heights are for a 490 px panel: wider here, not taller, so that two or
        # three figures share a printed page
        h = fig.layout.height or 360
        fig.update_layout(width=FIGURE_WIDTH, height=int(min(max(h, 280), 620)), autosize=False)
        self.count += 1
        div = fig.to_html(full_html=False, include_plotlyjs=False, div_id=f"fig{self.count}",
                          config={"displayModeBar": False, "responsive": False})
        return f"<div class='figure'>{div}</div>"


def _named(session: Session, kind: str, text: str, what: str) -> Any:
    """The item of ``kind`` named in an origin text (``... data 'X' ... controller 'Y'``)."""
    m = re.search(rf"{what} '([^']+)'", text or "")
    if not m:
        return None
    for it in session.boards[kind].items:
        if it.name == m.group(1):
            return it
    return None


def _data_section(session: Session, d: DataItem, fig: _Figures) -> str:
    data = d.data
    rows = [("origin", d.origin or "—"), ("samples", data.N), ("Ts", f"{data.Ts:g} s"),
            ("signals", ", ".join(s for s in ("r1", "r2", "u", "y") if getattr(data, s, None) is not None))]
    if d.description:
        rows.insert(0, ("description", d.description))
    out = [f"<h3 id='{_anchor(d)}'>{_esc(d.name)}</h3>", _kv(rows)]
    out.append(fig(lambda: figures.time_series(d, max_points=MAX_POINTS), "time series"))
    out.append(fig(lambda: figures.spectra(d), "spectra"))
    return "\n".join(out)


def _frequency_section(session: Session, f: FrequencyItem, fig: _Figures) -> str:
    fd = f.data
    w = np.asarray(fd.omega, float)
    rows = [("origin", f.origin or "—"), ("points", w.size), ("ω", f"{w.min():.3g} … {w.max():.3g} rad/s"),
            ("size", "x".join(map(str, np.shape(fd.H)[:2])) if np.ndim(fd.H) == 3 else "1x1")]
    out = [f"<h3 id='{_anchor(f)}'>{_esc(f.name)}</h3>", _kv(rows)]
    out.append(fig(lambda: figures.bode(data=f, title=f"Frequency data '{f.name}'"), "frequency response"))
    return "\n".join(out)


def _fits(session: Session, m: ModelItem) -> list[tuple[str, str]]:
    """The model's fit (simulation, or one-step prediction for an unstable model) on its working data and
    on the validation data."""
    from engines.estimate.validation import compare

    rows = []
    working = _named(session, "data", m.origin, "data")
    vid = session.slots.get("validation_data")
    validation: Any = session.find(vid) if vid else None
    for label, d in (("fit on working data", working), ("fit on validation data", validation)):
        if d is None:
            continue
        try:
            c = compare({m.name: m.estimate}, d.data)
        except DataError as e:
            rows.append((label, f"— ({e})"))
            continue
        sim, pred = c.fit_simulated.get(m.name), c.fit_predicted.get(m.name)
        text = f"{_fit_text(sim)} (simulation), {_fit_text(pred)} (one-step prediction)"
        rows.append((label, f"{text} on '{d.name}'"))
    return rows


def _fit_text(fit: float | None) -> str:
    """A fit in % as the report prints it: below -100 % the output diverges (an unstable model)."""
    if fit is None or not np.isfinite(fit) or fit < -100:
        return "— (diverges)"
    return f"{fit:.1f} %"


def _model_section(session: Session, m: ModelItem, fig: _Figures) -> str:
    est = m.estimate
    if est.deferred:
        _ = est.std   # the report shows parameters ± std: compute a deferred covariance now
    out = [f"<h3 id='{_anchor(m)}'>{_esc(m.name)}</h3>",
           _kv([("origin", m.origin or "—")] + _fits(session, m)), est._repr_html_()]
    is_frd = type(est.model).__name__ == "FrequencyResponseData"
    out.append(fig(lambda: figures.bode(m, bands=True), "Bode with band"))
    if not is_frd:
        out.append(fig(lambda: figures.pole_zero(m, ellipses=True), "pole-zero"))
    c = _named(session, "controller", m.origin, "controller")
    if c is not None and not is_frd:
        out.append(f"<p>Closed loop with the controller it was identified with, <a href='#{_anchor(c)}'>"
                   f"{_esc(c.name)}</a>:</p>")
        for k in LOOP_VIEWS:
            def draw(k: str = k) -> Any:
                return figures.view(k, m, c)
            out.append(fig(draw, figures.EVALUATION_VIEWS[k]))
    return "\n".join(out)


def _controller_section(session: Session, c: ControllerItem, fig: _Figures) -> str:
    """The controller as its item describes it on the desk (RST polynomials or the transfer, order,
    stability, poles and zeros: ``Item._info_lines``)."""
    rows: list[tuple[str, Any]] = [("origin", c.origin or "—"), ("Ts", f"{c.Ts:g} s")]
    if c.description:
        rows.insert(0, ("description", c.description))
    if not c.is_rst:
        rows.append(("C", _lti_text(c.lti)))
    details = "<ul>" + "".join(f"<li>{_esc(line)}</li>" for line in c._info_lines()) + "</ul>"
    return "\n".join([f"<h3 id='{_anchor(c)}'>{_esc(c.name)}</h3>", _kv(rows), details])


def _q_poly(a: Any) -> str:
    terms = []
    for k, x in enumerate(np.ravel(np.asarray(a, float))):
        if x == 0:
            continue
        mag = f"{abs(x):.4g}"
        q = "" if k == 0 else (" q^-1" if k == 1 else f" q^-{k}")
        body = (q.strip() if mag == "1" and k else mag + q)
        terms.append(("- " if x < 0 else "+ ") + body)
    text = " ".join(terms) or "0"
    return text[2:] if text.startswith("+ ") else "-" + text[2:] if text.startswith("- ") else text


def _lti_text(sys: Any) -> str:
    """A SISO discrete model as ``(b0 + b1 q^-1 ...)/(1 + a1 q^-1 ...)``; others by their size."""
    from engines.lti import is_discrete, q_coeffs

    p, m = int(sys.noutputs), int(sys.ninputs)
    if p == m == 1 and is_discrete(sys):
        b, a = q_coeffs(sys)
        return f"({_q_poly(b)}) / ({_q_poly(a)})"
    n = getattr(sys, "nstates", None)
    return f"{p}x{m} {'discrete' if is_discrete(sys) else 'continuous'}-time model" + (f", {n} states" if n else "")


def _robust_section(session: Session, m: ModelItem, fig: _Figures) -> str:
    """HVB Fig. 3a (the ellipse) of a robust plant model, and Fig. 3b (the D-region with the closed-loop
    poles on the ellipse's boundary) for each controller designed from its data."""
    from engines import robust

    est = m.estimate
    confidence = float((est.settings or {}).get("confidence", 0.99))
    theta = np.asarray(est.parameters, float)
    try:
        ell = session.robust_ellipsoid(m.id, confidence)   # step 5, as the robust panel draws it
    except DataError as e:
        return f"<h3>{_esc(m.name)}</h3><p class='note'>no ellipsoid ({_esc(e)})</p>"
    std = np.sqrt(np.diag(np.asarray(est.covariance, float)))
    out = [f"<h3 id='robust-{m.id}'>Plant model <a href='#{_anchor(m)}'>{_esc(m.name)}</a></h3>",
           _kv([("θ̂", ", ".join(f"{t:.5g} ± {s:.2g}" for t, s in zip(theta, std))),
                ("ellipsoid", f"{100 * confidence:g} % confidence")])]
    if theta.size == 2:
        out.append(fig(lambda: figures.uncertainty_ellipse(ell), "uncertainty ellipse (HVB Fig. 3a)"))
    data = _named(session, "data", m.origin, "data")
    for c in cast("list[ControllerItem]", session.boards["controller"].items):
        designed = c.origin.startswith("designed by robust") and data is not None and \
            _named(session, "data", c.origin, "data") is data
        if not designed or not c.is_rst:
            continue
        K = c.controller
        region = robust.DRegion(*_region_of(m, c))
        assert ell.structure is not None   # ellipsoid_from_covariance always gives its parametrisation
        nominal = np.roots(robust.closed_loop_poly(theta, K, ell.structure))

        def make(K: Any = K, region: Any = region, nominal: Any = nominal, name: str = c.name) -> Any:
            bp = robust.boundary_poles(ell, K, n=120) if theta.size == 2 else ()
            return figures.d_region(region, boundary_poles=bp, nominal=nominal,
                                    title=f"D-region and closed-loop poles with '{name}'")
        out.append(f"<p>Controller <a href='#{_anchor(c)}'>{_esc(c.name)}</a>:</p>")
        out.append(fig(make, "D-region (HVB Fig. 3b)"))
    return "\n".join(out)


def _region_of(m: ModelItem, c: ControllerItem) -> tuple[float, float]:
    """(ω_min, ζ_min) of the D-region a controller was designed for: the plant model's settings
    (``design_robust`` keeps them), else the controller's description, else the procedure's defaults."""
    settings = m.estimate.settings or {}
    out = []
    for key, default in (("omega_min", 0.05), ("zeta_min", 0.7)):
        found = re.search(rf"{key}\s*=\s*([0-9.eE+-]+)", c.description or "")
        value: Any = settings.get(key, found.group(1) if found else default)
        out.append(float(value))
    return out[0], out[1]


def report_html(session: Session, title: str | None = None, script_npz: str | None = None) -> tuple[str, bytes]:
    """The report of ``session`` as HTML text, and the script's arrays (``b""`` when embedded).

    Parameters
    ----------
    session : boards.session.Session
    title : str, optional
        Default: "identboard report" and the session's name.
    script_npz : str, optional
        File name of the arrays beside the report (the appendix's script loads them from there);
        default: embedded in the script.
    """
    from plotly.offline import get_plotlyjs

    from . import script as script_mod

    fig = _Figures()
    title = title or ("identboard report" + (f": {session.name}" if session.name else ""))
    b = session.boards
    robust_models = [m for m in cast("list[ModelItem]", b["model"].items)
                     if m.estimate.method.startswith("robust") and m.estimate.covariance is not None]
    sections: list[tuple[str, str, list[tuple[str, str]], list[str]]] = []

    def add(key: str, heading: str, items: list[Any], render: Callable[[Any], str],
            anchor: Callable[[Any], str] = _anchor, label: Callable[[Any], str] = lambda it: it.name) -> None:
        if items:
            sections.append((key, heading, [(anchor(it), label(it)) for it in items], [render(it) for it in items]))

    add("data", "Data sets", list(b["data"].items), lambda d: _data_section(session, d, fig))
    add("frequency", "Frequency data", list(b["frequency"].items), lambda f: _frequency_section(session, f, fig))
    add("models", "Models", list(b["model"].items), lambda m: _model_section(session, m, fig))
    add("controllers", "Controllers", list(b["controller"].items), lambda c: _controller_section(session, c, fig))
    add("robust", "Robust procedure (Holmberg, Valentinotti, Bonvin)", robust_models,
        lambda m: _robust_section(session, m, fig), anchor=lambda m: f"robust-{m.id}")
    text, blob = script_mod.to_script(session, blob_name=script_npz)
    when = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    toc = ["<nav><h2 class='first'>Table of contents</h2><ol>"]
    body = []
    for key, heading, entries, parts in sections:
        toc.append(f"<li><a href='#{key}'>{_esc(heading)}</a><ul>"
                   + "".join(f"<li><a href='#{a}'>{_esc(n)}</a></li>" for a, n in entries) + "</ul></li>")
        body.append(f"<h2 id='{key}'>{_esc(heading)}</h2>")
        body.extend(f"<section class='item'>{p}</section>" for p in parts)
    toc.append("<li><a href='#script'>Appendix: the session's script</a></li></ol></nav>")
    counts = ", ".join(f"{len(bd)} {k}" for k, bd in b.items())
    npz_note = (f" Its arrays are in <code>{_esc(script_npz)}</code> beside this file."
                if script_npz and blob else "")
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_esc(title)}</title>
<meta name="generator" content="identboard"><style>{_CSS}</style>
<script type="text/javascript">{get_plotlyjs()}</script></head>
<body><h1>{_esc(title)}</h1>
<p class="meta">Written {when} by identboard · {_esc(counts)} · {fig.count} figures</p>
{''.join(toc)}
{chr(10).join(body)}
<h2 id="script">Appendix: the session's script</h2>
<p>Running it replays every step of the session (<code>python script.py --save OUT.idb</code> rebuilds
the session file).{npz_note}</p>
<pre>{_esc(text)}</pre>
</body></html>
"""
    return doc, (blob if script_npz else b"")


def write_report(session: Session, path: str | Path, title: str | None = None) -> list[Path]:
    """Write the report to ``path`` (and the script's arrays to ``path`` with suffix ``.npz`` when
    they are too large to embed); returns the paths written."""
    path = Path(path)
    if not path.parent.is_dir():   # said before the report is computed
        raise DataError(f"path: cannot write the report to {str(path)!r} (no directory {str(path.parent)!r})")
    npz = path.with_suffix(".npz")
    text, blob = report_html(session, title=title, script_npz=npz.name)
    try:
        path.write_text(text, encoding="utf-8")
        written = [path]
        if blob:
            npz.write_bytes(blob)
            written.append(npz)
    except OSError as e:
        raise DataError(f"path: cannot write the report to {str(path)!r} ({e.strerror or e})") from e
    return written
