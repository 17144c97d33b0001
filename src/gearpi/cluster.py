"""The dask client of a distributed run (MCS chunks, sweep points): an existing scheduler by
address, or a loopback ``LocalCluster`` of single-threaded worker processes (one worker = one
core, so numba threads inside the tasks do not oversubscribe the machine)."""

from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def dask_client(workers: int | None, scheduler: str | None):
    """A ``dask.distributed.Client`` for the ``with`` block: to ``scheduler`` (an address) if
    given, else to a ``LocalCluster`` of ``workers`` processes on 127.0.0.1 (None: dask's
    default); the client, and the cluster it started, are closed on leaving.

    Parameters
    ----------
    workers : int or None
        Number of single-threaded worker processes of a local cluster.
    scheduler : str or None
        The address of a running scheduler (then ``workers`` is ignored).

    Yields
    ------
    dask.distributed.Client
        The client.
    """
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, host="127.0.0.1",
                               processes=True, dashboard_address="127.0.0.1:0")
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
