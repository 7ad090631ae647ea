"""
Scheduled shaping in the node: a rope length moves the trolley's mode, compared with the core.

One node process (message mode, 100 Hz, one float64 channel ``trolley``, PEI-IS2) with a
pendulum schedule ``rope`` on ``hoist_length``. The trolley moves in chunks; between chunks
the rope length changes, and the node's ~/discrete_taps are awaited to be the core's taps of
the new pendulum frequency. The node's outputs must equal the core's time-varying shaping
(:func:`peis_ros.core.schedule.shape_scheduled`) with each shaper in force from the chunk it
was set before, to 1e-9; the signal is chosen so that the schedule matters. Refused variables
(NaN, a negative length) are counted on /diagnostics and change nothing; a dead band holds
small changes; a live law change is checked; a silent variable goes stale, the shaper stays.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from node_harness import latched_shaper_topics, running_node_on, shaper_table
import numpy as np
from peis_ros.core.discrete import discretize
from peis_ros.core.schedule import shape_scheduled
from peis_ros.core.shapers import pei
from peis_ros.core.streaming import shape_signal
import pytest
from rclpy.parameter import Parameter
from ros_helpers import ChannelDriver
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
GRAVITY = 9.80665
CONFIG = f"""
/**:
  ros__parameters:
    rate_hz: {RATE_HZ}
    mode: message
    qos_depth: 1000
    channels: [trolley]
    trolley:
      type: float64
    shaper: pei
    humps: 2
    zeta: 0.0
    omega_n: 3.0
    schedules: [rope]
    rope:
      law: pendulum
      topic: hoist_length
      gravity: {GRAVITY}
      applies_to: [trolley]
      rate_hz: 1000.0
      timeout_s: 1.5
"""


class ScheduledNode:
    """The node, its trolley channel, the rope-length publisher and the latched taps."""

    def __init__(self, process, graph):
        self.process, self.graph = process, graph
        graph.parameters()
        self.channel = ChannelDriver(graph, 'float64', '/trolley', '/trolley_shaped', 1)
        self.trains, self.taps = latched_shaper_topics(graph)
        self.diagnostics = graph.subscribe(DiagnosticArray, '/diagnostics')
        self.rope = graph.publisher(Float64, '/hoist_length')

    def schedule_status(self):
        """Return the values of the next /diagnostics ``schedule rope`` status, and it."""
        count = len(self.diagnostics)
        self.graph.spin_until(lambda: len(self.diagnostics) > count, 5.0, '/diagnostics')
        [status] = [s for s in self.diagnostics[-1].status if s.name.endswith('schedule rope')]
        return {kv.key: kv.value for kv in status.values}, status

    def set_atomically(self, **values):
        """Set parameters (``rope__law`` for ``rope.law``) all or none; return the result."""
        parameters = [Parameter(name.replace('__', '.'), value=value)
                      for name, value in values.items()]
        return self.graph.call(
            self.graph.parameters().set_parameters_atomically(parameters)).result

    def taps_are(self, shaper):
        """Return whether the latest ~/discrete_taps are ``shaper``'s."""
        table = shaper_table(self.taps[-1])
        return (table['delay_samples'].shape == shaper.delays.shape
                and np.array_equal(table['delay_samples'], shaper.delays)
                and np.allclose(table['weight'], shaper.weights, rtol=0, atol=1e-12))

    def set_length(self, length_m):
        """Publish a rope length; wait until the node shapes with its pendulum's PEI-IS2."""
        shaper = pendulum_shaper(length_m)
        self.rope.publish(Float64(data=float(length_m)))
        self.graph.spin_until(lambda: self.taps_are(shaper), 10.0,
                              f'the taps of the pendulum of {length_m} m')
        return shaper


def pendulum_shaper(length_m):
    """Return the core's discrete PEI-IS2 of the pendulum of ``length_m``."""
    return discretize(pei(2, zeta=0.0, omega_n=math.sqrt(GRAVITY / length_m)), 1.0 / RATE_HZ)


@pytest.fixture(scope='module')
def node(tmp_path_factory):
    """Start the node on the crane configuration."""
    with running_node_on(tmp_path_factory, 'crane', CONFIG, ScheduledNode) as harness:
        yield harness


def test_node_output_equals_the_core_time_varying_shaping(node):
    values, status = node.schedule_status()
    assert values['updates'] == '0' and 'waiting for the variable' in status.message
    start = discretize(pei(2, zeta=0.0, omega_n=3.0), 1.0 / RATE_HZ)
    assert node.taps_are(start)
    t = np.arange(120) / RATE_HZ
    ramp = np.clip(t / 0.6, 0.0, 1.0)
    # Chunks of a move in progress at every change: a ramp, a sine, a step, a hold.
    chunks = [ramp[:60], 1.0 + 0.4 * np.sin(5.0 * t[:50]), np.full(40, -0.5),
              np.full(400, 2.0)]
    lengths = [None, 2.0, 0.5, 1.2]
    outputs, changes, index = [], [(0, start)], 0
    for chunk, length in zip(chunks, lengths):
        if length is not None:
            changes.append((index, node.set_length(length)))
        outputs.append(node.channel.drive(chunk))
        index += len(chunk)
    signal = np.concatenate(chunks)
    outputs = np.concatenate(outputs).reshape(-1)
    expected = shape_scheduled(changes, signal, 1.0 / RATE_HZ, initial=signal[0])
    unscheduled = shape_signal(start, signal, 1.0 / RATE_HZ, initial=signal[0])
    assert np.max(np.abs(expected - unscheduled)) > 1e-2, 'the schedule changes nothing here'
    np.testing.assert_allclose(outputs, expected, rtol=0, atol=1e-9)
    assert outputs[-1] == 2.0
    # The same length again (inside the dead band: no update) so that a slow drive above
    # cannot have let the variable go stale (timeout_s 1.5) before the status is read.
    node.rope.publish(Float64(data=1.2))
    values, status = node.schedule_status()
    assert values['updates'] == '3' and values['scheduled_value'] == '1.2'
    # Each an omega_n change of a PEI-IS2: rescaled from the start-up design, not designed.
    assert values['rescaled_designs'] == '3'
    assert float(values['omega_n_rad_s']) == pytest.approx(math.sqrt(GRAVITY / 1.2), rel=1e-15)
    assert status.level == b'\x00', status.message


def test_refused_variables_are_counted_and_change_nothing(node):
    node.set_length(1.0)
    before, _ = node.schedule_status()
    for bad in (float('nan'), -0.3, float('inf'), 0.0):
        node.rope.publish(Float64(data=bad))
    node.graph.spin_until(lambda: int(node.schedule_status()[0]['refused'])
                          >= int(before['refused']) + 4, 10.0, '4 refusals on /diagnostics')
    after, _ = node.schedule_status()
    assert after['updates'] == before['updates'] and after['scheduled_value'] == '1.0'
    assert 'must be > 0' in after['last_refusal'] or 'not finite' in after['last_refusal']
    assert node.taps_are(pendulum_shaper(1.0))
    assert 'refused the variable on /hoist_length' in node.process.output()


def test_dead_band_and_live_law_changes(node):
    node.set_length(1.0)
    [result] = node.graph.set_parameters([Parameter('rope.dead_band', value=0.2)])
    assert result.successful, result.reason
    node.rope.publish(Float64(data=1.1))  # within the dead band: held
    node.graph.spin(0.5)
    values, _ = node.schedule_status()
    assert values['scheduled_value'] == '1.0' and values['variable'] == '1.1'
    assert node.taps_are(pendulum_shaper(1.0))
    node.set_length(1.5)  # beyond it: updated
    # A table that is not increasing is refused with the reason, the pendulum kept.
    result = node.set_atomically(rope__law='table', rope__table__x=[1.0, 0.5],
                                 rope__table__omega_n=[2.0, 3.0])
    assert not result.successful and 'strictly increasing' in result.reason, result.reason
    assert 'keeps pendulum' in result.reason
    # A good table: the newest length (1.5 m) is evaluated with it at once, clamped above.
    result = node.set_atomically(rope__law='table', rope__table__x=[0.5, 1.0],
                                 rope__table__omega_n=[4.0, 3.0])
    assert result.successful, result.reason
    table_end = discretize(pei(2, zeta=0.0, omega_n=3.0), 1.0 / RATE_HZ)
    node.graph.spin_until(lambda: node.taps_are(table_end), 10.0, 'the table shaper')
    values, status = node.schedule_status()
    assert values['clamped'] == 'true' and 'clamped' in status.message
    assert status.level == b'\x01'


def test_a_silent_variable_goes_stale_and_the_shaper_stays(node):
    result = node.set_atomically(rope__law='pendulum', rope__dead_band=0.0)
    assert result.successful, result.reason
    shaper = node.set_length(0.8)
    node.graph.spin(2.0)  # > timeout_s = 1.5
    values, status = node.schedule_status()
    assert values['stale'] == 'true' and 'stale' in status.message
    assert status.level == b'\x01'
    assert node.taps_are(shaper)
    assert 'no message on /hoist_length for 1.5 s' in node.process.output()
    node.set_length(0.9)  # fresh again
    values, _ = node.schedule_status()
    assert values['stale'] == 'false'


def test_the_variable_of_each_message_type():
    from peis_ros.node.schedules import read_variable
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    state = JointState(name=['slew', 'hoist'], position=[0.3, 1.75])
    assert read_variable('joint_state', state, joint='hoist') == 1.75
    with pytest.raises(ValueError, match="joint 'boom' is not in the message"):
        read_variable('joint_state', state, joint='boom')
    with pytest.raises(ValueError, match='no position'):
        read_variable('joint_state', JointState(name=['hoist']), joint='hoist')
    array = Float64MultiArray(data=[4.0, 5.5])
    assert read_variable('float64_multi_array', array, index=1) == 5.5
    with pytest.raises(ValueError, match='index 2 is beyond the 2 values'):
        read_variable('float64_multi_array', array, index=2)
    assert read_variable('float64', Float64(data=2.5)) == 2.5


def test_a_table_set_while_an_update_is_designed_is_evaluated_next():
    """A live law (the identifier's new table) landing during a design is not lost."""
    import time
    from types import SimpleNamespace
    from peis_ros.config.plan import ShapingPlan
    from peis_ros.config.schedules import build_schedule
    from peis_ros.node.schedules import _Runner, Schedules

    def table(omega_n):
        return build_schedule('rope', {'rope.law': 'table', 'rope.applies_to': ['trolley'],
                                       'rope.table.x': [0.5, 2.0],
                                       'rope.table.omega_n': [omega_n, omega_n]},
                              ['trolley'], [])

    runner = _Runner(table(3.0), {'type': 'float64', 'topic': '/rope', 'joint': '', 'index': 0})
    runner.latest, runner.received_ns = 1.0, time.monotonic_ns()
    applied = []

    def apply_design(plan_design, expected=None, publish=True):
        node._plan_design = plan_design
        applied.append(plan_design.plan.axis_list('trolley', 'omega_n'))
        return True

    node = SimpleNamespace(_plan_design=SimpleNamespace(plan=ShapingPlan.from_values(
        {}, ['trolley'])), _apply_design=apply_design, _warn=lambda *args: None,
        _channels=[SimpleNamespace(name='trolley')], _sample_period=1e-3,
        _publish_shaper=lambda: None)
    # No schedule declared (no parameters to declare): the runner is put in by hand.
    schedules = Schedules(node, {'schedules': [], 'modes': []})
    schedules.runners = {'rope': runner}

    def design(plan):
        if not applied:  # the new table is set (Schedules._apply) while this one designs
            runner.config, runner.force = table(4.0), True
        return SimpleNamespace(plan=plan)

    schedules._design = design
    schedules.update(time.monotonic_ns())
    assert applied == [(3.0,)]
    schedules.update(time.monotonic_ns() + 10**9)
    assert applied == [(3.0,), (4.0,)] and not runner.force
