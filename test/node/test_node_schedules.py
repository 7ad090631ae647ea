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
      plan_topic: hoist_plan
      joint: hoist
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
        from trajectory_msgs.msg import JointTrajectory
        self.plan = graph.publisher(JointTrajectory, '/hoist_plan')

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


def test_the_node_shapes_with_the_shaper_phase_spaced_on_a_plan(node):
    """A plan covering an update: the node's taps are a phase-spaced train, shaped bumplessly."""
    from builtin_interfaces.msg import Duration
    from peis_ros.core.discrete import DiscreteShaper
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    values, _ = node.schedule_status()
    received, refused = int(values['plans_received']), int(values['plans_refused'])
    bad = JointTrajectory(joint_names=['boom'], points=[JointTrajectoryPoint(
        positions=[1.0], velocities=[0.0], time_from_start=Duration(sec=0))])
    node.plan.publish(bad)
    node.graph.spin_until(lambda: node.schedule_status()[0]['plans_refused'] == str(
        refused + 1), 10.0, 'the plan of another joint refused')
    # The hoist from 1.0 m (at rest on arrival) to 0.6 m over 60 s: it covers this test.
    node.plan.publish(JointTrajectory(joint_names=['hoist'], points=[
        JointTrajectoryPoint(positions=[1.0], velocities=[0.0], time_from_start=Duration()),
        JointTrajectoryPoint(positions=[0.6], velocities=[0.0],
                             time_from_start=Duration(sec=60))]))
    node.graph.spin_until(lambda: node.schedule_status()[0]['plans_received'] == str(
        received + 1), 10.0, 'the plan received')
    hold = node.channel.drive(np.zeros(900))  # at rest at 0 under any shaper
    assert hold[-1] == 0.0
    # One update per 100 s from now: the first at once (a live rate_hz), inside the plan.
    assert node.set_atomically(rope__rate_hz=0.01).successful
    node.rope.publish(Float64(data=1.0))
    present = pendulum_shaper(1.0)

    def planned_taps():
        return (not node.taps_are(present)
                and node.schedule_status()[0]['shaper_from'] == 'plan (phase-spaced)')

    node.graph.spin_until(planned_taps, 10.0, 'the phase-spaced taps')
    table = shaper_table(node.taps[-1])
    spaced = DiscreteShaper(table['delay_samples'].astype(int), table['weight'], 1.0 / RATE_HZ)
    assert spaced.span < present.span  # the rope shortens: the pendulum speeds up
    signal = np.concatenate((np.linspace(0.0, 1.0, 80), np.full(900, 1.0)))
    outputs = node.channel.drive(signal).reshape(-1)
    expected = shape_scheduled([(0, spaced)], signal, 1.0 / RATE_HZ, initial=0.0)
    assert np.max(np.abs(expected - shape_signal(present, signal, 1.0 / RATE_HZ,
                                                 initial=0.0))) > 1e-3
    np.testing.assert_allclose(outputs, expected, rtol=0, atol=1e-9)
    values, status = node.schedule_status()
    assert int(values['planned_updates']) >= 1 and values['plan_topic'] == '/hoist_plan'
    assert "joint 'hoist' is not in it" in values['last_plan_refusal']
    assert node.set_atomically(rope__rate_hz=1000.0).successful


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


