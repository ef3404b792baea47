"""Every use of plotly's internals by the figures, in one place (the viser side is
``app/viser_compat.py``).

``tests/test_viser_compat.py`` pins each behaviour relied on against the installed plotly and
fails on a private plotly name used anywhere else in ``figures/`` or ``app/``.
"""
from __future__ import annotations

from typing import Any


def layout_keys(fig: Any) -> list[str]:
    """The layout properties set on a plotly figure (e.g. ``"xaxis"``, ``"yaxis2"``, ``"template"``).

    The public routes (``fig.select_xaxes()``, ``fig.layout.to_plotly_json()``) take 3-4 ms on a
    figure of 6 subplots, this 0.006 ms; it runs on every figure the app draws.

    Relies on (plotly 7.3): ``fig.layout._props`` is the dict of the layout's set properties.
    """
    return list(fig.layout._props)


def set_template(fig: Any, template: Any) -> Any:
    """Give ``fig`` the (already valid) template ``template`` without validating it again; returns fig.

    ``fig.update_layout(template=T)`` re-validates the whole template on every figure (about 20 ms
    for plotly_white's 26 trace types); plotly itself skips that for its global default template.
    The app leaves that global alone (another user of plotly in the process keeps its default) and
    does per figure what plotly does for the default: same JSON, same speed as the default.

    Relies on (plotly 7.3, ``BaseFigure._initialize_layout_template``): with the layout's
    ``_validate`` flag off, assigning ``layout.template`` stores the template's JSON as it is.
    """
    lay = fig.layout
    before = lay._validate
    lay._validate = False
    try:
        lay.template = template
    finally:
        lay._validate = before
    return fig
