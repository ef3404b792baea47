"""Type aliases of the app's signatures (checked by mypy, issue 26).

viser ships type hints: its server and client handles (``viser.ViserServer``,
``viser.ClientHandle``) are used as they are. Its GUI handles are not: mypy reads their ``value``
property as read-only (viser 1.1.1 defines the setter after another method, which mypy does not
pair with the getter), while the app sets ``value`` of every kind of widget, so a widget and the
GUI that makes them are ``Any`` aliases named for what they stand for. plotly has no hints: a
figure is written ``go.Figure`` (``Any`` for mypy).

Examples
--------
>>> from app.types import Curves, Widget
>>> Widget is Curves   # both Any for mypy: a viser handle, and what figures.types names
False
"""
from __future__ import annotations

from typing import Any, TypeAlias

from figures.types import Curve as _Curve
from figures.types import Curves as _Curves

__all__ = ["Gui", "Widget", "Curve", "Curves"]

#: a client's GUI, ``viser.GuiApi`` (``client.gui``): Any, see above
Gui: TypeAlias = Any
#: a viser GUI handle (button, dropdown, number, text, markdown, plot, progress bar, folder ...): Any
Widget: TypeAlias = Any
#: the figures' curve and model-argument types (figures/types.py)
Curve: TypeAlias = _Curve
Curves: TypeAlias = _Curves
