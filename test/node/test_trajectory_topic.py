"""
A JointTrajectory published with ``ros2 topic pub --once``, shaped into the stand-in JTC.

The stand-in's 1 kHz commanded positions equal the continuous convolution of the raw
trajectory (as the JTC would have run it) to 1e-9; a flexible plant driven by them keeps the
shaper's residual vibration; bad input is refused, counted, and the running trajectory goes on.
"""

import math
import os
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from jtc_interpolation import JtcTrajectory, TrajectoryPoint
import numpy as np
from peis_ros.core.plant import ModalPlant, Mode
from peis_ros.core.shapers import make_shaper
from peis_ros.core.trajectory import quantized_train
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Graph, NodeProcess, ros2, ros2cli_missing, ros_env
from std_msgs.msg import Float64MultiArray
from trajectory_harness import expected_positions, EXTRA_OMEGA_N, JOIN_LEAD_NS, JOINTS
from trajectory_harness import node_process, NS
from trajectory_harness import OMEGA_N
from trajectory_harness import StandInRunner, START, trains, trajectory_yaml, ZETA
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(ros2cli_missing() is not None,
                                 reason=str(ros2cli_missing()))]

QUINTIC = [TrajectoryPoint(0.5 * NS, [0.6, -0.1], [0.8, 0.4], [0.0, 0.0]),
           TrajectoryPoint(1.2 * NS, [1.0, 0.3], [0.2, 0.5], [-1.0, 0.0]),
           TrajectoryPoint(2.0 * NS, [1.1, 0.6], [0.0, 0.0], [0.0, 0.0])]
CUBIC = [TrajectoryPoint(0, START, [0.0, 0.0]),
         TrajectoryPoint(NS, [0.5, 0.1], [0.6, 0.2]),
         TrajectoryPoint(2 * NS, [0.9, 0.2], [0.0, 0.0])]
LINEAR = [TrajectoryPoint(0.4 * NS, [0.4, -0.5]), TrajectoryPoint(1.5 * NS, [0.0, 0.1])]


def publish(domain_id, points, topic='/arm'):
    """Publish one JointTrajectory with the real CLI."""
    ros2(['topic', 'pub', '--once', '--keep-alive', '1', topic,
          'trajectory_msgs/msg/JointTrajectory', trajectory_yaml(points)], ros_env(domain_id))


def shaped_output_matches(jtc, index, points, start):
    """Compare the stand-in's commanded positions after trajectory ``index`` with the oracle."""
    receipt_ns = jtc.received[index][0]
    shaped = jtc.received[index][1]
    stamp_ns = shaped.header.stamp.sec * NS + shaped.header.stamp.nanosec
    take_ns = jtc.received[index][2]
    duration_ns = max(int(t.times[-1] * NS) + 1 for t in trains())
    end_ns = stamp_ns + points[-1].time_from_start_ns + duration_ns + NS // 2
    times, actual = jtc.commanded(take_ns, end_ns)
    # The shaped trajectory starts when the node received the raw one: its stamp.
    expected = expected_positions(points, stamp_ns, times, start)
    assert receipt_ns >= stamp_ns
    return np.max(np.abs(actual - expected)), shaped, times, actual


def test_topic_trajectories_are_shaped_exactly_in_the_jtc_interpolation(ros_domain_id,
                                                                        tmp_path):
    """Quintic with a bridge from the state, then (after it settled) cubic, then linear."""
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        jtc = runner.jtc
        start = list(START)
        for index, points in enumerate((QUINTIC, CUBIC, LINEAR)):
            if points is CUBIC:
                # The cubic one starts at time_from_start 0: at the state the last one left.
                points = [TrajectoryPoint(0, start, [0.0, 0.0])] + CUBIC[1:]
            publish(ros_domain_id, points)
            runner.wait_for(lambda: len(jtc.received) > index, 30.0, 'shaped trajectory')
            error, shaped, times, actual = shaped_output_matches(jtc, index, points, start)
            assert error < 1e-9, (index, error)
            degree = {0: 5, 1: 3, 2: 1}[index]
            assert bool(len(shaped.points[1].velocities)) == (degree > 1)
            assert bool(len(shaped.points[1].accelerations)) == (degree == 5)
            # Ends at rest at the last input point; wait until it did.
            assert np.allclose(shaped.points[-1].positions, points[-1].positions, atol=1e-12)
            end_ns = (shaped.header.stamp.sec * NS + shaped.header.stamp.nanosec
                      + shaped.points[-1].time_from_start.sec * NS
                      + shaped.points[-1].time_from_start.nanosec)
            runner.wait_for(lambda: jtc.get_clock().now().nanoseconds > end_ns + NS // 5,
                            30.0, 'the end of the shaped trajectory')
            start = list(points[-1].positions)


