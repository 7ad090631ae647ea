"""
The executors the peis_ros nodes spin on (peis_ros.node.spinning.spin): the default and the option.

``events``, the default, is rclpy.experimental.EventsExecutor, whose ``spin()`` runs no
callbacks in this rclpy (test_compat.py checks that the defect is still there, and fails once
a release fixes it). Checked here for both executors: spinning.spin never calls an
EventsExecutor's ``spin()``, runs timers (on the steady clock and on simulated time from
/clock, through a jump back), subscriptions and services, and returns when the context shuts
down; and a signal while the events executor registers a node's entities ends the process
cleanly (it used to abort it), as does one that rclpy's thread dropped just before (it was
lost: the node spun on).
"""

import os
import re
import subprocess
import sys
import threading
import time

from builtin_interfaces.msg import Time as TimeMsg
from peis_ros.node import spinning
from peis_ros.node.parameters import NODE_PARAMETERS
from peis_ros.node.spinning import DEFAULT_EXECUTOR, EXECUTORS
import pytest
import rclpy
from rclpy.clock import Clock as RclpyClock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

# Seconds a wait in these tests may take at most on a loaded machine.
WAIT_S = 20.0


class NoSpinEventsExecutor:
    """An EventsExecutor whose ``spin()`` fails the test: spinning.spin must loop spin_once."""

    def __init__(self, *, context):
        self._executor = EventsExecutor(context=context)
        self.spin_once_calls = 0

    def spin(self):
        raise AssertionError('EventsExecutor.spin() was called: it runs no callbacks in this '
                             'rclpy')

    def spin_once(self, timeout_sec=None):
        self.spin_once_calls += 1
        self._executor.spin_once(timeout_sec=timeout_sec)

    def __getattr__(self, name):
        return getattr(self._executor, name)


@pytest.fixture
def no_spin(monkeypatch):
    """Make every EventsExecutor spinning.spin creates a NoSpinEventsExecutor; return them."""
    made = []

    def make(*, context):
        made.append(NoSpinEventsExecutor(context=context))
        return made[-1]
    monkeypatch.setattr('rclpy.experimental.EventsExecutor', make)
    return made


def wait_for(predicate, what, timeout=WAIT_S):
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f'timed out waiting for {what}'
        time.sleep(0.005)


def spin_in_thread(node, executor_name):
    errors = []

    def run():
        try:
            spinning.spin(node, executor_name)
        except BaseException as error:  # reported by the test's thread
            errors.append(error)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, errors


def test_events_is_the_default_everywhere():
    assert DEFAULT_EXECUTOR == 'events' and DEFAULT_EXECUTOR in EXECUTORS
    [spec] = [spec for spec in NODE_PARAMETERS if spec.name == 'executor']
    assert spec.default == DEFAULT_EXECUTOR and set(spec.choices) == set(EXECUTORS)
    assert spinning.spin.__defaults__ == (DEFAULT_EXECUTOR,)


