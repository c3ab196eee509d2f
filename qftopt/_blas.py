"""One BLAS thread while any synthesis runs, safe for concurrent calls from several threads.

``threadpoolctl.threadpool_limits`` changes a process-wide setting: a context manager per call
would let the first of two concurrent calls (a sweep on a thread pool) restore the threaded BLAS
while the second is still solving, and the second's iterates would then depend on the summation
order of a threaded BLAS, that is on timing. :func:`single_blas_thread` counts the calls inside it:
the limit is set by the first to enter and restored by the last to leave. (OpenBLAS ignores a
raise of its thread count requested from a worker thread: when the last call to leave runs in a
worker thread, the process may keep one BLAS thread afterwards. Results never depend on it.)
"""
from __future__ import annotations

import contextlib
import threading
from typing import Iterator

__all__ = ["single_blas_thread", "single_blas_threaded"]

_lock = threading.Lock()
_depth = 0
_limiter = None


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with one BLAS thread (nested and concurrent uses share one limit).

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> with single_blas_thread():
    ...     with single_blas_thread():
    ...         inner = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    >>> all(n == 1 for n in inner)
    True
    """
    global _depth, _limiter
    from threadpoolctl import threadpool_limits

    with _lock:
        if _depth == 0:
            # entered as a context manager (constructing threadpool_limits alone was measured not to
            # apply the limit when called from a worker thread)
            stack = contextlib.ExitStack()
            stack.enter_context(threadpool_limits(limits=1, user_api="blas"))
            _limiter = stack
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and _limiter is not None:
                _limiter.close()
                _limiter = None


def single_blas_threaded(func):
    """Decorator: ``func`` runs inside :func:`single_blas_thread` (same results whatever the core count).

    Examples
    --------
    >>> @single_blas_threaded
    ... def f(x):
    ...     return x + 1
    >>> f(1)
    2
    """
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with single_blas_thread():
            return func(*args, **kwargs)

    return wrapper
