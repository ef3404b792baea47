"""Every use of plotly's internals by the figures, in one place (the viser side is
``app/viser_compat.py``).

``tests/test_viser_compat.py`` pins each behaviour relied on against the installed plotly and
fails on a private plotly name used anywhere else in ``figures/`` or ``app/``.
"""
from __future__ import annotations

import functools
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


def make_subplots(**kw: Any) -> Any:
    """``plotly.subplots.make_subplots(**kw)``, about 2.5× faster for arguments seen before: the
    same figure (same JSON string, same ``row=``/``col=`` placement of traces) built from the
    layout that plotly made the first time.

    ``make_subplots`` lays out its axes with one validated update each (for two rows, measured
    50 ms vs 20 ms on this loaded 2-core machine: the largest single cost of drawing a view); a new
    figure gets the finished layout in one validated update. The layouts are kept in a bounded
    cache (:func:`_subplot_layout`) keyed by the arguments (as JSON); arguments that are not JSON
    go to plotly.

    Relies on (plotly 7.3): ``fig._grid_ref`` and ``fig._grid_str`` are all that ``make_subplots``
    adds to a figure besides its layout; a new ``go.Figure()`` has plotly's default template first
    in its layout, as ``make_subplots``' own figure has.
    """
    import copy
    import json

    import plotly.graph_objects as go

    try:
        key = json.dumps(kw, sort_keys=True)
    except TypeError:  # not JSON (e.g. numpy values): plotly's own route
        from plotly.subplots import make_subplots as plotly_make_subplots

        return plotly_make_subplots(**kw)
    layout, grid_ref, grid_str = _subplot_layout(key)
    fig = go.Figure()
    fig.update_layout(copy.deepcopy(layout))   # in plotly's order, after the template: the same JSON
    fig._grid_ref = copy.deepcopy(grid_ref)
    fig._grid_str = grid_str
    return fig


@functools.lru_cache(maxsize=128)
def _subplot_layout(key: str) -> tuple[dict[str, Any], Any, Any]:
    """(layout without its template, grid reference, grid string) of ``make_subplots(**json(key))``."""
    import json

    from plotly.subplots import make_subplots as plotly_make_subplots

    fig = plotly_make_subplots(**json.loads(key))
    layout = fig.layout.to_plotly_json()
    layout.pop("template", None)
    return layout, fig._grid_ref, fig._grid_str


#: key paths memoised by :func:`share_key_paths` (a figure's style uses ~100 distinct ones)
KEY_PATH_CACHE_SIZE = 4096


def share_key_paths() -> Any:
    """Make plotly parse each property path string ("xaxis.title.text", "xaxis_type") once per
    process instead of at every assignment; idempotent. Returns the memoised function (tests read
    its ``cache_info()``).

    Every ``update_layout``/``update_traces`` walks its nested keys through
    ``_str_to_dict_path_full`` (regular expressions and string splits): in the app's profile it and
    its helpers were ~15 % of the web process's CPU per action. The result depends on the string
    only and is a pair of tuples, so a bounded cache returns the same values.

    Relies on (plotly 7.3): ``plotly.basedatatypes._str_to_dict_path_full(key_path_str)`` is a pure
    function returning ``(tuple, tuple)``, looked up as a module global by its callers.
    """
    from plotly import basedatatypes as bd

    current = bd._str_to_dict_path_full
    if hasattr(current, "cache_info"):
        return current
    cached = functools.lru_cache(maxsize=KEY_PATH_CACHE_SIZE)(current)

    @functools.wraps(current)
    def parse(key_path_str: Any) -> Any:
        try:
            return cached(key_path_str)
        except TypeError:   # an unhashable path: plotly's own parse
            return current(key_path_str)

    parse.cache_info = cached.cache_info  # type: ignore[attr-defined]
    parse.__wrapped__ = current
    bd._str_to_dict_path_full = parse
    return parse


def _copy_containers(obj: Any) -> Any:
    """``obj`` with its dicts and lists copied, the leaves (arrays, strings, numbers) shared."""
    if isinstance(obj, dict):
        return {k: _copy_containers(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_copy_containers(v) for v in obj]
    return obj


def figure_json(fig: Any) -> str:
    """``fig.to_json()``'s string (same JSON) without its deep copy of every array.

    plotly's ``to_json`` deep-copies the figure's data and layout (``BaseFigure.to_dict``) so that
    the base64 step can replace arrays in the copy: 8 % of the web process's CPU per action in the
    app's profile. That step replaces values inside dicts and never changes an array, so copying
    the dicts and lists is enough to leave the figure untouched.

    Relies on (plotly 7.3): ``fig._data`` (list of trace dicts), ``fig._layout`` (dict) and
    ``fig._frame_objs`` are what ``BaseFigure.to_dict`` copies; ``convert_to_base64`` and
    ``plotly.io._json.to_json_plotly`` are what ``to_dict`` and ``plotly.io.to_json`` then call
    (with ``remove_uids``: the traces' "uid" dropped).
    """
    from _plotly_utils.utils import convert_to_base64
    from plotly.io._json import to_json_plotly

    res: dict[str, Any] = {"data": _copy_containers(fig._data), "layout": _copy_containers(fig._layout)}
    frames = [_copy_containers(f._props) for f in fig._frame_objs]
    if frames:
        res["frames"] = frames
    convert_to_base64(res)
    for trace in res["data"]:
        trace.pop("uid", None)
    return str(to_json_plotly(res))
