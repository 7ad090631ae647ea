"""
Every place peis_ros reaches into rclpy's or the standard library's internals, in one module.

Each workaround names the behaviour it works around; test/node/test_compat.py checks that
behaviour and fails loudly when an rclpy (or Python) upgrade changes it, so an upgrade shows
which workaround can go or must change. rclpy is imported inside the functions only: the
design worker imports this module (for :func:`pool_processes`) and must not import ROS.
"""

import concurrent.futures
import sys
from typing import Callable, List

__all__ = ['pool_processes', 'shut_down_pool', 'guard_clock_subscription',
           'new_single_threaded_executor', 'ServiceNode', 'spin_events_once',
           'EVENTS_SPIN_TIMEOUT_S', 'parameter_overrides']

# rclpy.experimental.EventsExecutor: spin_once timeout (s) of the loops that spin it.
EVENTS_SPIN_TIMEOUT_S = 0.1


def pool_processes(pool: concurrent.futures.ProcessPoolExecutor) -> List:
    """
    Return the worker processes (multiprocessing.Process) of ``pool``; [] if unknown.

    Works around: ProcessPoolExecutor has no public way to reach its workers, and its
    ``shutdown`` waits for a running task (it cannot end a design in progress). The pool keeps
    them in the private ``_processes`` dict (pid -> Process).
    """
    return list((getattr(pool, '_processes', None) or {}).values())


def shut_down_pool(pool: concurrent.futures.ProcessPoolExecutor, timeout_s: float) -> None:
    """
    Shut ``pool`` down without waiting for its tasks, then wait ``timeout_s`` for its manager.

    Works around: CPython 3.11/3.12's exit hook (``concurrent.futures.process._python_exit``)
    writes to the wakeup pipe of every pool whose manager thread is still registered, without
    the lock the manager thread closes that pipe under: a pool shut down with ``wait=False``
    just before the interpreter exits can print ``OSError: [Errno 9] Bad file descriptor``
    with a traceback. Once the manager thread has ended (its workers killed, it ends within
    milliseconds) the pipe is marked closed and the hook skips it. ``shutdown(wait=True)``
    cannot be used: it waits for a running task. The thread is the private
    ``_executor_manager_thread`` (``shutdown`` clears it, so it is read first).
    """
    manager = getattr(pool, '_executor_manager_thread', None)
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(timeout_s)


def parameter_overrides(node) -> dict:
    """
    Return the parameters given to ``node`` (params files, -p, overrides): name -> Parameter.

    Works around: rclpy has no public way to list the given parameters before they are
    declared. Its public route, ``automatically_declare_parameters_from_overrides``, declares
    every override statically typed from its value, and an empty list in a params file
    (``joints: []``, which rcl reads as "not set") makes it raise ValueError inside
    ``Node.__init__``. The overrides rclpy read are in the private
    ``Node._parameter_overrides`` (name -> Parameter); read it before any declaration.
    """
    return dict(getattr(node, '_parameter_overrides', None) or {})


def guard_clock_subscription(node, reject: Callable[[object], bool]) -> bool:
    """
    Wrap the callback of ``node``'s /clock subscription to drop the messages ``reject`` picks.

    A message ``reject`` returns True for is not passed on. Return False when the
    subscription cannot be found (no use_sim_time).

    Works around: rclpy's TimeSource turns every /clock message into an rclpy Time, which
    raises ValueError for a negative time, out of the executor, ending the node. The
    subscription is the private ``node._time_source._clock_sub``, its callback attribute
    ``callback``.
    """
    subscription = getattr(getattr(node, '_time_source', None), '_clock_sub', None)
    if subscription is None or not callable(getattr(subscription, 'callback', None)):
        return False
    take = subscription.callback

    def guarded(msg) -> None:
        if not reject(msg):
            take(msg)
    subscription.callback = guarded
    return True


