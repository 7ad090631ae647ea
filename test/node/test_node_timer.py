"""
The peis_shaper node in timer mode, on the shipped configs as they are.

Timer mode samples the latest input at rate_hz (zero-order hold), so which tick first sees a
new input depends on timing; from that tick on, the output of a step is exactly the core's
step response, which is what is checked. The crane config runs on simulated time: the test
drives /clock one period at a time, which makes every tick deterministic.
"""

import contextlib
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.time import Time
from ros_helpers import build_message, CONFIG_DIR, Graph, NodeProcess, oracle, oracle_shaper
from ros_helpers import read_message, reserved_domain_id
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros


@contextlib.contextmanager
def _start(config, extra_args=()):
    """Start the node on ``config`` for the test class; yield (process, graph)."""
    with reserved_domain_id() as domain_id:
        args = ['--params-file', os.path.join(CONFIG_DIR, config)] + list(extra_args)
        with NodeProcess(domain_id, args) as process:
            graph = Graph(domain_id)
            try:
                try:
                    graph.parameters()
                except AssertionError as error:
                    raise AssertionError(f'{error}\nnode output:\n{process.output()}')
                yield process, graph
            finally:
                graph.close()
            assert process.running(), f'the node died:\n{process.output()}'


def _first_change(outputs, value):
    """Return the index of the first output that differs from ``value``."""
    for i, output in enumerate(outputs):
        if not np.array_equal(output, value):
            return i
    raise AssertionError('the output never moved')


def _wait_until_moved(node, count, start, samples, read=lambda msg: np.asarray(msg.data)):
    """
    Spin until ``samples`` outputs from the first one after ``count`` that differs from start.

    Which tick first sees a new input depends on when the node takes it: on a loaded machine
    many ticks later, so waiting for a number of outputs after the publish is not enough.
    """
    def moved():
        outputs = node['outputs'][count:]
        for index, msg in enumerate(outputs):
            if not np.array_equal(read(msg), start):
                return len(outputs) - index >= samples
        return False
    node['graph'].spin_until(moved, 30.0, f'{samples} outputs of the step')


def _step_response(parameters, start, target, samples):
    """Return the core's shaped samples after a held input changes from start to target."""
    signal = np.vstack([start[None], np.repeat(target[None], samples, axis=0)])
    return oracle(parameters, signal, initial=start)[1:]


CRANE_START_S = 1000  # simulated time (s) the crane test's /clock starts at
RATE_WINDOWS = 5  # report windows the settled rate check may take to see the timer keep up
MISSED_SHARE = 0.4  # of the slots: a timer at half the rate misses 0.5 in every window


@pytest.fixture(scope='class')
def default_node():
    """Start the node; subscribe to its output before anything is published."""
    with _start('peis_shaper.yaml') as (process, graph):
        outputs = graph.subscribe(Float64MultiArray, '/setpoint_shaped')
        diagnostics = graph.subscribe(DiagnosticArray, '/diagnostics')
        graph.wait_for_publisher('/setpoint_shaped')
        publisher = graph.publisher(Float64MultiArray, '/setpoint')
        yield {'process': process, 'graph': graph, 'outputs': outputs,
               'diagnostics': diagnostics, 'publisher': publisher,
               'parameters': graph.shaper_parameters()}


@pytest.fixture(scope='class')
def arm_node():
    """Start the node; publisher and subscription on its joint_command topics."""
    with _start('arm_joint_state.yaml') as (process, graph):
        outputs = graph.subscribe(JointState, '/joint_command_shaped')
        graph.wait_for_publisher('/joint_command_shaped')
        publisher = graph.publisher(JointState, '/joint_command')
        yield {'process': process, 'graph': graph, 'outputs': outputs,
               'publisher': publisher, 'parameters': graph.shaper_parameters()}


@pytest.fixture(scope='class')
def crane_node():
    """Start the node on simulated time, with the integer zeta:=0."""
    # (input_timeout_s off: one command is held through responses longer than 0.5 s.)
    with _start('crane_twist_stamped.yaml',
                ['-p', 'use_sim_time:=true', '-p', 'zeta:=0',
                 '-p', 'input_timeout_s:=0.0']) as (process, graph):
        outputs = graph.subscribe(TwistStamped, '/cmd_vel_shaped')
        graph.wait_for_publisher('/cmd_vel_shaped')
        publisher = graph.publisher(TwistStamped, '/cmd_vel')
        clock = graph.publisher(Clock, '/clock')
        node = {'process': process, 'graph': graph, 'outputs': outputs,
                'publisher': publisher, 'clock': clock, 'tick': 0,
                'parameters': graph.shaper_parameters()}
        _advance_clock(node, expect_output=False)
        yield node


