"""Type aliases of the public signatures of engines/ and boards/ (checked by mypy, issue 12).

python-control, scipy and viser ship no type hints, so their objects are ``Any`` aliases named
for what they stand for: the name documents the argument, mypy checks everything around it.

Examples
--------
>>> import numpy as np
>>> from engines.types import FloatArray
>>> def mean_removed(x: FloatArray) -> FloatArray:
...     return x - x.mean()
>>> mean_removed(np.array([1.0, 3.0]))
array([-1.,  1.])
"""
from __future__ import annotations

import os
from typing import IO, TYPE_CHECKING, Any, Callable, TypeAlias

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # the aliases below name them in strings only: no import cycle at run time
    from .estimate.structures import ARMAX, ARX, BJ, FIR, OE
    from .robust.rst import PlantStructure
    from .estimate.subspace import N4SID

__all__ = ["ArrayLike", "FloatArray", "ComplexArray", "BoolArray", "IntArray", "LTIModel", "Progress",
           "Seed", "ExecutorLike", "JSONDict", "Source", "Put", "Get", "Structure", "StructureSpec"]

#: anything numpy turns into an array (inputs: lists, scalars, arrays)
ArrayLike: TypeAlias = npt.ArrayLike
#: float64 array (outputs: signals, parameters, frequencies)
FloatArray: TypeAlias = npt.NDArray[np.float64]
#: complex128 array (outputs: frequency responses, poles)
ComplexArray: TypeAlias = npt.NDArray[np.complex128]
#: boolean array (masks, e.g. which poles are stable)
BoolArray: TypeAlias = npt.NDArray[np.bool_]
#: integer array (indices)
IntArray: TypeAlias = npt.NDArray[np.intp]
#: a python-control model: ``control.TransferFunction``, ``control.StateSpace`` (``control.LTI``);
#: Any because python-control has no type hints
LTIModel: TypeAlias = Any
#: progress callback ``progress(fraction in [0, 1], message)``, or None for none
Progress: TypeAlias = Callable[[float, str], object] | None
#: random seed: None, an int or a ``numpy.random.Generator``
Seed: TypeAlias = int | np.random.Generator | None
#: None (serial), a ``concurrent.futures.Executor``, a ``dask.distributed.Client`` or an address
ExecutorLike: TypeAlias = Any
#: JSON-able dict (session files, settings)
JSONDict: TypeAlias = dict[str, Any]
#: where a file is read from: a path, its bytes or a binary file object
Source: TypeAlias = "str | os.PathLike[str] | bytes | IO[bytes]"
#: ``put(array) -> key``: stores an array of a session file, returns its key
Put: TypeAlias = Callable[[npt.ArrayLike], str]
#: ``get(key) -> array``: the stored array of a key
Get: TypeAlias = Callable[[str], np.ndarray]
#: an identification structure (``engines.estimate.ARX`` ... ``engines.estimate.subspace.N4SID``)
Structure: TypeAlias = "ARX | FIR | ARMAX | OE | BJ | N4SID"
#: a plant parametrisation of the robust procedure: "maglev", ``(na, nb, d)``, its dict or a PlantStructure
StructureSpec: TypeAlias = "str | tuple[int, ...] | dict[str, Any] | PlantStructure"
