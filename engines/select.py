"""``engines.select`` is :mod:`engines.estimate.select` (the order scans), kept under its
published name: this module replaces itself by that one, so both names are one module object."""
import sys

from .estimate import select as _select

sys.modules[__name__] = _select
