"""
The design worker's place on the CPU: a session of its own, the lowest priority once started.

In the node's session its start (a second of CPU importing the designs, at the node's
priority) took the node's CPU share on a busy machine (docs/benchmarks.md, issue 25).
"""

import os

from peis_ros.config.plan import ShaperConfig
from peis_ros.node.compat import pool_processes
from peis_ros.node.design_worker import DesignWorker
from peis_ros.node.worker_start import WORKER_NICE


def test_the_worker_runs_in_its_own_session_at_the_lowest_priority():
    worker = DesignWorker()
    try:
        worker.start()
        train = worker.design(ShaperConfig.defaults(humps=2))
        assert train is not None and train.name == 'pei2', train
        [process] = pool_processes(worker._pool)
        assert os.getsid(process.pid) == process.pid != os.getsid(0)
        assert os.getpgid(process.pid) != os.getpgid(0)
        assert os.sched_getscheduler(process.pid) == os.SCHED_IDLE
        if os.path.exists(f'/proc/{process.pid}/autogroup'):
            with open(f'/proc/{process.pid}/autogroup') as autogroup:
                assert autogroup.read().split()[-1] == str(WORKER_NICE)
    finally:
        worker.close()
