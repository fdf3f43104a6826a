"""Run many independent jobs through a ``concurrent.futures``-style executor: local processes or a Dask cluster.

A sweep is a list of job descriptions (plain JSON-able dicts) mapped through
one function; the same call runs on this machine (``ProcessPoolExecutor``,
the default), serially in-process (``max_workers=0``, for debugging and small
tests) or on a Dask distributed cluster (``scheduler="tcp://HOST:PORT"``, or
``tls://HOST:PORT`` with a ``security`` object), so
that a user who outgrows one machine runs the same sweep unchanged.  Jobs
exchange only plain data (dicts of numbers, strings and lists), never
estimator objects.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed, wait
from contextlib import contextmanager
from typing import Any, Iterator

from .errors import InputTypeError, ValidationError

__all__ = ["check_scheduler_address", "executor", "map_jobs"]

logger = logging.getLogger(__name__)


_TCP_ADDRESS = re.compile(r"^(?P<scheme>tcp|tls)://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>[0-9]{1,5})$")
_INPROC_ADDRESS = re.compile(r"^inproc://\S+$")


def check_scheduler_address(scheduler: object) -> str:
    """``scheduler`` if it is a Dask scheduler address this module accepts, else :class:`ValidationError`.

    Accepted: ``tcp://HOST:PORT``, ``tls://HOST:PORT`` (``HOST`` a name, an IPv4
    address or a bracketed IPv6 address; ``PORT`` 1-65535) and Dask's in-process
    ``inproc://...`` addresses.  Nothing is resolved or connected.

    Raises
    ------
    ValidationError
        Not a string, another scheme, no port or a port out of range.
    """
    if isinstance(scheduler, str):
        m = _TCP_ADDRESS.match(scheduler)
        if m is not None and 1 <= int(m["port"]) <= 65535:
            return scheduler
        if _INPROC_ADDRESS.match(scheduler):
            return scheduler
    raise ValidationError(
        f"scheduler must be a Dask address tcp://HOST:PORT, tls://HOST:PORT or inproc://..., got {scheduler!r}"
    )


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _connect(scheduler: str, security: Any, connect_timeout_s: float) -> Any:
    """A ``distributed.Client`` of ``scheduler``; every failure to connect is a one-line :class:`ValidationError`."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ValidationError("a Dask scheduler needs the 'cluster' extra: pip install 'tmm_prob[cluster]'") from exc
    if security is not None:
        from distributed.security import Security

        if not isinstance(security, Security):
            raise InputTypeError(
                f"security must be a distributed.security.Security or None, got {type(security).__name__}"
            )
    try:
        return Client(scheduler, timeout=connect_timeout_s, set_as_default=False, security=security)
    except (OSError, TimeoutError, asyncio.TimeoutError) as exc:
        raise ValidationError(
            f"cannot connect to the Dask scheduler at {scheduler} within {connect_timeout_s:g} s: {_first_line(exc)}"
        ) from exc
    except (TypeError, ValueError) as exc:
        # distributed's complaints about the address or the TLS settings (e.g. tls:// without certificates)
        hint = " (tls:// needs security=distributed.security.Security(...))" if scheduler.startswith("tls://") else ""
        raise ValidationError(
            f"cannot use the Dask scheduler at {scheduler}: {_first_line(exc)}{hint}"
        ) from exc


