#!/usr/bin/env python3
"""
The peis_shaper node with a trace of what its parameter thread does per call (a bench tool).

Runs :func:`peis_ros.node.shaper_node.main` with the node's retune path wrapped: every span (a
parameter request from its first callback to its last, the design, the wait for the worker,
the discretization, the swap under the lock, the republishing of the shaper, the log line)
is recorded with its thread and its start and end on the system clock (``time.time_ns``, the
clock of the output stamps), and written as JSON to the file ``BENCH_TRACE`` names when the
node ends. bench/bench_node.py (``--trace``) runs the node under test with it and charges the
ticks missed during each kind of span to it. Only what the tree under test has is wrapped (a
``--baseline`` tree may lack some of it). The wrappers cost a few microseconds per span, in
the parameter thread only: the ticks are not wrapped.

Every Python thread gets its name as the kernel's name of the thread (``/proc/<pid>/task/
<tid>/comm``, 15 characters: 'peis_shaper par' is the parameter thread), so that
bench/bench_load.py can charge CPU time to each thread; the main thread is the samples'.
With ``BENCH_TRACE``, the passes of the garbage collector are spans too (in whichever thread
they ran), and every sample callback's wall and thread CPU time is kept. With
``BENCH_PROFILE`` set to a file name, the parameter thread runs under cProfile and its
stats are written there when it ends (bench/bench_load.py ``--trace``).
"""

import atexit
import cProfile
import ctypes
import functools
import gc
import json
import os
import sys
import threading
import time

SPANS = []
# With BENCH_TRACE: every sample callback's start (time.time_ns), wall and thread CPU time
# (ns), and kind (0 a tick, 1 an input).
SAMPLES = []


def _record(name, start_ns, end_ns, cpu_ns):
    SPANS.append((name, threading.current_thread().name, start_ns, end_ns, cpu_ns))


def _wrap(owner, attribute, name):
    """Record every call of ``owner.attribute`` as a span called ``name``."""
    function = getattr(owner, attribute, None)
    if function is None:
        return
    if isinstance(function, staticmethod):
        function = function.__func__

    @functools.wraps(function)
    def traced(*args, **kwargs):
        start, cpu = time.time_ns(), time.thread_time_ns()
        try:
            return function(*args, **kwargs)
        finally:
            _record(name, start, time.time_ns(), time.thread_time_ns() - cpu)
    setattr(owner, attribute, traced)


_PR_SET_NAME = 15


def _name_os_thread(name):
    """Give the calling thread ``name`` (its first 15 bytes) as its kernel name."""
    try:
        ctypes.CDLL(None).prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):  # not Linux
        pass


def _name_threads():
    """Name every Python thread started from now on after its threading name."""
    bootstrap = threading.Thread._bootstrap_inner

    def named(self):
        _name_os_thread(self.name)
        return bootstrap(self)
    threading.Thread._bootstrap_inner = named


def _profile_parameter_thread(parameter_host):
    """Run the parameter thread under cProfile; write its stats to BENCH_PROFILE at its end."""
    path = os.environ.get('BENCH_PROFILE')
    if not path:
        return
    serve = parameter_host.ParameterHost._serve

    def profiled(self):
        # On the thread's CPU clock: time spent waiting (for the GIL, the worker) is not its.
        profile = cProfile.Profile(time.thread_time)
        try:
            return profile.runcall(serve, self)
        finally:
            profile.dump_stats(path)
    parameter_host.ParameterHost._serve = profiled


def _nice_parameter_thread(parameter_host, nice):
    """Run the parameter thread at niceness ``nice`` (Linux: a thread's own priority)."""
    serve = parameter_host.ParameterHost._serve

    def niced(self):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
        return serve(self)
    parameter_host.ParameterHost._serve = niced


def _serve_parameters_inline():
    """Leave the parameter services with the node: its executor (the samples') serves them."""
    from peis_ros.node import compat

    def create_service(self, *args, **kwargs):
        kwargs['callback_group'] = self._callback_group
        return self._node.create_service(*args, **kwargs)
    compat.ServiceNode.create_service = create_service


