"""One BLAS thread for the simulator and the sweep workers (issue: simulator speed).

The closed loop, its metrics and a sweep worker are single-threaded by design (a sweep runs one
process per core). NumPy's OpenBLAS starts a pool of worker threads, one per core, and after a
multi-threaded call (the design's Riccati and Kalman solutions, the NumPy plant's products)
they spin on the other cores for a while: their CPU time counts against the run and takes the
cores other sweep workers need. Measured (`python -m host sweep`, 400 l-curves runs, 1 worker,
2-core machine): 5.79 s of CPU for 8.2 s wall with the default pool, 4.21 s for 5.0 s with one
thread.

- :func:`env_single_thread` sets the thread-count variables of the BLAS/OpenMP libraries to 1
  before NumPy is first imported (``python -m host`` / ``nwmr`` for SIMULATOR_COMMANDS,
  bench/bench_sweep.py), so OpenBLAS starts no pool at all. A variable the user set is left
  as it is.
- :func:`single_thread` limits an already loaded BLAS to one thread through its own API
  (threadpoolctl), once per process: what a sweep worker does first (a local pool worker or a
  Dask worker, whose process may have imported NumPy before the first chunk came).
"""
from __future__ import annotations

import os
import sys

#: the thread-count variables of OpenBLAS (numpy's and scipy's wheels), OpenMP, MKL, BLIS and
#: Accelerate
ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
            "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")

#: the `python -m host` commands that run the simulator (one process, one thread by design; a
#: sweep's pool workers inherit the setting); the others keep NumPy's default
SIMULATOR_COMMANDS = ("simulate", "report", "sweep", "pil", "twin")

_LIMITED: bool | None = None          # single_thread's result, once per process


def env_single_thread(environ=None) -> bool:
    """Sets every ENV_VARS entry the user did not set to "1" (in os.environ by default).
    Takes effect for a BLAS loaded after this call (and in child processes). Returns True when
    NumPy was not imported yet, i.e. when its BLAS will read them."""
    env = os.environ if environ is None else environ
    for name in ENV_VARS:
        env.setdefault(name, "1")
    return "numpy" not in sys.modules


def single_thread() -> bool:
    """Once per process: the environment as env_single_thread sets it and, when NumPy (hence
    its BLAS) is already loaded, every loaded BLAS limited to one thread through threadpoolctl.
    Returns whether the BLAS of this process runs one thread (False: threadpoolctl missing and
    NumPy loaded before, so its pool stays as it started)."""
    global _LIMITED
    if _LIMITED is None:
        if env_single_thread():
            _LIMITED = True
        else:
            try:
                from threadpoolctl import threadpool_limits
            except ImportError:
                _LIMITED = False
            else:
                threadpool_limits(limits=1, user_api="blas")
                _LIMITED = True
    return _LIMITED


def blas_threads() -> int | None:
    """The largest thread count of the BLAS libraries loaded in this process (threadpoolctl),
    None without threadpoolctl or without a loaded BLAS. For tests and the bench."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    counts = [int(i["num_threads"]) for i in threadpool_info() if i.get("user_api") == "blas"]
    return max(counts) if counts else None


def one_thread():
    """A context manager: the loaded BLAS libraries run one thread inside it and get their
    thread count back after it (threadpoolctl, which looks the libraries up again each time,
    ~1 ms: SciPy's own OpenBLAS loads with the first design; a no-op without threadpoolctl or
    once single_thread has limited the process). For a library caller of the simulator whose
    own NumPy work may want the pool (a notebook): host.sim.fast.design wraps a design in it,
    the one multi-threaded BLAS work of a C-plant run (the loop and the metrics make no
    multi-threaded call)."""
    import contextlib

    if _LIMITED:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
