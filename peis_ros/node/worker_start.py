"""
How the design worker process starts: at the lowest priority before it imports the designs.

:func:`start_worker` is the initializer of :class:`peis_ros.node.design_worker.DesignWorker`'s
pool. The worker process imports the initializer's module before running it, and the pool's
tasks' module (the designs: scipy, a second of CPU) only after: so this module imports
nothing but the standard library, and the worker is at idle priority before its heavy
imports. Imported at the node's priority, in the node's session (the CPU is shared between
sessions first: Linux's autogroup), they took about half of the node's CPU share on a busy
machine for tens of seconds after its start (docs/benchmarks.md, issue 25).
"""

import contextlib
import ctypes
import os
import signal

__all__ = ['start_worker', 'WORKER_NICE', 'LEFT_TO_THE_NODE']

# Niceness of the worker process and of its scheduling group (19 is the lowest priority).
WORKER_NICE = 19
# The signals the worker leaves to the node (blocked from its start to its initializer).
LEFT_TO_THE_NODE = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1


def start_worker() -> None:
    """Initialize the worker process: leave signals to the node, die with it, yield the CPU."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    # Started with them blocked (DesignWorker._worker_environment): one sent meanwhile is
    # dropped now.
    if hasattr(signal, 'pthread_sigmask'):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, LEFT_TO_THE_NODE)
    # Background work, from before the imports on: on a busy machine the node's samples (and
    # whatever else runs) go first; the caller of the retune waits a little longer instead.
    # SCHED_IDLE, not just nice 19: the kernel preempts an idle-policy task as soon as any
    # other wakes up, while a nice 19 one may finish its time slice (milliseconds) first.
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        with contextlib.suppress(OSError):
            os.nice(WORKER_NICE)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the pool's pipes end the worker instead
        pass
