"""Where the app's batch work (order scans) runs: the Dask scheduler given by ``identboard --dask
ADDRESS``, otherwise a local process pool of two workers, started at the first scan."""
from __future__ import annotations

import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor

from engines.types import ExecutorLike

#: workers of the local process pool
LOCAL_WORKERS = 2


class Batch:
    """Callable returning the executor for ``engines.select.scan`` (one per server, shared by the tabs).

    Parameters
    ----------
    dask : str, optional
        Address of a Dask scheduler; connected at once (DataError if nobody answers there), so that a
        wrong address stops the server at start-up instead of failing in every tab.
    """

    def __init__(self, dask: str | None = None) -> None:
        self.address = dask
        self._ex: ExecutorLike = None
        self._lock = threading.Lock()
        if dask is not None:
            from engines.estimate.select import dask_client

            self._ex = dask_client(dask)

    def __call__(self) -> ExecutorLike:
        with self._lock:
            if self._ex is None:
                # spawn, not fork: the server process runs threads (viser, the tabs' workers)
                self._ex = ProcessPoolExecutor(LOCAL_WORKERS, mp_context=multiprocessing.get_context("spawn"))
            return self._ex

    def describe(self) -> str:
        return f"Dask scheduler {self.address}" if self.address else f"local process pool ({LOCAL_WORKERS} workers)"

    def shutdown(self) -> None:
        with self._lock:
            ex, self._ex = self._ex, None
        if ex is not None:
            (ex.close if hasattr(ex, "scatter") else lambda: ex.shutdown(wait=False, cancel_futures=True))()
