"""
How the design worker process starts: before it imports the designs (scipy: a second of CPU).

:func:`start_worker` is the initializer of :class:`peis_ros.node.design_worker.DesignWorker`'s
pool. The worker process imports the initializer's module before running it, and the pool's
tasks' module (the designs) only after: so this module imports nothing but the standard
library, and the worker leaves the node's scheduling group before its heavy imports, which
on a busy machine would otherwise take the node's CPU (docs/benchmarks.md, issue 25). The
imports then run at normal priority in the worker's own group (a fair share, the machine's,
not the node's); :func:`yield_the_cpu`, called by the worker's first task once they are
done, drops it to the lowest priority for the designs.
"""

import contextlib
import ctypes
import os
import signal

__all__ = ['start_worker', 'leave_the_node_group', 'yield_the_cpu', 'WORKER_NICE',
           'LEFT_TO_THE_NODE']

# Niceness of the worker process and of its scheduling group (19 is the lowest priority).
WORKER_NICE = 19
# The signals the worker leaves to the node (blocked from its start to its initializer).
LEFT_TO_THE_NODE = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1
_yielded = []


def leave_the_node_group() -> None:
    """
    Put the worker in a session of its own: a scheduling group of its own.

    Linux (autogroup) shares the CPU between sessions first, then between the tasks of each.
    In the node's session, the worker's start (a second of CPU importing the designs, at the
    node's priority, stretched over tens of seconds on a busy machine) took about half of the
    node's share: beside two busy loops the node got about half the CPU of a passthrough
    (docs/benchmarks.md, issue 25). In its own session, what the worker gets is no longer
    the node's.
    """
    with contextlib.suppress(AttributeError, OSError):  # a session leader already; not POSIX
        os.setsid()


def yield_the_cpu() -> None:
    """
    Run the worker at the lowest priority from now on (once its imports are done).

    SCHED_IDLE (else nice 19), and its scheduling group (autogroup) at nice 19: on a busy
    machine the node's samples (and whatever else runs) go first; the caller of a retune
    waits a little longer instead. SCHED_IDLE, not just nice 19: the kernel preempts an
    idle-policy task as soon as any other wakes up, while a nice 19 one may finish its time
    slice (milliseconds) first. Done once; later calls do nothing.
    """
    if _yielded:
        return
    _yielded.append(True)
    with contextlib.suppress(OSError):  # no autogroup (not Linux, or disabled)
        with open('/proc/self/autogroup', 'w') as autogroup:
            autogroup.write(str(WORKER_NICE))
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        with contextlib.suppress(OSError):
            os.nice(WORKER_NICE)


def start_worker() -> None:
    """Initialize the worker process: leave signals and the CPU share to the node, die with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    # Started with them blocked (DesignWorker._worker_environment): one sent meanwhile is
    # dropped now.
    if hasattr(signal, 'pthread_sigmask'):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, LEFT_TO_THE_NODE)
    leave_the_node_group()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the pool's pipes end the worker instead
        pass