def test_a_flexible_plant_keeps_the_shapers_residual_vibration(ros_domain_id, tmp_path):
    """The stand-in's commanded positions drive a mode at each joint's design frequency."""
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        jtc = runner.jtc
        publish(ros_domain_id, QUINTIC)
        runner.wait_for(lambda: len(jtc.received) > 0, 30.0, 'shaped trajectory')
        error, shaped, times, _ = shaped_output_matches(jtc, 0, QUINTIC, START)
        assert error < 1e-9
        # The plant's input: the shaped message as the JTC interpolates it (equal to the
        # stand-in's command from when it took it, just checked), from the node's receipt on,
        # at 10 kHz: what is measured is the shaping, not the controller's latency or the
        # hold (at 1 kHz the hold of a shifted command differs from the shifted hold by
        # about omega_n dt = 1 % of the raw residual).
        stamp_ns = shaped.header.stamp.sec * NS + shaped.header.stamp.nanosec
        times = np.arange(stamp_ns, times[-1], NS // 10000, dtype=np.int64)
        commanded = JtcTrajectory([TrajectoryPoint(
            p.time_from_start.sec * NS + p.time_from_start.nanosec, p.positions, p.velocities,
            p.accelerations) for p in shaped.points], stamp_ns=stamp_ns)
        actual = commanded.sample_array(times)[0]
        raw = JtcTrajectory(QUINTIC, before=(stamp_ns, TrajectoryPoint(0, START)))
        raw.sample(stamp_ns)
        unshaped = raw.sample_array(times)[0]
        for j, (omega_n, train) in enumerate(zip(OMEGA_N, trains())):
            mode = Mode(omega_n, ZETA)
            residual = {}
            for name, command in (('raw', unshaped[:, j]), ('shaped', actual[:, j])):
                plant = ModalPlant([mode], 1e-4, START[j])
                for u in command:
                    plant.step(u)
                residual[name] = float(plant.vibration()[0])
            # What the train leaves of a mode's vibration: |sum A_i exp(-p t_i)|, p its pole.
            pole = complex(-ZETA * omega_n, omega_n * np.sqrt(1 - ZETA ** 2))
            factor = abs(np.sum(train.amplitudes * np.exp(-pole * train.times)))
            ratio = residual['shaped'] / residual['raw']
            assert residual['raw'] > 1e-3, residual
            print(f'{JOINTS[j]}: residual raw {residual["raw"]:.6g}, shaped '
                  f'{residual["shaped"]:.6g}, ratio {ratio:.6g}, train factor {factor:.6g}')
            assert abs(ratio - factor) < 1e-6, (JOINTS[j], ratio, factor)


def test_bad_input_is_refused_counted_and_leaves_the_running_trajectory(ros_domain_id,
                                                                        tmp_path):
    """No state known and a first point later than 0; then a bad one while one runs."""
    with StandInRunner(ros_domain_id) as runner, node_process(
            ros_domain_id, tmp_path, extra=['-p', 'arm.state_topic:=/no_state']) as node:
        runner.wait_for(lambda: runner.jtc.count_publishers(
            '/arm_controller/joint_trajectory') > 0, what='peis_shaper on the graph')
        jtc = runner.jtc
        publish(ros_domain_id, LINEAR)
        runner.wait_for(lambda: 'current state of the joints is not known' in node.output(),
                        30.0, 'the refusal')
        assert 'time_from_start 0.4 s > 0' in node.output()
        points = [TrajectoryPoint(0, START, [0.0, 0.0])] + CUBIC[1:]
        publish(ros_domain_id, points)
        runner.wait_for(lambda: len(jtc.received) == 1, 30.0, 'shaped trajectory')
        bad = trajectory_yaml(CUBIC).replace('sec: 2, nanosec: 0', 'sec: 1, nanosec: 0')
        ros2(['topic', 'pub', '--once', '--keep-alive', '1', '/arm',
              'trajectory_msgs/msg/JointTrajectory', bad], ros_env(ros_domain_id))
        runner.wait_for(lambda: 'times not strictly increasing' in node.output(), 30.0,
                        'the refusal')
        assert 'refused so far; nothing running changed' in node.output()
        assert len(jtc.received) == 1
        graph = Graph(ros_domain_id)
        try:
            statuses = graph.subscribe(DiagnosticArray, '/diagnostics')

            def counters():
                for msg in statuses:
                    for status in msg.status:
                        if status.name == 'peis_shaper: channel arm':
                            return {v.key: v.value for v in status.values}
                return None
            graph.spin_until(lambda: counters() is not None, 30.0, '/diagnostics')
            values = counters()
        finally:
            graph.close()
        assert values['trajectories_refused'] == '2', values
        assert values['trajectories_shaped'] == '1', values
        assert 'times not strictly increasing' in values['last_refusal'], values
        error = shaped_output_matches(jtc, 0, points, START)[0]
        assert error < 1e-9


def test_a_trajectory_after_a_retune_joins_without_a_jump(ros_domain_id, tmp_path):
    """The running one keeps its shapers, the change gets the new ones: exact, bumpless."""
    new_omega_n = [2 * math.pi * 2.0, 2 * math.pi * 3.2]
    extra = make_shaper('zvd', zeta=0.0, omega_n=EXTRA_OMEGA_N)
    new_trains = [make_shaper('pei', zeta=ZETA, omega_n=w, humps=3).convolve(extra)
                  for w in new_omega_n]
    second = [TrajectoryPoint(0.3 * NS, [0.2, 0.0], [0.0, -0.3], [0.0, 0.0]),
              TrajectoryPoint(1.0 * NS, [0.0, -0.2], [0.0, 0.0], [0.0, 0.0])]
    with StandInRunner(ros_domain_id) as runner, node_process(ros_domain_id, tmp_path) as node:
        runner.wait_for_node(node)
        jtc = runner.jtc
        # In-process, to be quick: the second must arrive while the first still moves.
        graph = Graph(ros_domain_id)
        try:
            publisher = graph.publisher(JointTrajectory, '/arm')
            graph.parameters()
            publisher.publish(message_of(QUINTIC))
            runner.wait_for(lambda: len(jtc.received) == 1, 30.0, 'shaped trajectory')
            results = graph.set_parameters([Parameter('arm.omega_n', value=new_omega_n)])
            assert results[0].successful, results[0].reason
            publisher.publish(message_of(second))
            runner.wait_for(lambda: len(jtc.received) == 2, 30.0, 'the joined trajectory')
        finally:
            graph.close()
    first_stamp = stamp_of(jtc.received[0][1])
    # The joined message starts when the second arrived; its raw command takes over
    # join_lead_s later (the switch), after the stand-in took it.
    arrival = stamp_of(jtc.received[1][1])
    switch = arrival + JOIN_LEAD_NS
    assert jtc.received[1][2] < switch, 'taken after the switch: raise JOIN_LEAD_S'
    shaped_end = stamp_of(jtc.received[0][1]) + QUINTIC[-1].time_from_start_ns
    assert arrival < shaped_end + int(max(t.duration for t in trains()) * NS), 'not joined'
    old = JtcTrajectory(QUINTIC, before=(first_stamp, TrajectoryPoint(0, START)))
    old.sample(first_stamp)
    state = old.sample(switch)
    new = JtcTrajectory(second, before=(switch, TrajectoryPoint(0, *state)))
    new.sample(switch)

    def joined(t_ns):
        return old.sample(t_ns) if t_ns < switch else new.sample(t_ns)
    message = jtc.received[1][1]
    end_ns = switch + message.points[-1].time_from_start.sec * NS \
        + message.points[-1].time_from_start.nanosec + NS // 4
    times, actual = jtc.commanded(jtc.received[1][2], end_ns)
    expected = (convolution(old.sample, trains(), times) + convolution(joined, new_trains, times)
                - convolution(old.sample, new_trains, times))
    assert np.max(np.abs(actual - expected)) < 1e-9
    # Bumpless: the joined message starts at the running one's state when it arrived.
    running = JtcTrajectory([TrajectoryPoint(
        p.time_from_start.sec * NS + p.time_from_start.nanosec, p.positions, p.velocities,
        p.accelerations) for p in jtc.received[0][1].points], stamp_ns=first_stamp)
    running.sample(first_stamp)
    for k, field in enumerate(('positions', 'velocities', 'accelerations')):
        gap = np.abs(np.array(getattr(message.points[0], field)) - running.sample(arrival)[k])
        assert np.max(gap) < 1e-9, (field, gap)


def stamp_of(msg):
    """Return a message's header.stamp in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def convolution(sample, train_list, times, start=START):
    """Return ``sum_i A_i q(t - t_i)`` per joint, q sampled by ``sample`` (None: start)."""
    out = np.zeros((len(times), len(train_list)))
    for j, train in enumerate(train_list):
        times_ns, amplitudes = quantized_train(train)
        for time_ns, amplitude in zip(times_ns, amplitudes):
            for n, t in enumerate(times):
                q = sample(int(t - time_ns))
                out[n, j] += amplitude * (start[j] if q is None else q[0][j])
    return out


def message_of(points):
    """Return a JointTrajectory of ``points`` (stamp 0)."""
    msg = JointTrajectory(joint_names=list(JOINTS))
    for p in points:
        t = p.time_from_start_ns
        msg.points.append(JointTrajectoryPoint(
            positions=p.positions, velocities=p.velocities, accelerations=p.accelerations,
            time_from_start=Duration(sec=t // NS, nanosec=t % NS)))
    return msg


def test_the_controller_state_as_the_start_and_the_applied_trains(ros_domain_id, tmp_path):
    """state_type controller_state: the JTC's reference starts a bridged trajectory."""
    extra = ['-p', 'arm.state_type:=controller_state',
             '-p', 'arm.state_topic:=/arm_controller/controller_state']
    with StandInRunner(ros_domain_id) as runner, \
            node_process(ros_domain_id, tmp_path, extra=extra) as node:
        jtc = runner.jtc
        runner.wait_for(lambda: node.running()
                        and jtc.count_subscribers('/arm_controller/controller_state') > 0
                        and jtc.count_publishers('/arm_controller/joint_trajectory') > 0,
                        what='peis_shaper on the graph')
        graph = Graph(ros_domain_id)
        try:
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
            tables = graph.subscribe(Float64MultiArray, '/peis_shaper/impulse_train', latched)
            graph.spin_until(lambda: tables, 30.0, '~/impulse_train')
        finally:
            graph.close()
        labels = [dim.label for dim in tables[-1].layout.dim]
        for joint, train in zip(JOINTS, trains()):
            served = [label for label in labels if f'serves arm[{JOINTS.index(joint)}] '
                      f'({joint})' in label]
            assert served and train.name in served[0], labels
        time.sleep(0.5)  # the node has the controller's state (published every 20 ms)
        publish(ros_domain_id, LINEAR)
        runner.wait_for(lambda: len(jtc.received) == 1, 30.0, 'shaped trajectory')
        error = shaped_output_matches(jtc, 0, LINEAR, START)[0]
        assert error < 1e-9


def test_without_control_msgs_the_proxy_says_why_and_the_topics_work(ros_domain_id, tmp_path):
    """A control_msgs that cannot be imported: one line, the topic channel still shapes."""
    shadow = tmp_path / 'shadow' / 'control_msgs'
    shadow.mkdir(parents=True)
    (shadow / '__init__.py').write_text("raise ImportError('control_msgs hidden by the test')\n")
    process = node_process(ros_domain_id, tmp_path)
    process.env = dict(process.env, PYTHONPATH=os.pathsep.join(
        [str(shadow.parent)] + [p for p in [os.environ.get('PYTHONPATH')] if p]))
    with StandInRunner(ros_domain_id) as runner, process as node:
        runner.wait_for_node(node)
        lines = [line for line in node.output().splitlines() if 'proxy is not served' in line]
        assert len(lines) == 1 and 'control_msgs hidden by the test' in lines[0], node.output()
        publish(ros_domain_id, QUINTIC)
        runner.wait_for(lambda: len(runner.jtc.received) == 1, 30.0, 'shaped trajectory')
        assert shaped_output_matches(runner.jtc, 0, QUINTIC, START)[0] < 1e-9


@pytest.mark.parametrize('args, reason', [
    (['-p', 'channels:=[arm]', '-p', 'arm.type:=joint_trajectory'],
     'a joint_trajectory channel needs arm.joints'),
    (['-p', 'channels:=[setpoint]', '-p', 'setpoint.state_topic:=/joint_states'],
     'setpoint.state_topic: only for channels of type joint_trajectory'),
    (['-p', 'channels:=[arm]', '-p', 'arm.type:=joint_trajectory', '-p', 'arm.joints:=[a]',
      '-p', 'arm.interface:=velocity'], 'arm.interface: a joint_trajectory channel has no'),
    (['-p', 'channels:=[arm]', '-p', 'arm.type:=joint_trajectory', '-p', 'arm.joints:=[a]',
      '-p', 'arm.over_duration:=maybe'], "arm.over_duration='maybe' is not one of"),
])
def test_bad_trajectory_parameters_refuse_start_up(ros_domain_id, args, reason):
    """Each with its reason on one line, exit 1."""
    with NodeProcess(ros_domain_id, args) as process:
        code = process.wait(60.0)
        output = process.output()
    assert code == 1, output
    assert reason in output, output
    assert 'Traceback' not in output, output
