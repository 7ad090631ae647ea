"""
The FollowJointTrajectory proxy between a client and the stand-in JTC.

The real ``ros2 action send_goal ... --feedback`` through the proxy: accepted, feedback
relayed, SUCCEEDED with the controller's error_string, the stand-in's command the continuous
convolution to 1e-9. With an rclpy client: a second goal preempts the first (ABORTED with the
controller's INVALID_GOAL and string) and is joined to it bumplessly, exactly; a cancel is
relayed (CANCELED); a goal the controller rejects, or the node refuses, is rejected; a path
tolerance the controller's tracking violates aborts with PATH_TOLERANCE_VIOLATED.
"""

import threading
import time

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from jtc_interpolation import interpolate_between_points, JtcTrajectory, TrajectoryPoint
import numpy as np
from peis_ros.core.trajectory import quantized_train
import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from ros_helpers import ros2, ros2cli_missing, ros_env
from trajectory_harness import expected_positions, JOIN_LEAD_NS, JOINTS, node_process, NS
from trajectory_harness import StandInRunner
from trajectory_harness import START, trains, trajectory_yaml
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(ros2cli_missing() is not None,
                                 reason=str(ros2cli_missing()))]

ACTION = '/peis_shaper/follow_joint_trajectory'
MOVE = [TrajectoryPoint(0.3 * NS, [0.5, 0.0], [0.6, 0.5], [0.0, 0.0]),
        TrajectoryPoint(1.0 * NS, [0.9, 0.4], [0.0, 0.0], [0.0, 0.0])]
OTHER = [TrajectoryPoint(0.4 * NS, [0.1, 0.2], [-0.5, 0.0], [0.0, 0.0]),
         TrajectoryPoint(1.2 * NS, [-0.2, 0.1], [0.0, 0.0], [0.0, 0.0])]


def goal_yaml(points, path_tolerance=None):
    """Return a FollowJointTrajectory goal as ``ros2 action send_goal`` takes it."""
    tolerance = ''
    if path_tolerance is not None:
        rows = ', '.join(f'{{name: {name}, position: {path_tolerance}}}' for name in JOINTS)
        tolerance = f', path_tolerance: [{rows}]'
    return f'{{trajectory: {trajectory_yaml(points)}{tolerance}}}'


def send_goal(domain_id, points, **kwargs):
    """Run ``ros2 action send_goal ACTION ... --feedback``; return its output."""
    done = ros2(['action', 'send_goal', '--feedback', ACTION,
                 'control_msgs/action/FollowJointTrajectory', goal_yaml(points, **kwargs)],
                ros_env(domain_id), timeout=120.0, check=False)
    return done.stdout + done.stderr


def stamp_ns(msg):
    """Return a message's header.stamp in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def check_exact(jtc, index, raw_sample, start):
    """Return the largest gap between the stand-in's command and the convolution of raw."""
    shaped = jtc.received[index][1]
    end_ns = stamp_ns(shaped) + shaped.points[-1].time_from_start.sec * NS \
        + shaped.points[-1].time_from_start.nanosec + NS // 4
    times, actual = jtc.commanded(jtc.received[index][2], end_ns)
    expected = np.zeros_like(actual)
    for j, train in enumerate(trains()):
        times_ns, amplitudes = quantized_train(train)
        for time_ns, amplitude in zip(times_ns, amplitudes):
            for n, t in enumerate(times):
                q = raw_sample(int(t - time_ns))
                expected[n, j] += amplitude * (start[j] if q is None else q[0][j])
    return np.max(np.abs(actual - expected))


