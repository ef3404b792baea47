"""Type aliases of the figures' signatures.

Examples
--------
>>> from figures.types import Curve
>>> curve: Curve = ("measured", None, [1.0, 2.0])
>>> curve[0]
'measured'
"""
from __future__ import annotations

from typing import Any, Sequence, TypeAlias

__all__ = ["Curve", "Curves", "ItemLike"]


#: a board item as the figures read it (``boards.items``): a ``name`` and a ``color``, and the
#: object in ``model`` (models), ``lti`` (controllers) or ``data`` (data sets); the figures never
#: import boards, they read these attributes (Any: a structural type would need boards' classes)
ItemLike: TypeAlias = Any

#: what the figures overlay: ``(label, colour or None for the palette's next, object)`` where the
#: object is a python-control model, a ``control.FrequencyResponseData``, an ``engines`` estimate
#: or an ``engines.data`` data set (:func:`figures.common.curves`)
Curve: TypeAlias = tuple[str, str | None, Any]
#: the figures' model argument: curves, board items or engine objects, a list of them or one
Curves: TypeAlias = "Curve | ItemLike | Any | Sequence[Curve | ItemLike | Any] | None"
