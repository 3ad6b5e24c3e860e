"""Worker processes that end with their parent: a run killed with SIGKILL leaves nothing running.

A process pool's workers wait on their parent's queue, and a parent killed outright never tells them to stop, so
they would idle on, holding their memory. Each worker here watches its parent from a daemon thread and exits when
the parent is gone (its parent process id changes). A thread, not Linux's ``PR_SET_PDEATHSIG``, so that it works on
every platform; a worker busy in numba or torch releases the GIL often enough to notice within a second.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

WATCH_SECONDS = 0.5  # how often a worker looks for its parent


def die_with_parent(parent: int) -> None:
    """Exit this process (at once, without clean-up) as soon as process ``parent`` is no longer its parent."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="nerfgym-die-with-parent", daemon=True).start()


def one_thread(parent: int) -> None:
    """A stage worker's set-up: it ends with its parent (:func:`die_with_parent`), and runs one torch and one numba
    thread, so that its numbers do not depend on how many workers run at once."""
    die_with_parent(parent)  # first: the imports take seconds
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` spawned processes, each set up by :func:`one_thread`."""
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=one_thread,
                               initargs=(os.getpid(),))