@contextmanager
def executor(
    scheduler: str | None = None,
    max_workers: int | None = None,
    *,
    security: Any = None,
    connect_timeout_s: float = 10.0,
) -> Iterator[Executor | None]:
    """An executor for a sweep; ``None`` means run serially in this process.

    Parameters
    ----------
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``,
        ``tls://HOST:PORT`` or ``inproc://...``); jobs then run on that cluster
        through ``distributed.Client.get_executor()``.  The address is checked
        before any connection is tried.
    max_workers : int, optional
        Local processes (default: the number of CPUs); 0 runs serially in-process.
    security : distributed.security.Security, optional
        TLS settings passed to ``distributed.Client(..., security=security)``
        (for a ``tls://`` scheduler); ``None`` uses Dask's configuration.
    connect_timeout_s : float
        Seconds allowed to reach the scheduler.

    Raises
    ------
    ValidationError
        A malformed address, ``max_workers < 0``, ``security`` without a
        scheduler, or a scheduler that cannot be reached or used (refused,
        timed out, TLS not set up).
    InputTypeError
        ``security`` is neither ``None`` nor a ``Security``.
    """
    if scheduler is not None:
        check_scheduler_address(scheduler)
        if not (isinstance(connect_timeout_s, (int, float)) and connect_timeout_s > 0):
            raise ValidationError(f"connect_timeout_s must be > 0, got {connect_timeout_s!r}")
        client = _connect(scheduler, security, float(connect_timeout_s))
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    if security is not None:
        raise ValidationError("security is only used with a Dask scheduler; pass scheduler='tls://HOST:PORT'")
    if max_workers is not None and max_workers < 0:
        raise ValidationError(f"max_workers must be >= 0, got {max_workers!r}")
    if max_workers == 0:
        yield None
        return
    workers = max_workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),)) as pool:
        yield pool


def _worker_init(parent_pid: int) -> None:
    """In each local worker: leave Ctrl-C to the parent (which cancels and stops the workers itself),
    and exit as soon as the parent is gone (killed with SIGKILL, say) instead of blocking forever."""
    import signal
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # Linux: the kernel sends SIGTERM when the parent dies
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

    def watch() -> None:  # everywhere else: poll
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="tmm-prob-parent-watch", daemon=True).start()


def _stop(ex: Executor) -> None:
    """Cancel what is queued and stop a local pool's workers now (Ctrl-C after the grace period)."""
    if isinstance(ex, ProcessPoolExecutor):
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in list((getattr(ex, "_processes", None) or {}).values()):
            proc.terminate()


def map_jobs(
    fn: Callable[[dict], dict],
    jobs: Sequence[dict],
    scheduler: str | None = None,
    max_workers: int | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    on_error: Callable[[int, BaseException], Any] | None = None,
    grace_s: float = 10.0,
    security: Any = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]``, run through :func:`executor`; results in job order.

    ``fn`` must be a module-level function (importable by the workers) taking
    and returning plain dicts.  ``progress`` wraps the stream of completed
    jobs (e.g. ``functools.partial(tqdm, total=len(jobs))``).  ``on_result(k, result)``
    is called in this process as each job finishes (to save it at once); a job that raises
    (or whose worker died) gives ``on_error(k, exc)`` as its result when ``on_error`` is given,
    else the exception propagates.  On Ctrl-C the queued jobs are cancelled, the running ones get
    ``grace_s`` seconds to finish (their results still reach ``on_result``), the local workers are
    stopped and ``KeyboardInterrupt`` is raised.  ``security`` goes to :func:`executor` (TLS for a
    ``tls://`` scheduler).
    """
    wrap = progress or (lambda it: it)
    results: list[Any] = [None] * len(jobs)

    def record(k: int, get: Callable[[], Any]) -> None:
        try:
            r = get()
        except Exception as exc:  # noqa: BLE001 - handed to on_error
            if on_error is None:
                raise
            r = on_error(k, exc)
        results[k] = r
        if on_result is not None:
            on_result(k, r)

    with executor(scheduler, max_workers, security=security) as ex:
        if ex is None:
            for k in wrap(range(len(jobs))):
                record(k, lambda k=k: fn(jobs[k]))
            return results
        futures = {ex.submit(fn, job): k for k, job in enumerate(jobs)}
        seen: set = set()
        try:
            for fut in wrap(as_completed(futures)):
                seen.add(fut)
                record(futures[fut], fut.result)
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            logger.warning("interrupted: queued jobs cancelled, waiting up to %.0f s for the running ones", grace_s)
            done, _ = wait([f for f in futures if f not in seen and not f.cancelled()], timeout=grace_s)
            for fut in done:
                if not fut.cancelled():
                    try:
                        record(futures[fut], fut.result)
                    except Exception:  # noqa: BLE001 - interrupted anyway
                        pass
            _stop(ex)
            raise
        return results