def test_send_goal_with_feedback_through_the_proxy(ros_domain_id, tmp_path):
    """The real CLI: accepted, feedback, SUCCEEDED, the shaped command exact."""
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        output = send_goal(ros_domain_id, MOVE)
        assert 'Goal accepted' in output, output + node.output()
        assert 'Feedback:' in output and 'desired:' in output, output
        assert 'Goal finished with status: SUCCEEDED' in output, output
        assert 'Goal successfully reached!' in output, output
        jtc = runner.jtc
        assert len(jtc.received) == 1
        shaped = jtc.received[0][1]
        points = [TrajectoryPoint(p.time_from_start_ns, p.positions, p.velocities,
                                  p.accelerations) for p in MOVE]
        times, actual = jtc.commanded(jtc.received[0][2], jtc.trajectories[0][1].end_ns())
        expected = expected_positions(points, stamp_ns(shaped), times)
        assert np.max(np.abs(actual - expected)) < 1e-9
        # The goal lasted what the shaped trajectory lasts: the last point after the raw's.
        duration = max(t.duration for t in trains())
        last = shaped.points[-1].time_from_start
        assert abs(last.sec + last.nanosec / NS - (1.0 + duration)) < 1e-6


def test_the_node_and_the_controller_reject_with_the_reason_logged(ros_domain_id, tmp_path):
    """An unknown joint: rejected by the node; an inactive controller: rejected by it."""
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        bad = goal_yaml(MOVE).replace('joint_names: [j1, j2]', 'joint_names: [j1, hand]')
        done = ros2(['action', 'send_goal', ACTION, 'control_msgs/action/FollowJointTrajectory',
                     bad], ros_env(ros_domain_id), timeout=120.0, check=False)
        assert 'Goal was rejected.' in done.stdout, done.stdout + done.stderr
        runner.wait_for(lambda: 'unknown joints: hand' in node.output(), 10.0, 'the reason')
        assert runner.jtc.received == []
        runner.jtc.active = False
        output = send_goal(ros_domain_id, MOVE)
        assert 'Goal was rejected.' in output, output
        runner.wait_for(lambda: 'rejected the shaped goal' in node.output(), 10.0, 'reason')
        assert 'Controller is not running' in runner.jtc.rejected[-1]
        # Nothing was committed: the next goal starts afresh from the state, not joined.
        runner.jtc.active = True
        output = send_goal(ros_domain_id, MOVE)
        assert 'Goal finished with status: SUCCEEDED' in output, output


def test_a_goal_over_the_duration_allowance_is_refused_or_accepted(ros_domain_id, tmp_path):
    """With MoveIt's defaults (1.2 x + 0.5 s) a 1 s move shaped to 2.5 s: refused, or warned."""
    with StandInRunner(ros_domain_id) as runner, \
            node_process(ros_domain_id, tmp_path, margin_s=0.5) as node:
        runner.wait_for_node(node)
        output = send_goal(ros_domain_id, MOVE)
        assert 'Goal was rejected.' in output, output
        runner.wait_for(lambda: 'more than MoveIt' in node.output(), 10.0, 'the reason')
        assert runner.jtc.received == []
    with StandInRunner(ros_domain_id) as runner, \
            node_process(ros_domain_id, tmp_path, margin_s=0.5,
                         extra=['-p', 'arm.over_duration:=accept']) as node:
        runner.wait_for_node(node)
        output = send_goal(ros_domain_id, MOVE)
        assert 'Goal finished with status: SUCCEEDED' in output, output
        assert 'goal accepted although the shaped trajectory lasts' in node.output()


def test_a_path_tolerance_violation_is_relayed_as_the_controllers_abort(ros_domain_id,
                                                                        tmp_path):
    """A lagging controller violates a tight path tolerance: ABORTED, its code and string."""
    with StandInRunner(ros_domain_id, lag_s=0.1) as runner, \
            node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        output = send_goal(ros_domain_id, MOVE, path_tolerance=1e-4)
        assert 'Goal finished with status: ABORTED' in output, output
        assert 'error_code: -4' in output, output  # PATH_TOLERANCE_VIOLATED
        assert 'Aborted due to path tolerance violation' in output, output


