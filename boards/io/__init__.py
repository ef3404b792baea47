"""Import and export: CSV, NumPy ``.npz`` and MATLAB ``.mat`` files (a package, one module per format).

Modules: ``sources`` (paths / bytes / .mat and .npz variables), ``text`` (CSV and typed
matrices), ``time_data``, ``frequency`` (incl. FREQID's layouts), ``lti`` (models and
controllers), ``export``; every name below is importable from ``boards.io``.

Readers
-------
load_time_data(source, ...)       time data (u, y, r1, r2) -> engines.data.TimeData
load_frequency_data(source, ...)  frequency responses -> engines.data.FreqData, including the
                                  MVFR, FREQFUNC and VARYING layouts of FREQID (ALGORITHMS §3.10)
load_lti(source, ...)             models / controllers from ``[num; den]`` (descending powers of z,
                                  ALGORITHMS §1.2) or ``[A B; C D]`` with the state dimension
Writers
-------
save_item(item, path)             every board item to .mat, .npz or .csv
item_bytes(item, fmt)             the same, as bytes (for downloads)
to_control(item)                  the python-control object of a model or controller item

Every reader takes a path, or bytes with a ``filename`` (for the extension), checks the file size
(:data:`MAX_FILE_BYTES`) and every array's size before parsing, and raises
:class:`engines.data.DataError` naming the problem for a bad file. Nothing is ever unpickled.

The FREQID matrix layouts are converted by the pure array functions of ``engines.freqid.formats``
(``from_mvfr``, ``from_freqfunc``, ``from_varying`` and their inverses).
"""
from __future__ import annotations

from ..store import MAX_ARRAY_BYTES
from .export import _lti_arrays, item_bytes, save_item, to_control
from .frequency import load_frequency_data
from .lti import abcd_to_ss, load_lti, load_rst, numden_to_tf
from .sources import FORMATS, MAX_FILE_BYTES, _TEXT_EXT, _read_source, _scalar, _text, read_variables
from .text import _META, _not_number, parse_matrix_text
from .time_data import load_time_data

# helpers the session, THETA and journal modules use (``bio._text`` etc.)
_SHARED = (_lti_arrays, _TEXT_EXT, _read_source, _scalar, _text, _META, _not_number)

__all__ = [
    "load_time_data", "load_frequency_data", "load_lti", "load_rst", "save_item", "item_bytes",
    "to_control", "read_variables", "parse_matrix_text", "numden_to_tf", "abcd_to_ss",
    "MAX_FILE_BYTES", "MAX_ARRAY_BYTES", "FORMATS",
]