@pytest.mark.parametrize('executor_name', EXECUTORS)
def test_spin_runs_timers_subscriptions_and_services_and_ends_at_shutdown(
        context, no_spin, executor_name):
    node = rclpy.create_node('spinning_node', context=context)
    client_node = rclpy.create_node('spinning_client', context=context)
    ticks, received = [], []
    node.create_timer(0.001, lambda: ticks.append(time.monotonic()),
                      clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
    node.create_subscription(Float64, 'spinning_values', lambda msg: received.append(msg.data),
                             10)
    node.create_service(Trigger, 'spinning_trigger',
                        lambda _, response: setattr(response, 'success', True) or response)
    publisher = client_node.create_publisher(Float64, 'spinning_values', 10)
    client = client_node.create_client(Trigger, 'spinning_trigger')
    thread, errors = spin_in_thread(node, executor_name)
    try:
        wait_for(lambda: len(ticks) >= 100, '100 ticks of a 1 ms timer')
        wait_for(lambda: publisher.get_subscription_count() >= 1, 'the subscription')
        for value in range(5):
            publisher.publish(Float64(data=float(value)))
        wait_for(lambda: received == [0.0, 1.0, 2.0, 3.0, 4.0], 'the messages')
        assert client.wait_for_service(timeout_sec=WAIT_S)
        future = client.call_async(Trigger.Request())
        # The client's response is taken by an executor of its own, in this thread.
        client_executor = SingleThreadedExecutor(context=context)
        client_executor.add_node(client_node)
        client_executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        client_executor.shutdown()
        assert future.done() and future.result().success
    finally:
        context.shutdown()
        thread.join(WAIT_S)
    assert not thread.is_alive(), f'spinning.spin({executor_name!r}) outlived its context'
    assert not errors, errors
    if executor_name == 'events':
        # Its own loop spun the events executor, never its spin().
        assert len(no_spin) == 1 and no_spin[0].spin_once_calls >= 1
    else:
        assert no_spin == []
    node.destroy_node()
    client_node.destroy_node()


@pytest.mark.parametrize('executor_name', EXECUTORS)
def test_spin_runs_sim_time_timers_on_clock_through_a_jump_back(context, no_spin,
                                                                executor_name):
    """A timer on the node clock with use_sim_time ticks as /clock says, also after a jump back."""
    node = rclpy.create_node('spinning_sim', context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
    clock_node = rclpy.create_node('spinning_clock', context=context)
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(node.get_clock().now().nanoseconds))
    clock_publisher = clock_node.create_publisher(Clock, '/clock', 10)
    thread, errors = spin_in_thread(node, executor_name)

    def publish_clock(ns):
        clock_publisher.publish(Clock(clock=TimeMsg(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))

    try:
        wait_for(lambda: clock_publisher.get_subscription_count() >= 1, 'the /clock subscriber')
        start_ns = 100 * 10 ** 9
        publish_clock(start_ns)
        wait_for(lambda: node.get_clock().now().nanoseconds == start_ns, 'the first /clock')
        time.sleep(0.2)  # simulated time stands still: no tick beyond the first period
        standing = len(ticks)
        assert standing <= 1, ticks
        now_ns = start_ns
        for _ in range(20):  # 20 periods of simulated time, slower than real time
            now_ns += 10 ** 7
            publish_clock(now_ns)
            time.sleep(0.02)
        wait_for(lambda: len(ticks) >= standing + 15, '15 ticks on simulated time')
        assert all(t > start_ns for t in ticks[standing:]), ticks
        # 50 s back: the timer restarts its period at the new time and goes on ticking.
        back_ns = now_ns - 50 * 10 ** 9
        publish_clock(back_ns)
        wait_for(lambda: node.get_clock().now().nanoseconds == back_ns, 'the jump back')
        before = len(ticks)
        for step in range(1, 11):
            publish_clock(back_ns + step * 10 ** 7)
            time.sleep(0.02)
        wait_for(lambda: len(ticks) >= before + 5, 'ticks after the jump back')
        assert all(back_ns <= t < now_ns for t in ticks[before:]), ticks[before:]
    finally:
        context.shutdown()
        thread.join(WAIT_S)
    assert not thread.is_alive()
    assert not errors, errors
    node.destroy_node()
    clock_node.destroy_node()


def _run_script(path, text):
    """Write ``text`` to ``path``, run it with this Python; return (CompletedProcess, output)."""
    path.write_text(text)
    done = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, PYTHONUNBUFFERED='1'))
    return done, done.stdout + done.stderr


# A process that spins a node with spinning.run_node/spin (the executables' way) and sends
# itself SIGTERM from inside the events executor's first pass, while it registers the node's
# QoS event handlers (Waitables: each publisher has some), then waits long enough for rclpy's
# signal thread to act. Unheld, that thread shut the context down under the registration and
# the process aborted at exit ("Destroying callback manager with callbacks remaining", -6).
SIGNAL_DURING_REGISTRATION = """
import os, signal, sys, time
import rclpy
from rclpy.event_handler import EventHandler
from std_msgs.msg import Float64
from peis_ros.node import spinning

calls = []
registered = EventHandler.get_num_entities

def get_num_entities(self):
    calls.append(rclpy.ok())
    if len(calls) == 2:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.3)
    return registered(self)

def build():
    node = rclpy.create_node('registration_signal')
    for index in range(3):
        node.create_publisher(Float64, f'out{index}', 10)
    EventHandler.get_num_entities = get_num_entities
    return node

code = spinning.run_node('registration_signal', build,
                         lambda node: spinning.spin(node, 'events'))
print(f'exit {code}; waitables registered {len(calls)}, context ok at each {calls}; '
      f'ok at the end {rclpy.ok()}', flush=True)
sys.exit(code)
"""


def test_a_signal_while_the_entities_are_registered_ends_the_node_cleanly(ros_domain_id,
                                                                          tmp_path):
    """SIGTERM during the events executor's first pass: held, then raised: exit 0, no abort."""
    done, output = _run_script(tmp_path / 'registration_signal.py', SIGNAL_DURING_REGISTRATION)
    assert done.returncode == 0, output
    assert 'Destroying callback manager' not in output, output
    # Every waitable was registered on a live context (the signal was held meanwhile), and
    # the held signal then ended the spin.
    assert re.search(r'exit 0; waitables registered [2-9]\d*, context ok at each '
                     r'\[True(, True)+\]; ok at the end False', done.stdout), output


