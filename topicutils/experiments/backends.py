"""Where the experiment runner's work is computed: in this process, in local processes, or
on a Dask cluster.

The unit of work is a *batch* of cells that the runner computes together (one cell of a
classic model, or every split of a sequence model, trained as stacked networks). A batch
is computed by a copy of the runner with no parallelism of its own, which writes each
cell to the runner's cache as it finishes; the cached cells are what the caller reads
back, so a result does not depend on where it was computed. With a cluster, the workers
must see the same cache folder (``$TOPICUTILS_CACHE``) and dataset (``$TOPICUTILS_DATA``)
as the caller, e.g. on a shared file system; a worker that does not simply computes again
what it cannot read.

``make book DASK_SCHEDULER=tcp://host:8786`` (the variable :data:`SCHEDULER_ENV`) points
every notebook's runner at a running ``dask scheduler``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence

from joblib import Parallel, delayed
from tqdm.auto import tqdm

#: Environment variable with the address of a Dask scheduler the runners send work to.
SCHEDULER_ENV = "TOPICUTILS_SCHEDULER"


def client_from_env():
    """A ``distributed.Client`` connected to ``$TOPICUTILS_SCHEDULER``, or None when it is unset."""
    address = os.environ.get(SCHEDULER_ENV)
    if not address:
        return None
    from distributed import Client

    return Client(address, set_as_default=False)


def map_batches(function: Callable, runner, batches: Sequence, *, n_jobs: int | None = None, client=None,
                progress: bool = True, desc: str = "cells") -> Iterator:
    """Yield ``function(runner, batch)`` for every batch, in order: on the Dask ``client``'s
    workers if one is given, else in ``n_jobs`` local processes (1 or None: here)."""
    bar = tqdm(total=len(batches), desc=desc, disable=not progress or not batches)
    if client is not None:
        from distributed import wait

        shared = client.scatter(runner, broadcast=True, hash=False)
        futures = client.map(function, [shared] * len(batches), batches, pure=False)
        for future in futures:
            wait(future)
            bar.update()
            yield future.result()
    elif n_jobs is not None and n_jobs != 1 and len(batches) > 1:
        for result in Parallel(n_jobs=n_jobs, return_as="generator")(delayed(function)(runner, b) for b in batches):
            bar.update()
            yield result
    else:
        for batch in batches:
            result = function(runner, batch)
            bar.update()
            yield result
    bar.close()