def _clock_now(node):
    period_ns = round(1e9 / node['parameters']['rate_hz'])
    return Time(nanoseconds=CRANE_START_S * 10**9 + node['tick'] * period_ns)


def _advance_clock(node, expect_output=True):
    """Publish the next /clock tick; return the output of that tick (or None)."""
    node['tick'] += 1
    now = _clock_now(node)
    count = len(node['outputs'])
    node['clock'].publish(Clock(clock=now.to_msg()))
    if not expect_output:
        node['graph'].spin(0.1)
        return None
    node['graph'].spin_until(lambda: len(node['outputs']) > count, 5.0,
                             f'the output of tick {node["tick"]}')
    msg = node['outputs'][-1]
    assert len(node['outputs']) == count + 1
    assert Time.from_msg(msg.header.stamp).nanoseconds == now.nanoseconds, \
        'not stamped with the simulated time'
    return read_message('twist_stamped', msg)


class TestDefaultConfigTimerMode:
    """config/peis_shaper.yaml unchanged: timer mode at 100 Hz, Float64MultiArray."""

    @pytest.fixture
    def node(self, default_node):
        """Return the class's node."""
        return default_node

    def _wait_outputs(self, node, count, timeout=10.0):
        node['graph'].spin_until(lambda: len(node['outputs']) >= count, timeout,
                                 f'{count} outputs')

    def test_no_output_before_the_first_input(self, node):
        node['graph'].spin_until(lambda: node['diagnostics'], 5.0, '/diagnostics')
        node['graph'].spin(0.3)
        assert node['outputs'] == []
        channel = node['diagnostics'][-1].status[1]
        assert channel.message == 'waiting for the first input'

    def test_first_input_is_held_at_rest(self, node):
        start = np.array([0.3, -1.2, 2.0])
        node['publisher'].publish(Float64MultiArray(data=start.tolist()))
        self._wait_outputs(node, 20)
        for msg in node['outputs']:
            np.testing.assert_array_equal(msg.data, start)
        node['start'] = start

    def test_step_is_the_core_step_response_from_the_tick_that_sees_it(self, node):
        start = node['start']
        target = start + np.array([1.0, 0.5, -2.0])
        shaper, _ = oracle_shaper(node['parameters'])
        count = len(node['outputs'])
        node['publisher'].publish(Float64MultiArray(data=target.tolist()))
        _wait_until_moved(node, count, start, shaper.span + 10)
        outputs = np.array([m.data for m in node['outputs'][count:]])
        k = _first_change(outputs, start)
        moved = outputs[k:k + shaper.span + 10]
        expected = _step_response(node['parameters'], start, target, len(moved))
        np.testing.assert_allclose(moved, expected, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(moved[-1], target)
        node['start'] = target

    def test_keeps_publishing_at_rate_when_settled(self, node):
        """
        Settled, the node goes on publishing the held input at rate_hz, one message a tick.

        Counted by the node between two /diagnostics reports, timed by their stamps (the node's
        clock), so a loaded machine's late deliveries cannot blur the count: every tick
        published, and the ticks with those the node reports missed fill the interval at
        100 Hz. Missed ticks are load, up to a bound: a node that misses more than
        ``MISSED_SHARE`` of its ticks in every one of ``RATE_WINDOWS`` windows (a timer at half
        the rate, say) fails. One window
        is not enough: CI once saw a loaded two-worker run miss 115 ticks of 203 in one.
        """
        graph = node['graph']

        def report(after):
            graph.spin_until(lambda: len(node['diagnostics']) > after, 5.0, '/diagnostics')
            message = node['diagnostics'][-1]
            shaper, channel = ({kv.key: kv.value for kv in status.values}
                               for status in message.status[:2])
            stamp = message.header.stamp
            return (stamp.sec + 1e-9 * stamp.nanosec, int(shaper['ticks']),
                    int(shaper['missed_ticks']), int(channel['published']))

        count = len(node['outputs'])
        windows = []
        end = report(len(node['diagnostics']))
        for _ in range(RATE_WINDOWS):
            (start_s, ticks_0, missed_0, published_0) = end
            end = report(len(node['diagnostics']) + 1)
            end_s, ticks_1, missed_1, published_1 = end
            ticks, missed = ticks_1 - ticks_0, missed_1 - missed_0
            slots = 100.0 * (end_s - start_s)
            assert slots > 150.0  # two report periods
            # Each count is read when its report is made: a tick may fall between two reads.
            assert abs((published_1 - published_0) - ticks) <= 1, (
                published_1 - published_0, ticks)
            assert abs(ticks + missed - slots) <= 3.0, (ticks, missed, slots)
            windows.append((missed, slots))
            if missed <= MISSED_SHARE * slots:
                break
        else:
            pytest.fail(f'over {MISSED_SHARE:.0%} of the ticks missed in each window '
                        f'(missed, slots): {windows}')
        assert len(node['outputs']) > count
        np.testing.assert_array_equal(node['outputs'][-1].data, node['start'])

    def test_publish_when_settled_false_publishes_only_moves(self, node):
        graph = node['graph']
        [result] = graph.set_parameters([Parameter('publish_when_settled', value=False)])
        assert result.successful, result.reason
        try:
            # Counted by the node (its channel's published messages in two reports): this
            # test's own count could still take in a loaded machine's late deliveries.
            def published(after):
                graph.spin_until(lambda: len(node['diagnostics']) > after, 5.0, '/diagnostics')
                status = node['diagnostics'][-1].status[1]
                return int({kv.key: kv.value for kv in status.values}['published'])

            first = published(len(node['diagnostics']))
            assert published(len(node['diagnostics'])) == first, 'published while settled'
            count = len(node['outputs'])
            graph.spin(0.5)
            assert len(node['outputs']) == count, 'published while settled'
            start = node['start']
            target = start - 1.0
            shaper, _ = oracle_shaper(node['parameters'])
            node['publisher'].publish(Float64MultiArray(data=target.tolist()))
            self._wait_outputs(node, count + shaper.span, timeout=30.0)
            graph.spin(0.5 + shaper.span * 0.01)
            outputs = np.array([m.data for m in node['outputs'][count:]])
            # Every tick of the move, up to and including the one reaching the target.
            assert len(outputs) <= shaper.span + 1
            np.testing.assert_array_equal(outputs[-1], target)
            expected = _step_response(node['parameters'], start, target, len(outputs))
            np.testing.assert_allclose(outputs, expected, rtol=0, atol=1e-9)
            node['start'] = target
        finally:
            graph.set_parameters([Parameter('publish_when_settled', value=True)])

    def test_diagnostics_count_timer_overruns(self, node):
        """
        A node stopped for 0.3 s (30 periods at 100 Hz) counts a late tick and ~29 missed.

        The bounds hold on a loaded machine: the stop is timed here (the node is stopped at
        least from SIGSTOP's return to SIGCONT, at most from before SIGSTOP to after SIGCONT's
        return), and what the load makes the node miss anyway is measured over as many
        reports just before (the baseline), allowed three times over (load varies from window
        to window: beside two busy loops, load 6, a window missed 12 against a baseline of 4,
        docs/reliability.md). A count of one per stop, or of every tick twice, still fails on a
        quiet machine.
        """
        graph = node['graph']
        rate_hz = 100.0

        def shaper_values(after: int):
            graph.spin_until(lambda: len(node['diagnostics']) > after, 5.0, '/diagnostics')
            status = node['diagnostics'][-1].status[0]
            return {kv.key: kv.value for kv in status.values}

        def missed(values):
            return int(values['missed_ticks'])

        first = shaper_values(len(node['diagnostics']))
        assert first['mode'] == 'timer'
        # The measured window below spans two to three reports: the baseline spans three.
        before = shaper_values(len(node['diagnostics']) + 2)
        background = missed(before) - missed(first)
        count = len(node['diagnostics'])
        pid = node['process'].process.pid
        outer_start = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        inner_start = time.monotonic()
        try:
            time.sleep(0.3)
        finally:
            inner_end = time.monotonic()
            os.kill(pid, signal.SIGCONT)
            outer_end = time.monotonic()
        # The first report after the stop may have been due during it: take the second.
        after = shaper_values(count + 1)
        overruns = int(after['timer_overruns']) - int(before['timer_overruns'])
        counted = missed(after) - missed(before)
        low = int((inner_end - inner_start) * rate_hz) - 2
        high = int((outer_end - outer_start) * rate_hz) + 3 * background + 3
        assert overruns >= 1
        assert low <= counted <= high, (counted, low, high, background)
        assert int(after['ticks']) > int(before['ticks'])


class TestArmJointStateConfig:
    """config/arm_joint_state.yaml: six joints by name, positions and velocities, 125 Hz."""

    @pytest.fixture
    def node(self, arm_node):
        """Return the class's node."""
        return arm_node

    JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
              'wrist_2_joint', 'wrist_3_joint']

    def _publish(self, node, values, order):
        node['publisher'].publish(build_message('joint_state', values, self.JOINTS, order))

    def test_joint_step_mapped_by_name_is_the_core_step_response(self, node):
        graph = node['graph']
        assert node['parameters']['rate_hz'] == 125.0
        rng = np.random.default_rng(5)
        start = rng.uniform(-1.0, 1.0, 12)  # 6 positions, 6 velocities
        self._publish(node, start, rng.permutation(6))
        graph.spin_until(lambda: len(node['outputs']) >= 5, 10.0, 'outputs')
        outputs = [read_message('joint_state', m) for m in node['outputs']]
        for output in outputs:
            np.testing.assert_array_equal(output, start)
        assert list(node['outputs'][-1].name) == self.JOINTS
        target = start + rng.uniform(-0.5, 0.5, 12)
        shaper, _ = oracle_shaper(node['parameters'])
        count = len(node['outputs'])
        self._publish(node, target, rng.permutation(6))
        _wait_until_moved(node, count, start, shaper.span + 5,
                          read=lambda msg: read_message('joint_state', msg))
        outputs = np.array([read_message('joint_state', m) for m in node['outputs'][count:]])
        k = _first_change(outputs, start)
        moved = outputs[k:k + shaper.span + 5]
        np.testing.assert_allclose(
            moved, _step_response(node['parameters'], start, target, len(moved)),
            rtol=0, atol=1e-9)
        np.testing.assert_array_equal(moved[-1], target)

    def test_unknown_joint_is_dropped(self, node):
        graph = node['graph']
        held = read_message('joint_state', node['outputs'][-1])
        message = build_message('joint_state', np.zeros(12), self.JOINTS)
        message.name = self.JOINTS[:5] + ['gripper_joint']
        diagnostics = graph.subscribe(DiagnosticArray, '/diagnostics')
        node['publisher'].publish(message)
        graph.spin_until(lambda: len(diagnostics) >= 2, 15.0, '/diagnostics')
        values = {kv.key: kv.value for kv in diagnostics[-1].status[1].values}
        assert values['dropped_unknown_joint'] == '1'
        np.testing.assert_array_equal(read_message('joint_state', node['outputs'][-1]), held)


