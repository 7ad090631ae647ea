"""
How the peis_shaper node is spun: its executor, chosen by the ``executor`` parameter.

rclpy's internals this relies on are in :mod:`peis_ros.node.compat`.
"""

import signal
import sys
from typing import Callable, Optional, Sequence

from peis_ros.config.schema import ConfigError
from peis_ros.node import process_life
from peis_ros.node.compat import new_single_threaded_executor, spin_events_once
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import get_current_signal_handlers_options, install_signal_handlers
from rclpy.signals import SignalHandlerOptions, uninstall_signal_handlers

__all__ = ['add_node_signals_held', 'run_node', 'spin', 'EXECUTORS', 'DEFAULT_EXECUTOR']

# The executors spin() runs (the choices of the ``executor`` parameter).
EXECUTORS = ('single_threaded', 'events')
# The executor of the samples unless the ``executor`` parameter says otherwise: at 1 kHz
# rclpy's SingleThreadedExecutor takes a core for its own wake-ups, the events executor about
# half of that (docs/benchmarks.md, workloads).
DEFAULT_EXECUTOR = 'events'


def run_node(name: str, build: Callable[[], Node], run: Callable[[Node], None],
             args: Optional[Sequence[str]] = None) -> int:
    """
    Start ROS, build a node with ``build()`` and ``run(node)`` it until SIGINT/SIGTERM.

    The whole life of a peis_ros node process, shared by its executables. Returns the exit
    code: 0 for the end asked for (any number of signals, at any moment: see process_life);
    1 when ROS cannot start (a bad argument or params file) or the node refuses its
    parameters (ConfigError, logged FATAL under ``name``).
    """
    process_life.take_signals()
    try:
        rclpy.init(args=args)
    except Exception as error:  # rcl's argument or params-file parse error
        print(f'{name}: cannot start ROS: {error}', file=sys.stderr)
        return 1
    process_life.ros_started()
    node = None
    try:
        node = build()
        run(node)
    except ConfigError as error:
        rclpy.logging.get_logger(name).fatal(f'refusing to start: {error}')
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A signal shut the context down while the node was being built: the end asked for.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def spin(node: Node, executor_name: str = DEFAULT_EXECUTOR) -> None:
    """
    Spin ``node`` with the executor ``executor_name`` (one of EXECUTORS) until shutdown.

    events (the default) spins rclpy.experimental.EventsExecutor through spin_once loops:
    its spin() runs no callbacks in this rclpy (peis_ros.node.compat; test/node/test_compat.py
    notices
    when a release fixes it). single_threaded is rclpy's SingleThreadedExecutor.spin().
    """
    if executor_name not in EXECUTORS:
        raise ValueError(f'executor {executor_name!r} is not one of {", ".join(EXECUTORS)}')
    context = node.context
    try:
        if executor_name == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=context)
        else:
            executor = new_single_threaded_executor(context)
    except Exception:
        if context.ok():
            raise
        return
    try:
        if executor_name == 'events':
            add_node_signals_held(executor, node)
            while context.ok():
                spin_events_once(executor)
        else:
            executor.add_node(node)
            executor.spin()
    except Exception:
        # rclpy's signal handler shuts the context down from its own thread, wherever the
        # executor is (in its wait, in a callback's publish): the error that follows is the
        # end asked for, not a failure.
        if context.ok():
            raise
    finally:
        executor.shutdown()


def add_node_signals_held(executor, node: Node) -> None:
    """
    Add ``node`` to an events executor; a first pass registers its entities, signals held.

    rclpy's signal handler shuts the context down from a thread of its own. If that happens
    while the executor's first pass registers the node's entities, the wait set it makes for
    a QoS event handler (a Waitable) fails on the dead context after the handlers before it
    were registered but before the executor records them: its shutdown() then leaves their
    callbacks behind and its destruction aborts the process ("Destroying callback manager
    with callbacks remaining", exit -6; docs/reliability.md). So, in a process whose Python
    handlers are process_life's, rclpy's handlers are taken out for that pass. Uninstalling
    them ends rclpy's thread: no shutdown comes from it afterwards, and a signal it had not
    acted on yet is dropped, also one that came before the uninstall (its thread woken but not
    yet run: on a loaded machine, milliseconds). process_life's handler, which rclpy calls
    after its own, notes every signal; once rclpy's handlers are back, if the context is
    still up, the signals noted so far are raised again: rclpy then ends the spin as for any
    signal. Elsewhere the node is added as it is. Used by spin and by the parameter thread's
    executor (parameter_host), before that thread starts.
    """
    options = get_current_signal_handlers_options()
    if options != SignalHandlerOptions.ALL or not process_life.signals_taken():
        executor.add_node(node)
        return
    try:
        uninstall_signal_handlers()
        try:
            if node.context.ok():
                executor.add_node(node)
                # The registration is queued first: a pass without waiting runs it.
                spin_events_once(executor, timeout_sec=0.0)
        finally:
            install_signal_handlers(options)
    finally:
        # Up means that no signal noted so far was acted on (rclpy shuts every context down).
        if node.context.ok():
            for number in process_life.signals_received():
                signal.raise_signal(number)
