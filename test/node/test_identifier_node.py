"""
The peis_identifier node in a real graph: the shaper, the identifier, a simulated plant.

The plant (peis_ros.demo.adapt.run_adaptive) publishes its deflection plus sensor noise; the
identifier, apply: true, retunes the shaper from the vibration after each move. Checked: it
converges to within 1 % of the plant's mode within 3 moves, stops retuning once stable,
retunes again when the mode changes (a payload change), never retunes a plant that does not
vibrate; and it refuses unknown or unusable parameters.
"""

import math
import os
import re
import subprocess
import sys

from figure_checks import assert_curves_drawn
from peis_ros.core.plant import Mode
from peis_ros.demo.adapt import run_adaptive
from peis_ros.tools.domain_ids import reserved_domain_id
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FIRST, SECOND = Mode(2 * math.pi * 2.5, 0.05), Mode(2 * math.pi * 3.0, 0.05)
# Residual vibration (fraction of the unshaped move's) a converged shaper may leave above the
# design's prediction at the true mode (0 for the exact discrete design): the estimate's error
# (< 0.5 %) through PEI-IS2's flat notch, and rounding.
CONVERGED_MARGIN = 0.005


def _within(omega_n, mode, tolerance=0.01):
    return abs(omega_n / mode.omega_n - 1.0) <= tolerance


@pytest.fixture(scope='module')
def payload_change():
    """Eight moves: the plant's mode at 2.5 Hz for four, then 3.0 Hz (shaper starts at 2 Hz)."""
    with reserved_domain_id() as domain_id:
        return run_adaptive([FIRST] * 4 + [SECOND] * 4, domain_id=domain_id, seed=1)


def _retunes_before(run, move):
    """Retunes that landed before move ``move`` (1-based) began."""
    return [r for r in run.retunes if r['sample'] < run.move_starts[move - 1]]


def test_converges_within_three_moves_and_the_residual_falls(payload_change):
    run = payload_change
    detail = (run.retunes, run.moves, run.identifier_log[-3000:])
    # After the windows of at most three moves the shaper is within 1 % of the mode.
    converged = [r for r in _retunes_before(run, 4) if _within(r['omega_n'], FIRST)]
    assert converged, detail
    # And the residual of moves 4 (the latest) is the design's at the true frequency.
    for row in run.moves[3:4]:
        assert row.ratio <= row.predicted_true + CONVERGED_MARGIN, detail
    assert run.moves[0].ratio > 0.02  # the mistuned start did vibrate


def test_stops_retuning_once_stable(payload_change):
    run = payload_change
    first_converged = next(r for r in run.retunes if _within(r['omega_n'], FIRST))
    later = [r for r in run.retunes if first_converged['sample'] < r['sample'] <
             run.move_starts[4]]
    assert later == [], (run.retunes, run.identifier_log[-3000:])
    assert int(run.identifier_diagnostics['skipped_hysteresis']) + int(
        run.identifier_diagnostics['skipped_low_confidence']) + int(
        run.identifier_diagnostics['no_mode']) >= 2, run.identifier_diagnostics


def test_retunes_again_when_the_mode_changes(payload_change):
    run = payload_change
    detail = (run.retunes, run.moves, run.identifier_log[-4000:])
    after_change = [r for r in run.retunes if r['sample'] >= run.move_starts[4]]
    assert after_change and _within(after_change[-1]['omega_n'], SECOND), detail
    converged = [r for r in after_change if _within(r['omega_n'], SECOND)
                 and r['sample'] < run.move_starts[7]]
    assert converged, detail
    assert run.moves[7].ratio <= run.moves[7].predicted_true + CONVERGED_MARGIN, detail
    # Every retune was accepted by the shaper, and counted.
    assert run.identifier_diagnostics['refused'] == '0'
    assert int(run.identifier_diagnostics['retunes']) == len(run.retunes), detail


def test_never_retunes_a_plant_without_vibration(ros_domain_id):
    run = run_adaptive([None] * 4, domain_id=ros_domain_id, seed=2)
    assert run.retunes == [], run.identifier_log
    assert int(run.identifier_diagnostics['windows']) >= 3, run.identifier_diagnostics
    assert run.identifier_diagnostics['retunes'] == '0'
    assert int(run.identifier_diagnostics['no_mode']) == int(
        run.identifier_diagnostics['windows']), run.identifier_log


def test_retunes_one_axis_of_a_channel(ros_domain_id):
    """target.channel/target.joint: the axis's element of setpoint.omega_n (issue 26)."""
    run = run_adaptive(
        [FIRST] * 3, domain_id=ros_domain_id, seed=3,
        shaper_args=['-p', 'setpoint.axes:=1', '-p', 'setpoint.omega_n:=[12.566370614359172]'],
        identifier_args=['-p', 'target.channel:=setpoint', '-p', 'target.joint:=0'])
    detail = (run.identifier_log[-3000:], run.shaper_log[-2000:])
    assert 'apply=true (target peis_shaper, setpoint axis 0)' in run.identifier_log, detail
    retuned = re.findall(r'retuned peis_shaper setpoint axis 0: .*omega_n \S+ -> (\S+) rad/s',
                         run.identifier_log)
    assert retuned and run.identifier_diagnostics['refused'] == '0', detail
    assert _within(float(retuned[-1]), FIRST), detail
    # The node-wide omega_n was not touched, and the shaper says it is shadowed.
    assert run.retunes == [], run.retunes
    assert 'omega_n=12.566370614359172 is given but no axis uses it' in run.shaper_log, detail
    assert 'now shaping with' in run.shaper_log, detail