# The same signal from inside the first registration of the peis_shaper process: its
# parameter thread's executor (parameter_host), which registers the services and its helper
# node's QoS event handlers while the node is built. Unheld, it aborted the same way.
SIGNAL_DURING_PARAMETER_REGISTRATION = """
import os, signal, sys, time
from rclpy.event_handler import EventHandler
from peis_ros.node import shaper_main

calls = []
registered = EventHandler.get_num_entities

def get_num_entities(self):
    calls.append(self)
    if len(calls) == 2:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.3)
    return registered(self)

EventHandler.get_num_entities = get_num_entities
code = shaper_main.main([])
print(f'exit {code}; waitables registered {len(calls)}', flush=True)
sys.exit(code)
"""


def test_a_signal_while_the_parameter_services_are_registered_ends_the_node_cleanly(
        ros_domain_id, tmp_path):
    """The same for the shaper's parameter thread: exit 0, no abort, no traceback."""
    done, output = _run_script(tmp_path / 'parameter_registration_signal.py',
                               SIGNAL_DURING_PARAMETER_REGISTRATION)
    assert done.returncode == 0, output
    assert 'Destroying callback manager' not in output and 'Traceback' not in output, output
    assert re.search(r'exit 0; waitables registered [2-9]', done.stdout), output


# A SIGTERM just before spin takes rclpy's handlers out: rclpy's thread may not act on it
# any more (uninstalling ends it), so shaper_main's handler, which rclpy calls after its own,
# must note it too; lost, the node would spin on.
SIGNAL_BEFORE_THE_HANDLERS_GO = """
import os, signal, sys
import rclpy
from std_msgs.msg import Float64
from peis_ros.node import spinning

uninstall = spinning.uninstall_signal_handlers

def signal_then_uninstall():
    os.kill(os.getpid(), signal.SIGTERM)
    uninstall()

def build():
    node = rclpy.create_node('signal_before_uninstall')
    node.create_publisher(Float64, 'out', 10)
    spinning.uninstall_signal_handlers = signal_then_uninstall
    return node

code = spinning.run_node('signal_before_uninstall', build,
                         lambda node: spinning.spin(node, 'events'))
print(f'exit {code}; ok at the end {rclpy.ok()}', flush=True)
sys.exit(code)
"""


def test_a_signal_just_before_the_registration_still_ends_the_node(ros_domain_id, tmp_path):
    """SIGTERM as rclpy's handlers are taken out: held as well, the node ends (exit 0)."""
    done, output = _run_script(tmp_path / 'signal_before_uninstall.py',
                               SIGNAL_BEFORE_THE_HANDLERS_GO)
    assert done.returncode == 0, output
    assert 'exit 0; ok at the end False' in done.stdout, output


# A SIGINT whose Python handler (process_life's) ran before spin's first pass, but which
# rclpy's thread never acted on: woken by rclpy's handler, it had not run yet when the pass
# took the handlers out, which ended it (on a loaded machine its wake-up can take longer than
# the main thread's way there). Forced here: the executor's factory, which spin calls just
# before that pass, raises the signal with rclpy's handlers out. It was lost: the node spun
# on, as peis_shaper did once in test_node_signals' running_int_int under load.
SIGNAL_RCLPY_DROPPED = """
import os, signal, sys, threading
import rclpy
import rclpy.experimental
from rclpy.signals import get_current_signal_handlers_options, install_signal_handlers
from rclpy.signals import uninstall_signal_handlers
from std_msgs.msg import Float64
from peis_ros.node import spinning

events_executor = rclpy.experimental.EventsExecutor

def executor_after_a_dropped_signal(*, context):
    options = get_current_signal_handlers_options()
    uninstall_signal_handlers()
    signal.raise_signal(signal.SIGINT)
    install_signal_handlers(options)
    print(f'signalled; context ok {context.ok()}', flush=True)
    watchdog = threading.Timer(20.0, still_spinning)
    watchdog.daemon = True
    watchdog.start()
    return events_executor(context=context)

def build():
    node = rclpy.create_node('signal_rclpy_dropped')
    node.create_publisher(Float64, 'out', 10)
    rclpy.experimental.EventsExecutor = executor_after_a_dropped_signal
    return node

def still_spinning():
    print('still spinning 20 s after the signal', flush=True)
    os._exit(3)

code = spinning.run_node('signal_rclpy_dropped', build,
                         lambda node: spinning.spin(node, 'events'))
print(f'exit {code}; ok at the end {rclpy.ok()}', flush=True)
sys.exit(code)
"""


def test_a_signal_rclpy_dropped_before_the_registration_still_ends_the_node(ros_domain_id,
                                                                            tmp_path):
    """SIGINT seen by process_life, not acted on by rclpy, before spin: the node ends (exit 0)."""
    done, output = _run_script(tmp_path / 'signal_rclpy_dropped.py', SIGNAL_RCLPY_DROPPED)
    assert 'signalled; context ok True' in done.stdout, output
    assert done.returncode == 0, output
    assert 'exit 0; ok at the end False' in done.stdout, output