def _schedules_on_a_plan(plan_weights='velocity'):
    """Return (Schedules, runner, applied designs) on a stand-in node, rope with a plan."""
    from types import SimpleNamespace
    from peis_ros.config.plan import build_shaper, design_plan, ShapingPlan
    from peis_ros.config.schedules import build_schedule
    from peis_ros.node.design_worker import DesignCache
    from peis_ros.node.schedules import _Runner, Schedules
    sample_period = 0.001
    config = build_schedule('rope', {'rope.applies_to': ['trolley'], 'rope.joint': 'hoist',
                                     'rope.plan_topic': 'hoist_plan', 'rope.rate_hz': 20.0,
                                     'rope.plan_weights': plan_weights}, ['trolley'], [])
    runner = _Runner(config, {'type': 'float64', 'topic': '/rope', 'joint': 'hoist',
                              'index': 0})
    applied = []

    def apply_design(plan_design, expected=None, publish=True):
        node._plan_design = plan_design
        applied.append(plan_design)
        return True

    start = ShapingPlan.from_values({'shaper': 'pei', 'humps': 2, 'zeta': 0.0,
                                     'omega_n': 3.0}, ['trolley'])
    node = SimpleNamespace(
        _plan_design=design_plan(start, {'trolley': 1},
                                 lambda c: build_shaper(c, sample_period), sample_period),
        _apply_design=apply_design, _warn=lambda *args: None, _check_history=lambda d: None,
        _sample_period=sample_period,
        _channels=[SimpleNamespace(name='trolley', codec=SimpleNamespace(axes=1))],
        get_clock=lambda: SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=5 * 10**9)))
    schedules = Schedules.__new__(Schedules)
    schedules.node, schedules.runners = node, {'rope': runner}
    schedules.cache = DesignCache(sample_period, rescale=True)
    schedules.longest_update_s = schedules.total_update_s = 0.0
    schedules.applied_updates = schedules.design_refusals = 0
    schedules._closing = False
    schedules._wake = SimpleNamespace(set=lambda: None)
    schedules._tables_behind, schedules._tables_published_ns = False, -(1 << 62)
    schedules.node._publish_shaper = lambda: None
    return schedules, runner, applied


