"""Small HTML tables for the rich display of results in Jupyter (``_repr_html_``, issue 29).

Every result object of the engines (and the session of ``boards``) builds its ``_repr_html_`` from
these few functions, so that the markup is the same everywhere: a titled block, key/value tables,
a collapsed ``<details>`` for settings, numbers formatted one way. No plots, no JavaScript, no
external file: one short ``<style>`` scoped to the block's class (:data:`CLASS`), so the HTML stays
small and looks the same in JupyterLab, VS Code and nbviewer.

Every value is escaped (:func:`html.escape`) unless it is an :class:`HTML` string, the markup these
functions return; user strings (names, descriptions, settings) can therefore be passed as they are.

Examples
--------
>>> print(kv_table([("fit", num(91.23456)), ("name", "<b>x</b>")]))
<table><tr><th>fit</th><td>91.23</td></tr><tr><th>name</th><td>&lt;b&gt;x&lt;/b&gt;</td></tr></table>
"""
from __future__ import annotations

import base64
import html
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

__all__ = ["CLASS", "HTML", "esc", "num", "nums", "table", "parameter_table", "kv_table", "note", "details", "block", "image", "MAX_ROWS"]

#: the largest number of rows (parameters, candidates, items) one table shows; the rest is counted
MAX_ROWS = 40

#: the class of every display's outer block; its one style sheet applies inside it only
CLASS = "identboard-repr"
_STYLE = (f"<style>.{CLASS}{{font-family:sans-serif;font-size:12px;margin:2px 0}}"
          f".{CLASS} table{{border-collapse:collapse;margin:2px 0}}"
          f".{CLASS} th,.{CLASS} td{{text-align:left;vertical-align:top;padding:1px 10px 1px 0}}"
          f".{CLASS} tr.chosen td{{font-weight:bold;background:#e8f0ff}}"
          f".{CLASS} .more{{color:#777}}</style>")
_TABLE, _TH, _TD = "<table>", "<th>", "<td>"


class HTML(str):
    """Markup that is already safe: :func:`esc` and the table functions do not escape it again."""

    __slots__ = ()


def esc(value: Any) -> HTML:
    """``value`` as safe HTML: an :class:`HTML` string unchanged, anything else ``html.escape(str(.))``."""
    if isinstance(value, HTML):
        return value
    return HTML(html.escape(str(value)))


def num(x: Any, digits: int = 4) -> str:
    """One number as shown: ``digits`` significant digits (``"—"`` for None, complex as ``a±bj``).

    Examples
    --------
    >>> num(0.123456), num(None), num(2), num(0.5 - 0.25j), num(True)
    ('0.1235', '—', '2', '0.5-0.25j', 'True')
    """
    if x is None:
        return "—"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, numbers.Complex) and not isinstance(x, numbers.Real):
        z = complex(x)
        if z.imag == 0:
            return f"{z.real:.{digits}g}"
        return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"
    if isinstance(x, numbers.Real):
        return f"{float(x):.{digits}g}"
    return str(x)


def nums(values: Any, digits: int = 4, max_show: int = 12) -> str:
    """A short list of numbers ``"0.5, -0.25, … (3 more)"`` (``"—"`` for None or none).

    Examples
    --------
    >>> nums([1.0, 2.5, 3.25], max_show=2)
    '1, 2.5, … (1 more)'
    """
    if values is None:
        return "—"
    a = np.ravel(np.asarray(values))
    if a.size == 0:
        return "—"
    shown = ", ".join(num(v, digits) for v in a[:max_show].tolist())
    return shown + (f", … ({a.size - max_show} more)" if a.size > max_show else "")


def table(rows: Iterable[Sequence[Any]], header: Sequence[str] | None = None, marked: int | None = None,
          more: int = 0) -> HTML:
    """A table: ``header`` (column names), then one ``<tr>`` per row (each cell escaped).

    Parameters
    ----------
    rows : iterable of sequences
        The cells of each row.
    header : sequence of str, optional
    marked : int, optional
        Index (in ``rows``) of a row shown in bold on a tinted background (the chosen candidate).
    more : int
        Number of rows left out: a last row says so.
    """
    out = [_TABLE]
    if header is not None:
        out.append("<tr>" + "".join(_TH + esc(h) + "</th>" for h in header) + "</tr>")
    width = len(header) if header is not None else 1
    for i, row in enumerate(rows):
        tr = '<tr class="chosen">' if i == marked else "<tr>"
        out.append(tr + "".join(_TD + esc(c) + "</td>" for c in row) + "</tr>")
        width = max(width, len(row))
    if more:
        out.append(f'<tr><td colspan="{width}" class="more">… {more} more</td></tr>')
    out.append("</table>")
    return HTML("".join(out))


def parameter_table(names: Sequence[str] | None, values: Any, std: Any = None,
                    columns: tuple[str, str] = ("value", "std")) -> HTML:
    """``name | value | ± std`` rows (at most :data:`MAX_ROWS`); without ``std`` two columns.
    Names that do not match the values in number are replaced by ``theta1 ..``.

    Examples
    --------
    >>> print(parameter_table(["a1"], [0.5], [0.01]))
    <table><tr><th>parameter</th><th>value</th><th>std</th></tr><tr><td>a1</td><td>0.5</td><td>± 0.01</td></tr></table>
    """
    v = np.ravel(np.asarray(values, float))
    shown = v[:MAX_ROWS]
    labels = list(names) if names is not None and len(names) == v.size else [f"theta{i + 1}" for i in range(v.size)]
    if std is None:
        return table([(n, num(x)) for n, x in zip(labels, shown)], ("parameter", columns[0]), more=v.size - shown.size)
    s = np.ravel(np.asarray(std, float))
    return table([(n, num(x), f"± {num(d, 2)}") for n, x, d in zip(labels, shown, s)], ("parameter",) + columns,
                 more=v.size - shown.size)


def kv_table(pairs: Iterable[tuple[str, Any]]) -> HTML:
    """A two-column table of ``(name, value)`` pairs, the names as row headers."""
    rows = "".join("<tr>" + _TH + esc(k) + "</th>" + _TD + esc(v) + "</td></tr>" for k, v in pairs)
    return HTML(_TABLE + rows + "</table>")


def note(text: str) -> HTML:
    """A short grey line under a table (what is left out, how to get it)."""
    return HTML(f'<div class="more">{esc(text)}</div>')


def details(summary: str, body: Any) -> HTML:
    """A collapsed ``<details>`` block (settings and other long lists)."""
    return HTML(f"<details><summary>{esc(summary)}</summary>{esc(body)}</details>")


def block(title: str, *parts: Any) -> HTML:
    """The outer block of one object's display: a bold title, then the parts."""
    body = "".join(esc(p) for p in parts)
    return HTML(f'<div class="{CLASS}">{_STYLE}<b>{esc(title)}</b>{body}</div>')


def image(png: bytes, width: int, height: int, alt: str = "") -> HTML:
    """An ``<img>`` holding ``png`` as a base64 data URL (no file, no network request)."""
    data = base64.b64encode(bytes(png)).decode("ascii")
    return HTML(f'<img src="data:image/png;base64,{data}" width="{int(width)}" height="{int(height)}" '
                f'alt="{esc(alt)}">')