class Client:
    """An rclpy action client of the proxy, spun in a thread."""

    def __init__(self, domain_id):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('trajectory_client', context=self.context)
        self.client = ActionClient(self.node, FollowJointTrajectory, ACTION)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.feedback = []
        self.node_output = lambda: ''

    def close(self):
        """Stop the thread, destroy the node."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
        self.thread.join(10.0)

    def wait(self, future, timeout=60.0):
        """Return the future's result."""
        deadline = time.monotonic() + timeout
        while not future.done():
            assert time.monotonic() < deadline, 'no answer'
            time.sleep(0.02)
        return future.result()

    def send(self, points):
        """Send a goal of ``points`` (stamp 0); return its goal handle (accepted)."""
        assert self.client.wait_for_server(timeout_sec=60.0)
        msg = JointTrajectory(joint_names=list(JOINTS))
        for p in points:
            t = p.time_from_start_ns
            msg.points.append(JointTrajectoryPoint(
                positions=p.positions, velocities=p.velocities, accelerations=p.accelerations,
                time_from_start=Duration(sec=t // NS, nanosec=t % NS)))
        handle = self.wait(self.client.send_goal_async(
            FollowJointTrajectory.Goal(trajectory=msg),
            feedback_callback=lambda feedback: self.feedback.append(feedback)))
        assert handle.accepted, self.node_output()
        return handle


@pytest.fixture
def proxy(ros_domain_id, tmp_path):
    """Yield (stand-in runner, node process, client)."""
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        client = Client(ros_domain_id)
        client.node_output = node.output
        try:
            yield runner, node, client
        finally:
            client.close()


def test_a_second_goal_preempts_and_joins_the_first_exactly(proxy):
    """The first goal ends ABORTED as the controller preempted it; the join is exact."""
    runner, node, client = proxy
    jtc = runner.jtc
    first = client.send(MOVE)
    runner.wait_for(lambda: len(client.feedback) > 3, 30.0, 'feedback')
    second = client.send(OTHER)
    result = client.wait(first.get_result_async())
    assert result.status == GoalStatus.STATUS_ABORTED
    assert result.result.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert result.result.error_string == 'Current goal preempted by new incoming action.'
    result = client.wait(second.get_result_async())
    assert result.status == GoalStatus.STATUS_SUCCEEDED, node.output()
    # The joined command: MOVE until join_lead_s after the second arrived (the joined
    # message's start), then OTHER bridged from MOVE there.
    first_stamp, arrival = stamp_ns(jtc.received[0][1]), stamp_ns(jtc.received[1][1])
    switch = arrival + JOIN_LEAD_NS
    assert jtc.received[1][2] < switch, 'taken after the switch: raise JOIN_LEAD_S'
    old = JtcTrajectory(MOVE, before=(first_stamp, TrajectoryPoint(0, START)))
    old.sample(first_stamp)
    state = old.sample(switch)
    new = JtcTrajectory(OTHER, before=(switch, TrajectoryPoint(0, *state)))
    new.sample(switch)

    def joined(t_ns):
        return old.sample(t_ns) if t_ns < switch else new.sample(t_ns)
    assert check_exact(jtc, 1, joined, START) < 1e-9
    # Bumpless: the joined message starts, on arrival, at the running shaped one's state
    # (positions, velocities, accelerations, as the JTC interpolates the first message).
    message = jtc.received[0][1]
    running = JtcTrajectory([TrajectoryPoint(
        p.time_from_start.sec * NS + p.time_from_start.nanosec, p.positions, p.velocities,
        p.accelerations) for p in message.points], stamp_ns=first_stamp)
    running.sample(first_stamp)
    first_point = jtc.received[1][1].points[0]
    for k, field in enumerate(('positions', 'velocities', 'accelerations')):
        gap = np.abs(np.array(getattr(first_point, field)) - running.sample(arrival)[k])
        assert np.max(gap) < 1e-9, (field, gap)


def test_a_cancel_is_relayed_and_the_next_goal_starts_from_the_state(proxy):
    """CANCELED as the controller canceled; the controller holds; a new goal starts afresh."""
    runner, node, client = proxy
    jtc = runner.jtc
    handle = client.send(MOVE)
    runner.wait_for(lambda: len(client.feedback) > 3, 30.0, 'feedback')
    response = client.wait(handle.cancel_goal_async())
    assert len(response.goals_canceling) == 1
    result = client.wait(handle.get_result_async())
    assert result.status == GoalStatus.STATUS_CANCELED, node.output()
    assert jtc.trajectories[-1][1] is None  # the controller holds
    time.sleep(0.3)  # the hold reaches /joint_states
    held = jtc.desired(jtc.get_clock().now().nanoseconds)[0]
    second = client.send(OTHER)
    assert client.wait(second.get_result_async()).status == GoalStatus.STATUS_SUCCEEDED
    shaped = jtc.received[-1][1]
    assert np.max(np.abs(np.array(shaped.points[0].positions) - held)) < 1e-12, (
        list(shaped.points[0].positions), held)
    raw = JtcTrajectory(OTHER, before=(stamp_ns(shaped), TrajectoryPoint(0, held)))
    raw.sample(stamp_ns(shaped))
    assert check_exact(jtc, len(jtc.received) - 1, raw.sample, held) < 1e-9


def test_a_replan_from_the_robots_state_continues_without_a_jump(proxy):
    """
    A replan as MoveIt sends it mid-motion: its first point is where the robot is.

    The goal's first point (time_from_start 0) is the robot's state, the running shaped
    command, not the raw one. Accepted and joined bumplessly: the
    stand-in's command is, to 1e-9, the convolution of MOVE until the switch, then the new goal
    plus the offset (MOVE's state there minus the goal's start) fading over the shaper's
    duration in one quintic segment (built here from the JTC's interpolation, not peis_ros).
    """
    runner, node, client = proxy
    jtc = runner.jtc
    first = client.send(MOVE)
    runner.wait_for(lambda: len(client.feedback) > 3, 30.0, 'feedback')
    robot = jtc.desired(jtc.get_clock().now().nanoseconds)
    replan = [TrajectoryPoint(0, *robot),
              TrajectoryPoint(0.8 * NS, [0.4, 0.6], [0.0, 0.0], [0.0, 0.0])]
    second = client.send(replan)
    assert client.wait(first.get_result_async()).status == GoalStatus.STATUS_ABORTED
    result = client.wait(second.get_result_async())
    assert result.status == GoalStatus.STATUS_SUCCEEDED, node.output()
    first_stamp, arrival = stamp_ns(jtc.received[0][1]), stamp_ns(jtc.received[1][1])
    switch = arrival + JOIN_LEAD_NS
    assert jtc.received[1][2] < switch, 'taken after the switch: raise JOIN_LEAD_S'
    old = JtcTrajectory(MOVE, before=(first_stamp, TrajectoryPoint(0, START)))
    old.sample(first_stamp)
    new = JtcTrajectory(replan, stamp_ns=switch)
    state, start = old.sample(switch), new.sample(switch)
    # The robot was behind the raw command (that is what a plain join would refuse).
    assert np.max(np.abs(np.subtract(state[0], start[0]))) > 1e-3
    duration_ns = max(int(quantized_train(t)[0][-1]) for t in trains())
    gap = TrajectoryPoint(0, *[np.subtract(state[k], start[k]) for k in range(3)])
    rest = TrajectoryPoint(0, [0.0] * len(JOINTS), [0.0] * len(JOINTS), [0.0] * len(JOINTS))

    def joined(t_ns):
        if t_ns < switch:
            return old.sample(t_ns)
        value = new.sample(t_ns)
        if t_ns < switch + duration_ns:
            fade = interpolate_between_points(switch, gap, switch + duration_ns, rest, t_ns)
            value = [np.add(value[k], fade[k]) for k in range(3)]
        return value
    assert check_exact(jtc, 1, joined, START) < 1e-9
    # No jump where the stand-in took it: the new message there is the old one.
    take = jtc.received[1][2]
    running = JtcTrajectory([TrajectoryPoint(
        p.time_from_start.sec * NS + p.time_from_start.nanosec, p.positions, p.velocities,
        p.accelerations) for p in jtc.received[0][1].points], stamp_ns=first_stamp)
    running.sample(first_stamp)
    assert np.max(np.abs(np.subtract(jtc.desired(take)[0], running.sample(take)[0]))) < 1e-9
    assert np.allclose(jtc.desired(jtc.get_clock().now().nanoseconds)[0], [0.4, 0.6],
                       atol=1e-9)
