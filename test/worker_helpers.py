"""
A design worker for tests that need its answers, on a machine whose cores may all be busy.

The worker runs at SCHED_IDLE: with the test workers on every core it can go without CPU for
tens of seconds, and DesignWorker.design then leaves the design to the caller (the node's
behaviour, tested in test/node/test_design_worker.py). Tests that check what the worker
itself does take it back to the normal policy once its initializer has set SCHED_IDLE (root,
as in CI; elsewhere they wait for it, starved or not). No ROS import.
"""

import contextlib
import os
import time

from peis_ros.node.compat import pool_processes
from peis_ros.node.design_worker import DesignWorker

__all__ = ['worker_on_the_cpu', 'idle_worker_process', 'WORKER_WAIT_S']

# How long (s) a test waits for the worker's start and for each of its answers.
WORKER_WAIT_S = 300.0


def idle_worker_process(worker: DesignWorker, timeout_s: float = WORKER_WAIT_S):
    """Return the started ``worker``'s process once its initializer has made it SCHED_IDLE."""
    deadline = time.monotonic() + timeout_s
    while True:
        processes = pool_processes(worker._pool)
        if processes and os.sched_getscheduler(processes[0].pid) == os.SCHED_IDLE:
            return processes[0]
        assert time.monotonic() < deadline, 'the design worker never went to SCHED_IDLE'
        time.sleep(0.02)


@contextlib.contextmanager
def worker_on_the_cpu():
    """Yield a started DesignWorker that answers every design itself (never left over)."""
    worker = DesignWorker(timeout_s=WORKER_WAIT_S, starved_after_s=WORKER_WAIT_S)
    try:
        worker.start()
        process = idle_worker_process(worker)
        with contextlib.suppress(PermissionError):
            os.sched_setscheduler(process.pid, os.SCHED_OTHER, os.sched_param(0))
        yield worker
    finally:
        worker.close()