def _account(owner, attribute, kind):
    """Record the start, wall and thread CPU time (ns) and ``kind`` of each ``owner.attribute``."""
    function = getattr(owner, attribute)
    append, thread_ns, wall_ns = SAMPLES.append, time.thread_time_ns, time.time_ns

    @functools.wraps(function)
    def accounted(*args):
        start, cpu = wall_ns(), thread_ns()
        try:
            return function(*args)
        finally:
            append((start, wall_ns() - start, thread_ns() - cpu, kind))
    setattr(owner, attribute, accounted)


def _trace_collections():
    """Record every pass of the cyclic garbage collector as a span (its generation, thread)."""
    started = {}

    def callback(phase, info):
        key = threading.get_ident()
        if phase == 'start':
            started[key] = (time.time_ns(), time.thread_time_ns())
        elif key in started:
            start, cpu = started.pop(key)
            _record(f'gc generation {info["generation"]}', start, time.time_ns(),
                    time.thread_time_ns() - cpu)
    gc.callbacks.append(callback)


def _install():
    from peis_ros.config import plan as config
    from peis_ros.node import design_worker
    from peis_ros.node import parameter_host
    from peis_ros.node import shaper_node
    _name_threads()
    if os.environ.get('BENCH_SWITCH_INTERVAL_S'):  # bench_load.py --switch-interval-variant
        parameter_host.SWITCH_INTERVAL_S = float(os.environ['BENCH_SWITCH_INTERVAL_S'])
        sys.setswitchinterval(parameter_host.SWITCH_INTERVAL_S)
    _profile_parameter_thread(parameter_host)
    if os.environ.get('BENCH_PARAMETER_NICE'):  # bench_load.py --parameter-nice-variant
        _nice_parameter_thread(parameter_host, int(os.environ['BENCH_PARAMETER_NICE']))
    if os.environ.get('BENCH_INLINE_PARAMETERS'):  # bench_load.py --inline-parameters-variant
        _serve_parameters_inline()
    if os.environ.get('BENCH_NO_WORKER_START'):  # bench_load.py --no-worker-variant
        design_worker.DesignWorker.start = lambda self: None  # started by a first design only
    changes = parameter_host.ParameterChanges
    _wrap(changes, '_convert', 'request: convert')
    _wrap(changes, '_check', 'request: check (design)')
    _wrap(changes, '_apply', 'request: apply')
    node = shaper_node.ShaperNode
    if os.environ.get('BENCH_TRACE'):
        _trace_collections()
        _account(node, '_on_tick', 0)
        _account(node, '_on_input', 1)
    _wrap(node, '_design_of', 'design_of')
    _wrap(node, '_apply_design', 'apply_design')
    _wrap(node, '_set_channel_shapers', 'swap (under the lock)')
    _wrap(node, '_publish_shaper', 'publish_shaper')
    _wrap(node, '_log', 'log')
    _wrap(design_worker.DesignWorker, 'design', 'worker round trip')
    _wrap(design_worker.DesignCache, '_build', 'build (worker + realize)')
    from rclpy.parameter_service import ParameterService
    for attribute in ('_list_parameters_callback', '_describe_parameters_callback',
                      '_get_parameters_callback', '_set_parameters_callback',
                      '_set_parameters_atomically_callback'):
        _wrap(ParameterService, attribute, f'rclpy service: {attribute[1:-9]}')
    from rclpy.node import Node
    _wrap(Node, 'set_parameters_atomically', 'rclpy: set_parameters_atomically')
    for module in (design_worker, config):
        if hasattr(module, 'realize'):
            _wrap(module, 'realize', 'realize (discretize)')


def _dump():
    path = os.environ.get('BENCH_TRACE')
    if path:
        with open(path, 'w') as out:
            json.dump({'spans': SPANS, 'samples': SAMPLES,
                       'switch_interval_s': sys.getswitchinterval()}, out)


def main():
    """Run the node with the trace; write it at exit."""
    _install()
    atexit.register(_dump)
    from peis_ros.node import shaper_main
    return shaper_main.main()


if __name__ == '__main__':
    sys.exit(main())
