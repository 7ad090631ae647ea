"""
The design worker's place on the CPU: the lowest priority, from its start (its imports) on.

Its start imported the designs (a second of CPU) at the node's priority, in the node's
session: on a busy machine that took the node's CPU share (docs/benchmarks.md, issue 25).
"""

import os
import subprocess
import sys

from peis_ros.config.plan import ShaperConfig
from peis_ros.node.compat import pool_processes
from peis_ros.node.design_worker import DesignWorker
from peis_ros.node.worker_start import start_worker


def test_the_worker_runs_at_the_lowest_priority():
    worker = DesignWorker()
    try:
        worker.start()
        train = worker.design(ShaperConfig.defaults(humps=2))
        assert train is not None and train.name == 'pei2', train
        [process] = pool_processes(worker._pool)
        assert os.sched_getscheduler(process.pid) == os.SCHED_IDLE
    finally:
        worker.close()


def test_the_worker_is_idle_priority_before_it_imports_the_designs():
    # The initializer's module imports nothing heavy: it is imported (and run) first.
    code = ('import sys; from peis_ros.node import worker_start; '
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy') "
            "or m.startswith('peis_ros.config') or m.startswith('peis_ros.core')))")
    assert subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=True).stdout.strip() == '[]'
    assert DesignWorker._new_pool()._initializer is start_worker
