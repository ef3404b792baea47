"""Type aliases of the app's signatures (checked by mypy, issue 26).

viser ships type hints: its server and client handles (``viser.ViserServer``,
``viser.ClientHandle``) are used as they are. Its GUI handles are not: mypy reads their ``value``
property as read-only (viser 1.1.1 defines the setter after another method, which mypy does not
pair with the getter), while the app sets ``value`` of every kind of widget, so a widget and the
GUI that makes them are ``Any`` aliases named for what they stand for. plotly has no hints: a
figure is written ``go.Figure`` (``Any`` for mypy).

Examples
--------
>>> from app.types import Curve
>>> curve: Curve = ("measured", None, [1.0, 2.0])
>>> curve[0]
'measured'
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence, TypeAlias

if TYPE_CHECKING:  # the aliases below name it in strings only: no import at run time
    from boards.items import Item

__all__ = ["Gui", "Widget", "Curve", "Curves"]

#: a client's GUI, ``viser.GuiApi`` (``client.gui``): Any, see above
Gui: TypeAlias = Any
#: a viser GUI handle (button, dropdown, number, text, markdown, plot, progress bar, folder ...): Any
Widget: TypeAlias = Any
#: what the views overlay: ``(label, colour or None for the palette's next, object)`` where the
#: object is a python-control model, a ``control.FrequencyResponseData`` or an ``engines.data``
#: data set (``app.views.common.curves``)
Curve: TypeAlias = tuple[str, str | None, Any]
#: the views' model argument: curves or board items (anything with ``name``, ``color`` and
#: ``model`` / ``lti`` / ``data``), a list of them or one
Curves: TypeAlias = "Curve | Item | Sequence[Curve | Item] | None"
