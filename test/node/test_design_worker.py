"""
The design worker's place on the CPU: the lowest priority, from its start (its imports) on.

Its start imported the designs (a second of CPU) at the node's priority, in the node's
session: on a busy machine that took the node's CPU share (docs/benchmarks.md, issue 25).
"""

import concurrent.futures
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from peis_ros.config.plan import build_shaper, ShaperConfig
from peis_ros.node.design_worker import DesignCache, DesignWorker
from peis_ros.node.worker_start import start_worker
from worker_helpers import idle_worker_process, WORKER_WAIT_S


def test_the_worker_runs_at_the_lowest_priority():
    # Polled, not asked for a design: on a machine whose every core is busy an idle-priority
    # worker gets no CPU (the next test), while its initializer runs at the node's priority.
    worker = DesignWorker()
    try:
        worker.start()
        assert os.sched_getscheduler(idle_worker_process(worker, 60.0).pid) == os.SCHED_IDLE
    finally:
        worker.close()


def test_a_starved_worker_leaves_the_design_to_the_caller():
    # A stopped worker gets no CPU, as an idle-priority one on a machine with no idle core:
    # the caller designs, after STARVED_AFTER_S, and the design is the caller's own.
    worker = DesignWorker(starved_after_s=0.3)
    cache = DesignCache(1e-3, worker)
    config = ShaperConfig.defaults(humps=2)
    try:
        worker.start()
        process = idle_worker_process(worker)
        os.kill(process.pid, signal.SIGSTOP)
        try:
            start = time.monotonic()
            assert worker.design(config, 1e-3) is None
            waited = time.monotonic() - start
            assert 0.3 <= waited < 10.0, waited
            assert (worker.designs, worker.starved, worker.failures) == (1, 1, 0)
            # Behind: the next requests are the caller's at once, none queued in the worker.
            design = cache.design(config)
            for zeta in (0.02, 0.03):
                assert worker.design(config._replace(zeta=zeta), 1e-3) is None
            assert (worker.designs, worker.starved) == (1, 4)
        finally:
            os.kill(process.pid, signal.SIGCONT)
        expected = build_shaper(config, 1e-3)
        assert np.array_equal(design.train.times, expected.train.times)
        assert np.array_equal(design.train.amplitudes, expected.train.amplitudes)
        # Once the request it was behind on is done, the worker designs again. (Back at the
        # normal policy, root as in CI: at SCHED_IDLE it may wait for busy cores.)
        with contextlib.suppress(PermissionError):
            os.sched_setscheduler(process.pid, os.SCHED_OTHER, os.sched_param(0))
        [behind] = worker._abandoned
        behind.result(WORKER_WAIT_S)
        train = worker.design(ShaperConfig.defaults(humps=3), 1e-3)
        assert train is not None and train.name == 'pei3', train
        assert (worker.designs, worker.starved, worker.failures) == (2, 4, 0)
    finally:
        worker.close()


def test_a_worker_killed_with_a_request_queued_raises_nowhere(monkeypatch):
    # The worker dies (the OOM killer, a kill -9) while a starved request is queued: the
    # pool's manager thread fails it, with no error in any thread, and the next request
    # starts a new worker.
    errors = []
    monkeypatch.setattr(threading, 'excepthook', errors.append)
    worker = DesignWorker(starved_after_s=0.3)
    try:
        worker.start()
        process = idle_worker_process(worker)
        os.kill(process.pid, signal.SIGSTOP)
        assert worker.design(ShaperConfig.defaults(humps=2), 1e-3) is None
        manager = worker._pool._executor_manager_thread
        process.kill()
        manager.join(10.0)
        assert not manager.is_alive()
        assert [f'{e.thread.name}: {e.exc_value!r}' for e in errors] == []
    finally:
        worker.close()


def _answered_after(delay_s, worker_cpu_s):
    """Return what DesignWorker._answer gives for an answer after ``delay_s`` (s)."""
    worker = DesignWorker(timeout_s=5.0, starved_after_s=0.1)
    worker._worker_cpu_s = worker_cpu_s
    future = concurrent.futures.Future()
    timer = threading.Timer(delay_s, future.set_result, ('answer',))
    timer.start()
    try:
        return worker._answer(future)
    finally:
        timer.cancel()


def _cpu_at_share(share, first_s=0.0):
    """Return a worker CPU clock (s) that runs at ``share`` of a CPU after ``first_s`` at 1."""
    start = time.monotonic()

    def cpu_s():
        elapsed = time.monotonic() - start
        return min(elapsed, first_s) + share * max(elapsed - first_s, 0.0)
    return cpu_s


def test_a_slow_design_is_not_a_starved_one():
    # A worker on the CPU the whole time is waited for, window after window.
    assert _answered_after(0.5, time.monotonic) == 'answer'
    # One with no CPU is starved; where its CPU cannot be read, the timeout holds.
    assert _answered_after(0.5, lambda: 1.0) is None
    assert _answered_after(0.5, lambda: None) == 'answer'
    # The share counts since the request, not per window: a trickle of 15 % (above the 10 %
    # a per-window rule allowed) is starved, and so is a worker that had a core for 0.15 s
    # and then none; 40 % is only slow.
    assert _answered_after(0.5, _cpu_at_share(0.15)) is None
    assert _answered_after(1.0, _cpu_at_share(0.0, first_s=0.15)) is None
    assert _answered_after(0.5, _cpu_at_share(0.4)) == 'answer'


def test_the_worker_is_idle_priority_before_it_imports_the_designs():
    # The initializer's module imports nothing heavy: it is imported (and run) first.
    code = ('import sys; from peis_ros.node import worker_start; '
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy') "
            "or m.startswith('peis_ros.config') or m.startswith('peis_ros.core')))")
    assert subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=True).stdout.strip() == '[]'
    assert DesignWorker._new_pool()._initializer is start_worker
