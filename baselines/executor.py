"""Run independent tasks on a local process pool (default), in-process, or on Ray; one
function for the benchmark and the warm-start dataset.

`execute(fn, tasks, on_done, backend, workers, address)` calls ``fn(task)`` for each task and
``on_done(result)`` in the calling process as each finishes (in completion order). Workers get
BLAS/OpenMP pinned to one thread each. ``fn`` must be picklable (a module-level function or a
`functools.partial` of one) and should not raise: record failures in its result.

Local workers never outlive the caller: on Linux each asks the kernel to kill it when its parent
dies (``PR_SET_PDEATHSIG``), so a SIGKILLed run leaves no worker writing behind it; workers
ignore SIGINT, and on Ctrl-C the caller kills them at once and re-raises ``KeyboardInterrupt``
(what finished before is kept by ``on_done``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
BACKENDS = ("process", "ray")


def _call(fn, task):
    return fn(task)


def _worker_init() -> None:
    """Die with the parent (Linux), and leave Ctrl-C to the parent."""
    import signal
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)


def execute(
    fn: Callable,
    tasks: Iterable,
    on_done: Callable,
    backend: str = "process",
    workers: int = 1,
    address: str | None = None,
) -> None:
    tasks = list(tasks)
    if not tasks:
        return
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            runtime = {"env_vars": dict.fromkeys(THREAD_VARS, "1")}
            if address:
                ray.init(address=address, runtime_env=runtime)
            else:
                ray.init(num_cpus=workers, runtime_env=runtime, include_dashboard=False)
        remote = ray.remote(num_cpus=1)(_call)
        pending = [remote.remote(fn, t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            on_done(ray.get(done[0]))
        return
    if backend != "process":
        from wl_envs.errors import UnknownNameError

        raise UnknownNameError("backend", backend, BACKENDS)
    if workers <= 1:
        for t in tasks:
            on_done(fn(t))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update(dict.fromkeys(THREAD_VARS, "1"))  # inherited by the spawned workers
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_worker_init)
        try:
            futures = [pool.submit(fn, t) for t in tasks]
            for f in as_completed(futures):
                on_done(f.result())
        except BaseException:
            for p in list(getattr(pool, "_processes", {}).values()):  # stop now, not after the running tasks
                p.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def execute_all(fn: Callable, tasks: Iterable, workers: int = 1, desc: str = "tasks") -> list:
    """`execute` on the local process pool with a progress bar (tqdm): every task's result, in
    completion order."""
    from tqdm import tqdm

    tasks = list(tasks)
    results: list = []
    with tqdm(total=len(tasks), desc=desc) as bar:

        def done(result) -> None:
            results.append(result)
            bar.update()

        execute(fn, tasks, done, workers=workers)
    return results
