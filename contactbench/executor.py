"""Where independent episodes run: in this process, a local process pool, or a Ray cluster.

Dataset generation and evaluation both hand their episodes to :func:`run_tasks`:
one importable function and one argument tuple per episode, results yielded
as they finish (the caller puts them back in order). A task's result must
depend only on its arguments, so any executor and any number of workers
give the same results; the callers' tests check it.

local
    ``workers == 1``: in this process, in order. Otherwise a
    ``ProcessPoolExecutor`` of ``workers`` processes started with ``spawn``
    (pybullet and BLAS state are never shared with a forked parent).
ray
    One Ray task per item with ``num_cpus=1``: on a cluster started here with
    ``workers`` CPUs, or on an existing one (``address``, e.g. ``auto`` or
    ``ray://host:10001``). Ray is an optional dependency.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

EXECUTORS = ("local", "ray")


class ExecutorError(ValueError):
    """An executor that cannot run here (an unknown name, Ray not installed)."""


def check_executor(executor: str, workers: int, address: str | None = None) -> None:
    """ExecutorError (a ValueError) naming what to pass, for a bad executor set-up."""
    if executor not in EXECUTORS:
        raise ExecutorError(f"executor must be one of {EXECUTORS}; got {executor!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ExecutorError(f"workers must be an integer >= 1; got {workers!r}")
    if address is not None and executor != "ray":
        raise ExecutorError("--ray-address needs --executor ray (an address is a Ray "
                            f"cluster's); got executor {executor!r}")


def run_tasks(fn: Callable[..., Any], items: Sequence[tuple[Any, ...]], workers: int,
              executor: str = "local", address: str | None = None) -> Iterator[Any]:
    """``fn(*item)`` for every item, yielded as each finishes.

    Parameters
    ----------
    fn
        A module-level function (worker processes import it by name).
    items
        Picklable argument tuples.
    workers
        Processes (local) or CPUs of a cluster started here (ray).
    executor
        ``"local"`` or ``"ray"``.
    address
        With ``"ray"``: an existing cluster; None starts one in this process.

    Raises
    ------
    ExecutorError
        Before anything runs, for a bad executor, worker count or address, or
        ``"ray"`` without Ray installed.
    """
    check_executor(executor, workers, address)
    if executor == "ray":
        yield from _run_ray(fn, items, workers, address)
    elif workers == 1:
        for item in items:
            yield fn(*item)
    else:
        yield from _run_pool(fn, items, workers)


def _run_pool(fn, items, workers):
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(fn, *item) for item in items]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _run_ray(fn, items, workers, address):
    try:
        import ray
    except ImportError:
        raise ExecutorError("--executor ray needs Ray (pip install 'ray[default]'), or use "
                            "--executor local") from None
    if address is None:
        ray.init(num_cpus=workers, ignore_reinit_error=True, log_to_driver=False)
    else:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    task = ray.remote(num_cpus=1)(fn)
    refs = [task.remote(*item) for item in items]
    while refs:
        done, refs = ray.wait(refs, num_returns=1)
        yield ray.get(done[0])


__all__ = ["EXECUTORS", "ExecutorError", "check_executor", "run_tasks"]
