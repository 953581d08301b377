"""A sweep's points on dask.distributed: the client (a :class:`distributed.LocalCluster`
with one single-threaded worker process per core, or an existing scheduler) and the loop
that submits each point once it may start (:class:`almansi.simulation.sweep._Plan`),
retries what a shortage of memory or a dead worker interrupted, and hands every result
back to the sweep as it arrives.
"""
from __future__ import annotations

import math
import os
import uuid

from almansi.config import CaseError
from almansi.simulation.sweep_point import run_point

#: times dask runs a point again after it raised one of :data:`RETRY_ON` (``retries`` of
#: its future): a shortage of memory is a matter of the moment and of the worker, not
#: of the point, and the attempt after it resumes from the point's checkpoint
RETRIES = 2
#: exceptions of a point that dask retries instead of reporting them at once
RETRY_ON = (MemoryError,)
#: workers that may die while running a point before the local cluster's scheduler gives
#: the point up (``allowed_failures``, dask's default; a worker killed by the system or
#: by its nanny for using too much memory is such a death).  Each new attempt resumes
#: from the point's checkpoint.  An existing scheduler keeps its own setting
#: (``distributed.scheduler.allowed-failures``).
WORKER_DEATHS = 3

def _client(scheduler, workers):
    """A dask client (and the local cluster it owns, or None)."""
    import logging

    from distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise CaseError(f"--scheduler: cannot connect to {scheduler}: "
                            f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           scheduler_kwargs=dict(allowed_failures=WORKER_DEATHS))
    return Client(cluster), cluster


def _run_on_dask(client_factory, plan, done, say) -> None:
    from distributed import as_completed
    client, cluster = client_factory()
    futures = {}
    try:
        n = len(client.scheduler_info().get("workers", {}))
        where = "local cluster" if cluster is not None else f"scheduler {client.scheduler.address}"
        chained = " (continuation: each waits for the point it starts from)" \
            if plan.sweep.continuation else ""
        say(f"{len(plan.waiting)} point(s) on the {where} ({n} worker(s)){chained}")
        token = uuid.uuid4().hex[:8]
        n_points = len(plan.sweep.points)

        def submit(ready):
            new = []
            for p, case in ready:          # started in the listed order
                fut = client.submit(run_point, case, str(p.path), retry_on=RETRY_ON,
                                    pure=False, priority=n_points - p.index,
                                    retries=RETRIES, key=f"almansi-point-{p.index}-{token}")
                futures[fut] = p
                new.append(fut)
            return new

        pending = as_completed(submit(plan.release()))
        for fut in pending:
            p = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # workers died, the retries ran out, or no unpickling
                res = dict(status="error", summary=None, wall_seconds=math.nan, resumed=False,
                           message=f"{type(exc).__name__}: {' '.join(str(exc).split())}")
            for f in submit(done(p, res)):
                pending.add(f)
    except BaseException:  # interrupted: do not leave the points running on the cluster
        if futures:
            client.cancel(list(futures))
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