@pytest.mark.parametrize('args, message', [
    (['-p', 'measurment.type:=imu'],
     "unknown parameter 'measurment.type' (did you mean 'measurement.type'?)"),
    (['-p', 'measurement.type:=imu', '-p', 'measurement.axes:=[w]'], 'not an Imu axis'),
    (['-p', 'window.kind:=both'], 'window.kind'),
    (['-p', 'window.min_s:=5.0'], 'longer than'),
    (['-p', 'max_modes:=7'], 'max_modes'),
    (['-p', 'target.channel:=arm'], 'needs target.joint'),
    (['-p', 'target.joint:=elbow'], 'needs target.channel'),
    (['-p', 'apply:=schedule'], 'give apply: true and target.schedule'),
    (['-p', 'target.schedule:=rope', '-p', 'target.channel:=arm', '-p', 'target.joint:=0'],
     'a table schedule moves the channels'),
    (['-p', 'target.schedule:=9rope'], 'is not a schedule name'),
])
def test_refuses_unusable_parameters(ros_domain_id, args, message):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'peis_ros.node.identifier_main', '--ros-args',
                           *args], capture_output=True, text=True, timeout=60, env=env,
                          cwd=REPO)
    assert done.returncode == 1, done
    assert 'refusing to start' in done.stderr + done.stdout
    assert message in done.stderr + done.stdout, done.stderr


def test_adaptive_demo_prints_the_residual_falling_to_the_prediction(ros_domain_id, tmp_path):
    """``make demo ARGS="--adapt"``: the residual per move reaches the prediction in 3 moves."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    output = tmp_path / 'adapt.png'
    done = subprocess.run([sys.executable, '-m', 'peis_ros.demo.main', '--adapt', '--moves', '5',
                           '--output', str(output)], capture_output=True, text=True,
                          timeout=180, env=env, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = []
    for line in done.stdout.splitlines():
        parts = line.split()
        if len(parts) == 12 and parts[0].isdigit():
            rows.append((int(parts[0]), float(parts[1]), float(parts[2]), float(parts[6]),
                         float(parts[10])))
    assert [row[0] for row in rows] == [1, 2, 3, 4, 5], done.stdout
    assert rows[0][2] == pytest.approx(2.0) and rows[0][3] > 2.0, done.stdout  # mistuned
    for _, plant_hz, tuned_hz, ratio_percent, predicted_true in rows[2:]:
        assert abs(tuned_hz / plant_hz - 1) <= 0.01, done.stdout
        assert ratio_percent <= predicted_true + 100 * CONVERGED_MARGIN, done.stdout
    # The figure shows the run, not only a PNG header (its content in detail:
    # test_plotting.py::test_adaptive_demo_figure_shows_the_run): the tuning, residual and
    # signal curves (matplotlib's first two colours) and an estimate marker beside the
    # legend's.
    assert_curves_drawn(output, ['C0', 'C1'], 150)
    assert_curves_drawn(output, ['tab:red'], 2 * 60)


def test_measurement_readers():
    """Imu axes, JointState joints by name or index, array indices; bad ones explained."""
    from peis_ros.config.schema import ConfigError
    from peis_ros.node.identifier_node import _array_reader, _imu_reader, _joint_reader
    from peis_ros.node.identifier_node import MeasurementError
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray

    imu = Imu()
    imu.linear_acceleration.x, imu.linear_acceleration.z = 1.5, 9.81
    imu.angular_velocity.y = -0.25
    assert list(_imu_reader('', ['z', 'x'])(imu)) == [9.81, 1.5]
    assert list(_imu_reader('angular_velocity', ['y'])(imu)) == [-0.25]
    with pytest.raises(ConfigError, match='not an Imu axis'):
        _imu_reader('', ['w'])
    joints = JointState(name=['a', 'b'], position=[1.0, 2.0], velocity=[0.1, 0.2])
    assert list(_joint_reader('', ['b', '0'])(joints)) == [2.0, 1.0]
    assert list(_joint_reader('velocity', ['a'])(joints)) == [0.1]
    with pytest.raises(MeasurementError, match='not in the message'):
        _joint_reader('', ['c'])(joints)
    with pytest.raises(MeasurementError, match='no effort'):
        _joint_reader('effort', ['a'])(joints)
    array = Float64MultiArray(data=[3.0, 4.0])
    assert list(_array_reader(['1'])(array)) == [4.0]
    with pytest.raises(MeasurementError, match='index 5'):
        _array_reader(['5'])(array)
    with pytest.raises(ConfigError, match='not an index'):
        _array_reader(['x'])


def test_a_params_file_keyed_by_another_node_is_a_start_up_warning(ros_domain_id, tmp_path):
    """The identifier, like the shaper, says when a --params-file sets nothing on it."""
    from ros_helpers import NodeProcess, wait_for_output
    path = tmp_path / 'shaper_only.yaml'
    path.write_text('peis_shaper:\n  ros__parameters:\n    rate_hz: 500.0\n')
    command = [sys.executable, '-m', 'peis_ros.node.identifier_main']
    with NodeProcess(ros_domain_id, ['--params-file', str(path)], command=command) as process:
        wait_for_output(process, 'identifying ', timeout=60.0)
        output = process.output()
        assert process.stop() == 0, process.output()
    assert f'--params-file {path} sets nothing on this node (/peis_identifier): its node keys ' \
        "are 'peis_shaper'" in output, output


# A scheduling variable: std_msgs/Float64 on /rope at 20 Hz (the hoist's rope length).
VARIABLE_PUBLISHER = """
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64
rclpy.init(args=sys.argv)
node = rclpy.create_node('rope_length')
publisher = node.create_publisher(Float64, '/rope', 10)
node.create_timer(0.05, lambda: publisher.publish(Float64(data=float(sys.argv[1]))))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""
# The shaper's table schedule of the setpoint channel: 2 Hz at both ends (mistuned at 1 m).
TABLE_SCHEDULE = ['-p', 'schedules:=[rope]', '-p', 'rope.applies_to:=[setpoint]',
                  '-p', 'rope.table.x:=[0.5, 2.0]',
                  '-p', 'rope.table.omega_n:=[12.566370614359172, 12.566370614359172]',
                  '-p', 'rope.table.zeta:=[0.05, 0.05]']


