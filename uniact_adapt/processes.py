"""Worker processes for simulating one seed at a time (`collect`, `eval`)."""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor


def _start(initializer: Callable, initargs: tuple) -> None:
    # Ctrl-C is the parent's to handle: it stops submitting and shuts the pool down.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    initializer(*initargs)


def forked_pool(workers: int, initializer: Callable, initargs: tuple = ()) -> ProcessPoolExecutor:
    """A pool of `workers` forked processes, each set up by `initializer(*initargs)`. Forked, so
    workers start in milliseconds and need none of the parent's heavy imports again."""
    return ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("fork"), initializer=_start, initargs=(initializer, initargs)
    )
