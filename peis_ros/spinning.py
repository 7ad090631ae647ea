"""
How the peis_shaper node is spun: its executor, chosen by the ``executor`` parameter.

rclpy's internals this relies on are in :mod:`peis_ros.compat`.
"""

from peis_ros.compat import new_single_threaded_executor, spin_events_once
from peis_ros.config import EXECUTORS
from rclpy.node import Node

__all__ = ['spin']


def spin(node: Node, executor_name: str = 'single_threaded') -> None:
    """
    Spin ``node`` with the executor ``executor_name`` (one of EXECUTORS) until shutdown.

    events spins rclpy.experimental.EventsExecutor through spin_once loops (its spin() runs
    no callbacks in this rclpy, see peis_ros.compat).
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
        executor.add_node(node)
        if executor_name == 'events':
            while context.ok():
                spin_events_once(executor)
        else:
            executor.spin()
    except Exception:
        # rclpy's signal handler shuts the context down from its own thread, wherever the
        # executor is (in its wait, in a callback's publish): the error that follows is the
        # end asked for, not a failure.
        if context.ok():
            raise
    finally:
        executor.shutdown()
