"""
The rclpy and standard-library behaviours peis_ros.node.compat works around, checked.

Each test fails when the behaviour it names changes (an rclpy or Python upgrade): its message
says which workaround can go or must change.
"""

import concurrent.futures
import multiprocessing
import os
import subprocess
import sys
import textwrap

from builtin_interfaces.msg import Time as TimeMsg
from peis_ros.node import compat
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService
from rclpy.time import Time
from rosgraph_msgs.msg import Clock


def _pid():
    return os.getpid()


def test_pool_processes_are_the_pools_workers():
    """The pool keeps its workers in ``_processes`` (pool_processes reads it)."""
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=1, mp_context=multiprocessing.get_context('spawn'))
    try:
        pid = pool.submit(_pid).result(60)
        assert isinstance(getattr(pool, '_processes', None), dict), \
            'ProcessPoolExecutor._processes is gone: compat.pool_processes must change'
        processes = compat.pool_processes(pool)
        assert [p.pid for p in processes] == [pid]
        assert all(isinstance(p, multiprocessing.process.BaseProcess) for p in processes)
    finally:
        pool.shutdown()


def test_shut_down_pool_ends_the_manager_thread():
    """The pool's manager thread is ``_executor_manager_thread``; shut_down_pool waits for it."""
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=1, mp_context=multiprocessing.get_context('spawn'))
    pool.submit(_pid).result(60)
    manager = getattr(pool, '_executor_manager_thread', None)
    assert manager is not None and manager.is_alive(), \
        'ProcessPoolExecutor._executor_manager_thread is gone: compat.shut_down_pool must change'
    for process in compat.pool_processes(pool):
        process.kill()
    compat.shut_down_pool(pool, 30.0)
    assert not manager.is_alive()


def test_rclpy_time_still_refuses_a_negative_clock():
    """The time source makes a Time of every /clock message: a negative one raises (the guard)."""
    with pytest.raises(ValueError, match='negative'):
        Time.from_msg(TimeMsg(sec=-1, nanosec=0))


def test_clock_subscription_is_reachable_and_guarded(context):
    """The private ``_time_source._clock_sub.callback``: found, wrapped, rejecting."""
    node = rclpy.create_node('compat_clock', context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        subscription = getattr(getattr(node, '_time_source', None), '_clock_sub', None)
        assert subscription is not None and callable(subscription.callback), \
            'rclpy moved the /clock subscription: compat.guard_clock_subscription must change'
        rejected = []
        assert compat.guard_clock_subscription(
            node, lambda msg: rejected.append(msg) or msg.clock.sec < 0)
        node._time_source._clock_sub.callback(Clock(clock=TimeMsg(sec=-5)))  # no exception
        node._time_source._clock_sub.callback(Clock(clock=TimeMsg(sec=7)))
        assert len(rejected) == 2
        assert node.get_clock().now().nanoseconds == 7_000_000_000
    finally:
        node.destroy_node()


def test_parameter_overrides_are_the_given_parameters(context):
    """The private ``Node._parameter_overrides``: every given parameter, before declaration."""
    node = rclpy.create_node('compat_overrides', context=context,
                             parameter_overrides=[Parameter('omegan_n', value=3.0)])
    try:
        assert isinstance(getattr(node, '_parameter_overrides', None), dict), \
            'rclpy moved the parameter overrides: compat.parameter_overrides must change'
        given = compat.parameter_overrides(node)
        assert given['omegan_n'].value == 3.0
        assert not node.has_parameter('omegan_n')
    finally:
        node.destroy_node()


def test_executor_del_still_needs_sigint_gc():
    """The executor's __del__ reads ``_sigint_gc``, set late in __init__."""
    executor = SingleThreadedExecutor.__new__(SingleThreadedExecutor)
    with pytest.raises(AttributeError, match='_sigint_gc'):
        executor.__del__()
    executor._sigint_gc = None  # collected quietly


def test_new_single_threaded_executor_works(context):
    executor = compat.new_single_threaded_executor(context)
    assert isinstance(executor, SingleThreadedExecutor)
    executor.shutdown()


# The context shut down between the executor's first guard condition and its
# SignalHandlerGuardCondition (a signal at that moment: rclpy's thread shuts it down), forced
# by the steady Clock the executor makes between the two.
_HALF_BUILT = textwrap.dedent("""
    import gc, sys
    import rclpy
    import rclpy.executors
    from peis_ros.node import compat
    context = rclpy.Context()
    rclpy.init(context=context)
    clock = rclpy.executors.Clock

    def clock_after_shutdown(**kwargs):
        rclpy.shutdown(context=context)
        return clock(**kwargs)
    rclpy.executors.Clock = clock_after_shutdown

    class Unrelated:
        def __del__(self):
            raise RuntimeError('an unrelated report')
    try:
        {make}
    except Exception as error:
        print('raised', type(error).__name__, flush=True)
    gc.collect()
    Unrelated()
    gc.collect()
""")


def _stderr_of_a_half_built_executor(make):
    """Run _HALF_BUILT with ``make`` (the executor's construction); return its stderr."""
    done = subprocess.run([sys.executable, '-c', _HALF_BUILT.format(make=make)],
                          capture_output=True, text=True, timeout=60)
    assert 'raised RCLError' in done.stdout, done.stderr
    return done.stderr


def test_a_half_built_sigint_guard_condition_still_reports_its_del():
    """Its __del__ still prints 'Exception ignored' (new_single_threaded_executor drops it)."""
    stderr = _stderr_of_a_half_built_executor(
        'rclpy.executors.SingleThreadedExecutor(context=context)')
    assert 'SignalHandlerGuardCondition.__del__' in stderr and '_GuardCondition__gc' in stderr, \
        ('a half-built SignalHandlerGuardCondition is collected quietly now: '
         'compat._drop_half_built_guard_condition_reports can go')


def test_new_single_threaded_executor_drops_only_the_half_built_report():
    stderr = _stderr_of_a_half_built_executor('compat.new_single_threaded_executor(context)')
    assert 'SignalHandlerGuardCondition' not in stderr, stderr
    assert 'an unrelated report' in stderr, stderr


def test_parameter_service_uses_only_get_name_and_create_service():
    """The parameter service builds on ``get_name`` and ``create_service`` only."""
    class Minimal:
        def __init__(self):
            self.services = []

        def get_name(self):
            return 'minimal'

        def create_service(self, _type, name, _callback, **_):
            self.services.append(name)

        def __getattr__(self, name):
            raise AssertionError(f'ParameterService now uses node.{name}: compat.ServiceNode '
                                 'must forward it to the right node')

    node = Minimal()
    ParameterService(node)
    assert 'minimal/set_parameters' in node.services


def test_events_executor_spin_still_runs_no_callbacks(ros_domain_id):
    """The events executor's spin() runs no callbacks (compat.spin_events_once loops instead)."""
    code = textwrap.dedent(f"""
        import os, threading, time
        import rclpy
        from rclpy.experimental import EventsExecutor
        context = rclpy.Context()
        rclpy.init(context=context, domain_id={ros_domain_id})
        node = rclpy.create_node('compat_events', context=context)
        ticks = []
        node.create_timer(0.01, lambda: ticks.append(1))
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        time.sleep(1.0)
        spun = len(ticks)
        ticks.clear()
        print('spin', spun, flush=True)
        os._exit(0)
    """)
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert 'spin ' in done.stdout, done.stderr
    spun = int(done.stdout.split('spin ')[1].split()[0])
    assert spun == 0, ('EventsExecutor.spin() runs callbacks now: compat.spin_events_once '
                       'loops can become spin()')


def test_spin_events_once_runs_callbacks(context):
    from rclpy.experimental import EventsExecutor
    node = rclpy.create_node('compat_events_once', context=context)
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(1))
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        for _ in range(50):
            compat.spin_events_once(executor, 0.05)
            if ticks:
                break
        assert ticks
    finally:
        executor.shutdown()
        node.destroy_node()


