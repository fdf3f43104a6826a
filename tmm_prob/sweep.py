"""Run many independent jobs through a ``concurrent.futures``-style executor: local processes or a Dask cluster.

A sweep is a list of job descriptions (plain JSON-able dicts) mapped through
one function; the same call runs on this machine (``ProcessPoolExecutor``,
the default), serially in-process (``max_workers=0``, for debugging and small
tests) or on a Dask distributed cluster (``scheduler="tcp://HOST:PORT"``), so
that a user who outgrows one machine runs the same sweep unchanged.  Jobs
exchange only plain data (dicts of numbers, strings and lists), never
estimator objects.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any, Iterator

from .errors import ValidationError

__all__ = ["executor", "map_jobs"]

logger = logging.getLogger(__name__)


@contextmanager
def executor(scheduler: str | None = None, max_workers: int | None = None) -> Iterator[Executor | None]:
    """An executor for a sweep; ``None`` means run serially in this process.

    Parameters
    ----------
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``); jobs then
        run on that cluster through ``distributed.Client.get_executor()``.
    max_workers : int, optional
        Local processes (default: the number of CPUs); 0 runs serially in-process.
    """
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ValidationError(f"scheduler must be an address like tcp://HOST:PORT, got {scheduler!r}")
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ValidationError("a Dask scheduler needs the 'cluster' extra: pip install 'tmm_prob[cluster]'") from exc
        try:
            client = Client(scheduler, timeout="10s", set_as_default=False)
        except OSError as exc:
            raise ValidationError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from exc
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    if max_workers is not None and max_workers < 0:
        raise ValidationError(f"max_workers must be >= 0, got {max_workers!r}")
    if max_workers == 0:
        yield None
        return
    workers = max_workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=workers) as pool:
        yield pool


def map_jobs(
    fn: Callable[[dict], dict],
    jobs: Sequence[dict],
    scheduler: str | None = None,
    max_workers: int | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> list[dict]:
    """``[fn(job) for job in jobs]``, run through :func:`executor`; results in job order.

    ``fn`` must be a module-level function (importable by the workers) taking
    and returning plain dicts.  ``progress`` wraps the stream of completed
    jobs (e.g. ``functools.partial(tqdm, total=len(jobs))``).
    """
    wrap = progress or (lambda it: it)
    with executor(scheduler, max_workers) as ex:
        if ex is None:
            return [r for r in wrap(fn(job) for job in jobs)]
        futures = {ex.submit(fn, job): k for k, job in enumerate(jobs)}
        results: list[Any] = [None] * len(jobs)
        for fut in wrap(as_completed(futures)):
            results[futures[fut]] = fut.result()
        return results
