"""A run killed outright (SIGKILL) leaves no worker process behind (nerfgym.workers)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

# the parent: two stage workers that would sleep for a minute, as Stages.run_many runs a protocol's experiments
PARENT = """
import functools, sys, time
from pathlib import Path
from nerfgym.experiments.stages import Stages
Stages(Path(sys.argv[1]), quiet=True).run_many([(name, {}, functools.partial(time.sleep, 60)) for name in "ab"])
"""


def kill_and_check(cmd: list[str], workers: int, wait: float, match: str = "multiprocessing",
                   grace: float = 10.0) -> None:
    """Start ``cmd``, wait (at most ``wait`` s) until it has ``workers`` descendant processes whose command line
    holds ``match``, SIGKILL it, and check that every one of its descendants is gone within ``grace`` s."""
    parent = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + wait
        children: list[psutil.Process] = []
        while len(children) < workers:
            assert parent.poll() is None, f"{cmd} ended (rc {parent.returncode}) before it started its workers"
            assert time.monotonic() < deadline, f"{cmd} started {len(children)} of {workers} workers in {wait} s"
            time.sleep(0.5)
            children = [c for c in psutil.Process(parent.pid).children(recursive=True)
                        if match in " ".join(c.cmdline())]
        everyone = psutil.Process(parent.pid).children(recursive=True)
        time.sleep(1.0)  # the workers are set up and waiting on their tasks
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        gone, alive = psutil.wait_procs(everyone, timeout=grace)
        assert not alive, f"{len(alive)} of {len(everyone)} children outlived their killed parent: {alive}"
    finally:
        for c in psutil.Process().children(recursive=True):
            c.kill()


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_killed_stages_leave_no_worker(tmp_path):
    kill_and_check([sys.executable, "-c", PARENT, str(tmp_path)], workers=2, wait=60)


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_killed_reproduce_leaves_no_worker(tmp_path):
    """As a user would: ``nerfgym reproduce --tiny`` killed once its experiments run in their workers."""
    kill_and_check([sys.executable, "-m", "nerfgym", "reproduce", "--tiny", "--out", str(tmp_path), "--quiet"],
                   workers=2, wait=600)
