"""Where the app's engine work runs: one :class:`boards.compute.Compute` per server, shared by the tabs.

Every tab's session actions (identifications, fits, iterations, reductions, the robust steps,
bands, experiments; :mod:`boards.compute`) and the order scans' candidates run there: the Dask
scheduler given by ``identboard --dask ADDRESS``, otherwise a local pool of ``--workers N``
processes (default one per core, started at the first action; 0 runs everything in the server
process). A Dask cluster that goes away leaves the work to the local pool; the tabs' status line
says so (:attr:`Batch.notice`).
"""
from __future__ import annotations

from boards.compute import Compute, default_workers
from engines.types import ExecutorLike

#: workers of the local process pool when not given (one per core)
LOCAL_WORKERS = default_workers()


class Batch:
    """Callable returning the executor for ``engines.select.scan`` and holding the sessions' :class:`Compute`.

    Parameters
    ----------
    dask : str, optional
        Address of a Dask scheduler; connected at once (DataError if nobody answers there), so that a
        wrong address stops the server at start-up instead of failing in every tab.
    workers : int, optional
        Processes of the local pool for the sessions' actions and the scans (0: everything in the
        server process). None (a program embedding the app, the tests): the actions run in the
        server process and the scans on a pool of one process per core started at the first scan;
        the ``identboard`` command passes one per core.
    """

    def __init__(self, dask: str | None = None, workers: int | None = None) -> None:
        self.address = dask
        self.compute = Compute(LOCAL_WORKERS if workers is None else workers, dask=dask,
                               actions=workers is not None or dask is not None)

    def __call__(self) -> ExecutorLike:
        return self.compute.executor()

    @property
    def notice(self) -> str | None:
        """The last change of where the work runs (the Dask fallback), or None."""
        return self.compute.notice

    def describe(self) -> str:
        return self.compute.describe()

    def shutdown(self) -> None:
        self.compute.shutdown()