class TestCraneConfigOnSimulatedTime:
    """config/crane_twist_stamped.yaml with use_sim_time: ticks follow /clock; zeta given as 0."""

    @pytest.fixture
    def node(self, crane_node):
        """Return the class's node."""
        return crane_node

    def test_integer_zeta_in_parameters_is_read_as_double(self, node):
        value = node['graph'].get_parameter_values(['zeta'])['zeta']
        assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 0.0
        assert 'zeta: integer 0 read as 0.0' in node['process'].output()

    def test_no_tick_without_input(self, node):
        for _ in range(3):
            assert _advance_clock(node, expect_output=False) is None
        assert node['outputs'] == []

    def test_every_clock_tick_is_one_sample(self, node):
        start = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        msg = build_message('twist_stamped', start)
        node['publisher'].publish(msg)
        node['graph'].spin(0.2)  # delivered while simulated time stands still
        np.testing.assert_array_equal(_advance_clock(node), start)
        target = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # trolley at 0.5 m/s
        node['publisher'].publish(build_message('twist_stamped', target))
        node['graph'].spin(0.2)
        shaper, _ = oracle_shaper(node['parameters'])
        moved = np.array([_advance_clock(node) for _ in range(shaper.span + 2)])
        np.testing.assert_allclose(
            moved, _step_response(node['parameters'], start, target, len(moved)),
            rtol=0, atol=1e-9)
        np.testing.assert_array_equal(moved[-1], target)
        assert node['outputs'][-1].header.frame_id == 'base'
