"""
The peis_shaper node under faults: signals while it works, and a simulated clock that stops.

Shutdown: SIGINT and SIGTERM reach the node at 1 kHz in timer mode with input streaming in
and a refused three-hump design running in its worker process, with either executor: it must
exit with status 0, print no traceback, and leave nothing of its process group behind (the
design worker and multiprocessing's resource tracker end with it). test_node_startup.py
covers the idle node; the time to exit is measured by bench/bench_node.py.

Clock: on use_sim_time, /clock advances one period per message, pauses, jumps forward by
1000 s, jumps back by 500 s and carries a negative time (which rclpy itself cannot take). The
node must keep going and tick once per advance (once for the jump forward; after the jump back
the period restarts at the new time), and its outputs must be the core's step response sample
after sample, through the jumps: a jump of the clock is not a jump of the output.
"""

import os
import signal
import time

from builtin_interfaces.msg import Time as TimeMsg
from node_harness import sim_time_node
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_helpers import build_message, Graph, NodeProcess, oracle, oracle_shaper
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros

EXECUTORS = ('single_threaded', 'events')


def _descendants(pid):
    """Return the PIDs of the live descendants of process ``pid`` (/proc), e.g. its worker."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f'/proc/{parent}/task')
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f'/proc/{parent}/task/{task}/children') as children:
                    kids = [int(k) for k in children.read().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


def _pids_gone(pids, timeout=5.0):
    """Return True once none of ``pids`` is left (polling up to ``timeout``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = []
        for pid in pids:
            try:
                os.kill(pid, 0)
                left.append(pid)
            except ProcessLookupError:
                pass
        if not left:
            return True
        time.sleep(0.05)
    return False


def _group_gone(pgid, timeout=5.0):
    """Return True once no process of the group ``pgid`` is left (polling up to ``timeout``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize('signal_number', [signal.SIGINT, signal.SIGTERM],
                         ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('executor', EXECUTORS)
def test_signal_while_busy_ends_the_node_cleanly(ros_domain_id, executor, signal_number):
    args = ['-p', 'rate_hz:=1000.0', '-p', f'executor:={executor}']
    with NodeProcess(ros_domain_id, args) as process:
        graph = Graph(ros_domain_id)
        try:
            client = graph.parameters()
            outputs = graph.subscribe(Float64MultiArray, '/setpoint_shaped')
            publisher = graph.publisher(Float64MultiArray, '/setpoint')
            rng = np.random.default_rng(signal_number)
            for _ in range(20):
                publisher.publish(Float64MultiArray(data=rng.uniform(-1, 1, 3).tolist()))
                graph.spin(0.01)
            graph.spin_until(lambda: len(outputs) > 50, 10.0, 'outputs at 1 kHz')
            # A refused three-hump design (tens of ms: no solution at zeta=0.9) is in the
            # worker...
            # Its children (the design worker, in a session of its own) must end with it too.
            children = _descendants(process.process.pid)
            assert children, 'the node has no design worker'
            pending = client.set_parameters_atomically(
                [Parameter('humps', value=3), Parameter('zeta', value=rng.uniform(0.9, 0.95))])
            graph.spin(0.005)
            # ... and inputs keep coming when the signal arrives.
            process.process.send_signal(signal_number)
            sent = time.monotonic()
            while process.running() and time.monotonic() - sent < 10.0:
                publisher.publish(Float64MultiArray(data=rng.uniform(-1, 1, 3).tolist()))
                graph.spin(0.002)
            exit_s = time.monotonic() - sent
            code = process.wait(10.0)
            output = process.output()
            print(f'{executor} {signal_number.name}: exit {code} after {exit_s:.3f} s; '
                  f'design answered: {pending.done()}')
            assert code == 0, f'exit {code}\n{output}'
            assert 'Traceback' not in output, output
            assert _group_gone(process.process.pid), 'a process of the node outlived it'
            assert _pids_gone(children), 'a child of the node (its worker) outlived it'
        finally:
            graph.close()


# ----------------------------------------------------------------------------------------------
# Simulated time (node_harness.sim_time_node).

@pytest.mark.parametrize('executor', EXECUTORS)
def test_clock_pause_jumps_and_bad_time_do_not_jump_the_output(executor):
    with sim_time_node(executor) as node:
        node.tick(expect_output=False)  # time starts: no input yet, no output
        start = np.zeros(6)
        node.input.publish(build_message('twist_stamped', start))
        node.graph.spin(0.2)  # delivered while simulated time stands still
        np.testing.assert_array_equal(node.tick(), start)
        target = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.2])
        node.input.publish(build_message('twist_stamped', target))
        node.graph.spin(0.2)
        outputs = [node.tick() for _ in range(5)]
        node.graph.spin(0.5)  # /clock pauses: no tick, no output
        assert node.tick(node.now_ns, expect_output=False) is None  # the same time again
        outputs.append(node.tick(node.now_ns + 1000 * 10 ** 9))  # 1000 s forward: one tick
        outputs += [node.tick() for _ in range(5)]
        # 500 s back: rcl restarts the timer's period at the new time, so the next tick is
        # one period later.
        node.tick(node.now_ns - 500 * 10 ** 9, expect_output=False)
        outputs += [node.tick() for _ in range(5)]
        # A negative time: rclpy's TimeSource would raise; the node ignores the message.
        node.clock.publish(Clock(clock=TimeMsg(sec=-5, nanosec=0)))
        node.graph.spin(0.2)
        shaper, _ = oracle_shaper(node.parameters)
        outputs += [node.tick() for _ in range(shaper.span + 2 - len(outputs))]
        signal = np.vstack([start[None], np.repeat(target[None], len(outputs), axis=0)])
        expected = oracle(node.parameters, signal, initial=start)[1:]
        # Sample after sample the core's step response: no jump, no repeat, no gap.
        np.testing.assert_allclose(np.array(outputs), expected, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(outputs[-1], target)
        status = node.shaper_status()
        assert int(status['clock_jumps']) == 2, status
        assert int(status['clock_rejected']) == 1, status
        # A jump is neither a missed tick nor a late one.
        assert int(status['missed_ticks']) == 0 and int(status['timer_overruns']) == 0, status
        assert 'the node clock jumped by' in node.process.output()


def test_use_sim_time_cannot_change_while_running():
    with sim_time_node('single_threaded') as node:
        [result] = node.graph.set_parameters([Parameter('use_sim_time', value=False)])
        assert not result.successful
        assert 'use_sim_time is read at start-up' in result.reason
        assert node.graph.get_parameters(['use_sim_time']) == {'use_sim_time': True}
        [result] = node.graph.set_parameters([Parameter('use_sim_time', value=True)])
        assert result.successful, result.reason