def _hoist_plan(**fields):
    """Return a JointTrajectory of the hoist: 2.0 -> 0.5 m over 4 s (quintic, at rest)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=fields.get('joint_names', ['hoist']))
    for seconds, length, velocity in ((0, 2.0, 0.0), (2, 1.25, -0.5625), (4, 0.5, 0.0)):
        msg.points.append(JointTrajectoryPoint(
            positions=[fields.get('nan', length) if seconds == 2 else length],
            velocities=[velocity], accelerations=[0.0],
            time_from_start=Duration(sec=seconds)))
    return msg


def test_an_update_inside_a_plan_is_the_core_phase_spaced_shaper():
    """The node's update, fed a plan, applies core.schedule.planned_shaper's train exactly."""
    from peis_ros.config.schedules import read_plan
    from peis_ros.core.schedule import planned_shaper, shape_scheduled
    from peis_ros.node.schedules import plan_fields
    from peis_ros.core.streaming import StreamingShaper
    schedules, runner, applied = _schedules_on_a_plan()
    now = 10**12
    runner.latest, runner.received_ns = 2.0, now
    schedules._on_plan(runner, _hoist_plan())
    assert runner.plans_received == 1 and runner.plans_refused == 0
    runner.plan_origin_ns = now - 500_000_000  # the plan came 0.5 s before this update
    schedules.update(now)
    [design] = applied
    [[axis]] = [designs for _, designs in design.channels]
    plan = read_plan(runner.config, 'hoist', receipt_ns=5 * 10**9, **plan_fields(_hoist_plan()))
    omega = math.sqrt(GRAVITY / 2.0)
    expected = planned_shaper(pei(2, zeta=0.0, omega_n=omega), omega, runner.config.schedule,
                              plan, 0, 0.5, 0.5)
    np.testing.assert_allclose(axis.train.times, expected.times, rtol=0, atol=1e-12)
    np.testing.assert_allclose(axis.train.amplitudes, expected.amplitudes, rtol=0, atol=1e-12)
    assert axis.train.design['phase_spaced'] == 1.0
    assert np.max(np.abs(np.asarray(expected.times)
                         - pei(2, zeta=0.0, omega_n=omega).times)) > 0.05
    assert runner.plan_in_force and (runner.planned_updates, runner.present_updates) == (1, 0)
    # Each period inside the plan updates (no dead band: the coming motion moves) ...
    schedules.update(now + 60_000_000)
    assert len(applied) == 2 and runner.planned_updates == 2
    # ... and the first update once it no longer moves within the coming span (here: after
    # its end) puts the present design back.
    schedules.update(now + 4_000_000_000)
    assert len(applied) == 3 and not runner.plan_in_force and runner.present_updates == 1
    [[present]] = [designs for _, designs in applied[-1].channels]
    assert 'phase_spaced' not in present.train.design
    np.testing.assert_allclose(present.train.times, pei(2, zeta=0.0, omega_n=omega).times,
                               rtol=0, atol=1e-12)
    # The streams shape with the shapers in force, bumplessly: as the core's reference.
    shapers = [schedules.node._plan_design.primary.discrete] + [
        dict(d.channels)['trolley'][0].discrete for d in applied]
    signal = np.clip(np.arange(9000) * 0.001 / 3.0, 0.0, 1.0) ** 2
    changes = list(zip((0, 100, 160, 4100), shapers))
    streaming = StreamingShaper(shapers[0], 0.001, initial=0.0)
    outputs = []
    for k, value in enumerate(signal):
        for at, shaper in changes[1:]:
            if k == at:
                streaming.set_shaper(shaper)
        outputs.append(streaming.step(value))
    np.testing.assert_allclose(outputs, shape_scheduled(changes, signal, 0.001, initial=0.0),
                               rtol=0, atol=1e-9)


def test_a_plan_that_holds_over_the_coming_span_is_the_present_design():
    """Before a plan's motion (the JTC's bridge to a later first point, at rest there)."""
    from builtin_interfaces.msg import Duration
    schedules, runner, applied = _schedules_on_a_plan()
    msg = _hoist_plan()
    for point in msg.points:  # the motion starts 20 s after it arrives, from 2.0 m
        point.time_from_start = Duration(sec=point.time_from_start.sec + 20)
    now = 10**12
    runner.latest, runner.received_ns = 2.0, now
    schedules._on_plan(runner, msg, monotonic_ns=now)
    assert runner.plans_received == 1, runner.last_plan_refusal
    schedules.update(now)
    assert (runner.planned_updates, runner.present_updates) == (0, 1)
    [[axis]] = [designs for _, designs in applied[-1].channels]
    assert 'phase_spaced' not in axis.train.design
    # Once the motion is within the coming span (PEI-IS2 at 2.0 m: 4.26 s), phase-spaced.
    schedules.update(now + 14 * 10**9)
    assert runner.planned_updates == 0
    schedules.update(now + 16 * 10**9)
    assert runner.planned_updates == 1 and runner.plan_in_force


@pytest.mark.parametrize('fields, reason', [
    ({'joint_names': ['boom']}, "joint 'hoist' is not in it"),
    ({'nan': math.nan}, 'must be finite'),
])
def test_a_refused_plan_is_counted_and_disturbs_nothing(fields, reason):
    schedules, runner, applied = _schedules_on_a_plan()
    schedules._on_plan(runner, _hoist_plan())
    kept = runner.plan
    schedules._on_plan(runner, _hoist_plan(**fields))
    assert runner.plan is kept and runner.plans_refused == 1 and runner.plans_received == 1
    assert reason in runner.last_plan_refusal and not applied
    values = {kv.key: kv.value for kv in _statuses(schedules)[0].values}
    assert values['plans_refused'] == '1' and reason in values['last_plan_refusal']
    # A plan that does not cover now: the present design, as without a plan.
    runner.latest, runner.received_ns = 1.0, 10**12
    runner.plan_origin_ns = 10**12 - 5 * 10**9
    schedules.update(10**12)
    assert runner.present_updates == 1 and runner.planned_updates == 0
    [[axis]] = [designs for _, designs in applied[-1].channels]
    assert 'phase_spaced' not in axis.train.design


def _statuses(schedules):
    from types import SimpleNamespace
    schedules.node.get_name = lambda: 'peis_shaper'
    schedules.node.get_fully_qualified_name = lambda: '/peis_shaper'
    schedules.cache = getattr(schedules, 'cache', SimpleNamespace(rescaled=0))
    return schedules.statuses()