def new_single_threaded_executor(context):
    """
    Return ``rclpy.executors.SingleThreadedExecutor(context=context)``.

    Works around: a signal during the executor's ``__init__`` (the context shut down under
    it) leaves an object whose ``__del__`` reads ``_sigint_gc``, which ``__init__`` had not
    set yet: an AttributeError traceback at exit. The attribute is set before ``__init__``.

    Works around, too: a context shut down after ``__init__`` made its first guard condition
    but before its SignalHandlerGuardCondition leaves that one half built (GuardCondition's
    ``__init__`` raised before it set the handle); its ``__del__`` then fails on the missing
    handle and Python prints ``Exception ignored in`` with an AttributeError traceback, at the
    end asked for (peis_identifier, SIGINT just after start). When ``__init__`` fails, that
    one report (:func:`_drop_half_built_guard_condition_reports`) is dropped from then on.
    """
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor.__new__(SingleThreadedExecutor)
    executor._sigint_gc = None
    try:
        executor.__init__(context=context)
    except Exception:
        _drop_half_built_guard_condition_reports()
        raise
    return executor


def _drop_half_built_guard_condition_reports() -> None:
    """
    Make ``sys.unraisablehook`` drop a half-built SignalHandlerGuardCondition's ``__del__``.

    Only that report (the AttributeError on its missing ``_GuardCondition__gc`` handle): every
    other unraisable exception goes to the hook installed before. Idempotent.
    """
    previous = sys.unraisablehook
    if getattr(previous, 'drops_half_built_guard_conditions', False):
        return

    def hook(unraisable):
        if not (isinstance(unraisable.exc_value, AttributeError)
                and getattr(unraisable.object, '__qualname__', '')
                == 'SignalHandlerGuardCondition.__del__'
                and '_GuardCondition__gc' in str(unraisable.exc_value)):
            previous(unraisable)
    hook.drops_half_built_guard_conditions = True
    sys.unraisablehook = hook


def spin_events_once(executor, timeout_sec: float = EVENTS_SPIN_TIMEOUT_S) -> None:
    """
    Run one pass of an rclpy.experimental.EventsExecutor.

    Works around: in this rclpy, ``EventsExecutor.spin()`` runs no callbacks; only
    ``spin_once`` loops do. Callers loop on this while their context is ok.
    """
    executor.spin_once(timeout_sec=timeout_sec)


class ServiceNode:
    """
    ``node`` as rclpy's ParameterService sees it: services owned by ``node``, served by ``server``.

    Works around: ParameterService creates its services in the node's default callback group,
    and an rclpy executor serves every entity of the nodes added to it (a node belongs to one
    executor: adding it to a second one removes it from the first). To serve a node's
    parameters from another thread, ParameterService is given this proxy: its services are
    created on the node (rcl's graph shows the node as their owner: ``ros2 node info``,
    rqt_reconfigure), in ``callback_group`` (a group of their own, never held by the
    samples), and then moved from the node's private entity list ``Node._services`` to the
    ``server`` node's, so that only the executor spinning ``server`` (in that thread) waits on
    them and runs them. Everything else, the parameter methods its callbacks call, is
    forwarded to the node. It relies on ParameterService using only ``get_name`` and
    ``create_service`` at construction (and holding a weak reference: the caller keeps the
    proxy); ``server.destroy_node()`` destroys the services.
    """

    def __init__(self, node, server, callback_group):
        self._node = node
        self._server = server
        self._callback_group = callback_group

    def get_name(self) -> str:
        """Return the node's name (the services are ``<name>/set_parameters`` etc.)."""
        return self._node.get_name()

    def create_service(self, *args, **kwargs):
        """Create a service on the node, in the callback group, served with ``server``."""
        kwargs['callback_group'] = self._callback_group
        service = self._node.create_service(*args, **kwargs)
        self._node._services.remove(service)
        self._server._services.append(service)
        self._server._wake_executor()
        return service

    def __getattr__(self, name):
        """Forward everything else (the parameter methods) to the node."""
        return getattr(self._node, name)