def _run_with_variable(ros_domain_id, length, shaper_args, identifier_args, moves):
    from ros_helpers import NodeProcess
    command = [sys.executable, '-c', VARIABLE_PUBLISHER, str(length)]
    with NodeProcess(ros_domain_id, command=command) as variable:
        run = run_adaptive(moves, domain_id=ros_domain_id, seed=5, shaper_args=shaper_args,
                           identifier_args=identifier_args)
        assert variable.process.poll() is None, variable.output()
    return run


def test_apply_schedule_adds_the_mode_to_the_table_at_the_variable(ros_domain_id):
    """target.schedule: the mode goes into the shaper's table at L = 1 m, live (issue 23)."""
    run = _run_with_variable(
        ros_domain_id, 1.0, TABLE_SCHEDULE + ['-p', 'rope.law:=table'],
        ['-p', 'target.schedule:=rope'], [FIRST] * 4)
    log = run.identifier_log
    detail = (log[-4000:], run.shaper_log[-2000:], run.identifier_diagnostics)
    assert 'apply=true (target peis_shaper, schedule rope)' in log, detail
    assert 'schedule rope: the variable comes from /rope (float64)' in log, detail
    added = re.findall(r'retuned peis_shaper schedule rope: at 1 \(breakpoint 1 added\): .*'
                       r'omega_n 12\.566 -> (\S+) rad/s', log)
    assert len(added) == 1 and _within(float(added[0]), FIRST), detail
    # Later windows find the table's value right there: no second update (the guards).
    assert int(run.identifier_diagnostics['skipped_hysteresis']) + int(
        run.identifier_diagnostics['skipped_within_uncertainty']) >= 1, detail
    assert run.identifier_diagnostics['retunes'] == '1', detail
    assert run.identifier_diagnostics['refused'] == '0', detail
    assert run.identifier_diagnostics['schedule'] == 'rope', detail
    assert run.identifier_diagnostics['variable'] == '1.0', detail
    # The shaper shapes with the new breakpoint at once: the last move's residual is the
    # design's at the true mode; the node-wide omega_n was never set.
    assert run.moves[0].ratio > 0.02, run.moves
    assert run.moves[-1].ratio <= run.moves[-1].predicted_true + CONVERGED_MARGIN, run.moves
    assert run.retunes == [], run.retunes


def test_apply_schedule_refuses_a_schedule_that_is_not_a_table(ros_domain_id):
    run = _run_with_variable(
        # The pendulum's frequency at L = 1 m is the table's (g = 12.566^2): the shaper is as
        # short as in the table tests, so the moves' windows end within the run.
        ros_domain_id, 1.0, TABLE_SCHEDULE + ['-p', 'rope.law:=pendulum',
                                              '-p', 'rope.gravity:=157.91367041742973'],
        ['-p', 'target.schedule:=rope'], [FIRST] * 2)
    detail = (run.identifier_log[-3000:], run.identifier_diagnostics)
    assert 'schedule rope has law pendulum, not table' in run.identifier_log, detail
    assert int(run.identifier_diagnostics['target_errors']) >= 1, detail
    assert run.identifier_diagnostics['retunes'] == '0', detail