def test_a_node_belongs_to_one_executor(context):
    """Adding a node to a second executor takes it from the first (why ServiceNode moves)."""
    node = rclpy.create_node('compat_one_executor', context=context)
    first = SingleThreadedExecutor(context=context)
    second = SingleThreadedExecutor(context=context)
    try:
        first.add_node(node)
        second.add_node(node)
        assert first.get_nodes() == [], ('rclpy executors now share a node: the parameter '
                                         'services could stay on the node, served by a '
                                         'second executor filtering callback groups')
        assert node.executor is second
    finally:
        first.shutdown()
        second.shutdown()
        node.destroy_node()


def test_service_node_services_are_the_nodes_served_by_the_server(context):
    """ServiceNode: the services are the node's in rcl, in the server's entity list."""
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.experimental import EventsExecutor
    from rcl_interfaces.srv import ListParameters
    node = rclpy.create_node('compat_owner', namespace='/compat', context=context,
                             start_parameter_services=False)
    server = rclpy.create_node('_compat_server', namespace='/compat', context=context,
                               start_parameter_services=False)
    client_node = rclpy.create_node('compat_client', context=context)
    group = MutuallyExclusiveCallbackGroup()
    proxy = compat.ServiceNode(node, server, group)
    node.declare_parameter('gain', 2.5)
    ParameterService(proxy)
    executor = EventsExecutor(context=context)
    executor.add_node(server)
    executor.add_node(client_node)
    try:
        assert not [s for s in node.services if '_param' in s.srv_name], (
            'the services stayed in Node._services: the executor spinning the node runs them')
        served = {s.srv_name: s for s in server.services if '_param' in s.srv_name}
        assert 'compat_owner/list_parameters' in served, served
        assert len(served) == 6, served
        assert all(s.callback_group is group for s in served.values())
        assert not any(s.callback_group is node.default_callback_group
                       for s in served.values())
        # rcl's graph: the owner is the node, the server owns none.
        deadline = 200
        owned = {}
        while deadline and '/compat/compat_owner/list_parameters' not in owned:
            compat.spin_events_once(executor, 0.05)
            owned = dict(client_node.get_service_names_and_types_by_node(
                'compat_owner', '/compat'))
            deadline -= 1
        assert owned.get('/compat/compat_owner/list_parameters') == [
            'rcl_interfaces/srv/ListParameters'], owned
        assert not [n for n in dict(client_node.get_service_names_and_types_by_node(
            '_compat_server', '/compat')) if '_param' in n]
        # Served by the server's executor, answering with the node's parameters.
        client = client_node.create_client(ListParameters, '/compat/compat_owner/list_parameters')
        future = client.call_async(ListParameters.Request())
        for _ in range(200):
            compat.spin_events_once(executor, 0.05)
            if future.done():
                break
        assert 'gain' in future.result().result.names
    finally:
        executor.shutdown()
        server.destroy_node()
        client_node.destroy_node()
        node.destroy_node()
