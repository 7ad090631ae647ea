#!/usr/bin/env python3
"""
Cost of shaping a FollowJointTrajectory goal: 7 joints, 100 quintic points, PEI-IS3 + ZVD.

Each joint has its own PEI-IS3 (zeta 0.05, modes 1.2 .. 3.0 Hz) convolved with one extra ZVD
mode (8 Hz, undamped), as a ``<channel>.omega_n`` list and ``modes: [tower]`` give them. The
goal is a 100-point quintic trajectory over 5 s, first point at time_from_start 0 (MoveIt's
kind). Timed, in turn on the same goal, in one process (no transport):

- deserialize: ``rclpy.serialization.deserialize_message`` of the serialized goal (what the
  proxy's action server does before its goal callback runs): the reference.
- shape: the proxy's work up to the forwarded goal: ``TrajectoryShaping.prepare`` (the goal's
  arrays checked, the raw command, the convolution on the union of breakpoints, the shaped
  JointTrajectory message) and the forwarded Goal built.
- serialize: the forwarded goal serialized (what rclpy does to send it).

The shaping is split into its convolution (peis_ros.core.trajectory: raw command and
shape_trajectory) and the message built from it (``message alone``: trajectory_message), and
``rclpy floor`` is what the message costs at least: one empty JointTrajectoryPoint and one Duration
a point (the generated classes' constructors), nothing filled in. A second case gives every joint
the same train (the first joint's): the union of breakpoints is then 45 shifts of the 100 points,
not 7 x 45 (the point count, not the arithmetic, is what costs).

Times are CPU time of the bench's thread (``time.thread_time``): on a machine shared with other
work, wall time says more about the others than about the shaping. Prints the medians and the
output point count; docs/benchmarks.md quotes them (ratios are
what carries across machines).

``--ticks`` measures instead what shaping such a goal costs a 1 kHz stream channel of the same
node: the node (``python -m peis_ros.node.shaper_node``, from ``--tree``: this tree or an
export of an older commit, for before/after) runs a timer channel at 1 kHz beside a
joint_trajectory channel with those shapers; its ``missed_ticks`` (/diagnostics) are read over
a quiet window and over the window from publishing the goal to 1.5 s after its shaped
trajectory came back, ``--trials`` times.

Usage: python bench/bench_trajectory.py [--repeat R] [--ticks [--tree DIR] [--trials N]]
"""

import argparse
import math
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from peis_ros.core.shapers import make_shaper
from peis_ros.core.trajectory import raw_command, shape_trajectory
from peis_ros.node.trajectory_channel import trajectory_data, trajectory_message
from peis_ros.node.trajectory_channel import TrajectoryShaping
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

JOINTS = [f'joint_{k + 1}' for k in range(7)]
POINTS = 100
DURATION_S = 5.0
NS = 1_000_000_000


def goal(generic=False):
    """
    Return the 7-joint, 100-point quintic goal: a smooth move, at rest at both ends.

    Sampled from one minimum-jerk quintic its 98 inner points are no breakpoints (the shaping
    leaves them out); ``generic`` bends its accelerations at every inner point (a small cosine
    pattern), as a time-parameterized plan has them: 100 genuine breakpoints.
    """
    t = np.linspace(0.0, DURATION_S, POINTS)
    s = t / DURATION_S
    # A minimum-jerk profile per joint (quintic in s): rest at both ends.
    blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    blend_v = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / DURATION_S
    blend_a = (60 * s - 180 * s ** 2 + 120 * s ** 3) / DURATION_S ** 2
    if generic:
        blend_a = blend_a + 0.01 * np.cos(np.arange(POINTS)) * (s > 0) * (s < 1)
    travel = np.linspace(0.5, 1.5, len(JOINTS))
    trajectory = JointTrajectory(joint_names=JOINTS)
    for k in range(POINTS):
        ns = int(round(t[k] * NS))
        trajectory.points.append(JointTrajectoryPoint(
            positions=list(travel * blend[k]), velocities=list(travel * blend_v[k]),
            accelerations=list(travel * blend_a[k]),
            time_from_start=Duration(sec=ns // NS, nanosec=ns % NS)))
    return FollowJointTrajectory.Goal(trajectory=trajectory)


def trains():
    """Return each joint's train: PEI-IS3 at its mode convolved with the extra ZVD."""
    extra = make_shaper('zvd', zeta=0.0, omega_n=2 * math.pi * 8.0)
    return [make_shaper('pei', zeta=0.05, omega_n=2 * math.pi * f, humps=3).convolve(extra)
            for f in np.linspace(1.2, 3.0, len(JOINTS))]


def run(train_list, repeat, generic):
    """Return the medians (s, CPU time of this thread) of each step and the point count."""
    clock = time.thread_time
    serialized = serialize_message(goal(generic))
    timings = {'deserialize': [], 'convolution': [], 'message': [], 'shape': [],
               'serialize': [], 'floor': []}
    now_ns = 1_800_000_000 * NS
    points = None
    for _ in range(repeat):
        started = clock()
        request = deserialize_message(serialized, FollowJointTrajectory.Goal)
        timings['deserialize'].append(clock() - started)
        started = clock()
        raw = raw_command(trajectory_data(request.trajectory, 100_000), JOINTS, now_ns)
        shaped = shape_trajectory(raw, train_list, from_ns=0, max_points=100_000)
        timings['convolution'].append(clock() - started)
        started = clock()
        trajectory_message(shaped)
        timings['message'].append(clock() - started)
        # rclpy's floor: one empty point and one Duration a point, nothing filled in.
        started = clock()
        [JointTrajectoryPoint(time_from_start=Duration()) for _ in range(shaped.offsets_ns.size)]
        timings['floor'].append(clock() - started)
        shaping = TrajectoryShaping(JOINTS, max_points=100_000)
        started = clock()
        prepared = shaping.prepare(request.trajectory, now_ns, train_list)
        forwarded = FollowJointTrajectory.Goal(
            trajectory=prepared.message, path_tolerance=request.path_tolerance,
            goal_tolerance=request.goal_tolerance,
            goal_time_tolerance=request.goal_time_tolerance)
        timings['shape'].append(clock() - started)
        started = clock()
        serialize_message(forwarded)
        timings['serialize'].append(clock() - started)
        points = len(prepared.message.points)
    return {name: statistics.median(values) for name, values in timings.items()}, points


NODE_PARAMETERS = """peis_shaper:
  ros__parameters:
    channels: [stream, arm]
    rate_hz: 1000.0
    shaper: pei
    humps: 3
    zeta: 0.05
    omega_n: {omega_n0!r}
    modes: [tower]
    tower.shaper: zvd
    tower.zeta: 0.0
    tower.omega_n: {extra!r}
    arm.type: joint_trajectory
    arm.joints: [{joints}]
    arm.omega_n: [{omega_n}]
    arm.max_points: 100000
"""


def ticks_trial(tree, domain_id, quiet_s=4.0):
    """Run the node once; return (quiet missed/s, missed while shaping, shaping s)."""
    omega_n = [2 * math.pi * float(f) for f in np.linspace(1.2, 3.0, len(JOINTS))]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONPATH=tree,
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_PYTHON_CHECK_FIELDS='1')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('bench_trajectory_ticks', context=context)
    missed, shaped = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: missed.extend(
        (time.monotonic(), int(v.value)) for status in msg.status for v in status.values
        if v.key == 'missed_ticks'), 10)
    node.create_subscription(JointTrajectory, '/arm_shaped',
                             lambda msg: shaped.append(time.monotonic()), 10)
    publisher = node.create_publisher(JointTrajectory, '/arm', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin_until(predicate, timeout_s):
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise RuntimeError('timed out: ' + log.read_text()[-2000:])
            executor.spin_once(timeout_sec=0.05)

    with tempfile.TemporaryDirectory() as directory:
        params = os.path.join(directory, 'ticks.yaml')
        with open(params, 'w') as file:
            file.write(NODE_PARAMETERS.format(
                omega_n0=omega_n[0], extra=2 * math.pi * 8.0, joints=', '.join(JOINTS),
                omega_n=', '.join(repr(w) for w in omega_n)))
        log = pathlib.Path(directory) / 'node.log'
        with open(log, 'w') as out:
            process = subprocess.Popen(
                [sys.executable, '-m', 'peis_ros.node.shaper_node', '--ros-args',
                 '--params-file', params], env=env, stdout=out, stderr=subprocess.STDOUT,
                cwd=directory)
        try:
            spin_until(lambda: len(missed) >= 3 and publisher.get_subscription_count() > 0,
                       120.0)
            start = missed[-1]
            spin_until(lambda: missed[-1][0] - start[0] >= quiet_s, 30.0)
            quiet = missed[-1]
            quiet_rate = (quiet[1] - start[1]) / (quiet[0] - start[0])
            published = time.monotonic()
            publisher.publish(goal(generic=True).trajectory)
            spin_until(lambda: shaped, 120.0)
            done = shaped[0]
            spin_until(lambda: missed[-1][0] >= done + 1.5, 30.0)
            after = missed[-1]
            return quiet_rate, after[1] - quiet[1] - quiet_rate * (after[0] - quiet[0]), \
                done - published
        finally:
            process.send_signal(2)
            try:
                process.wait(20.0)
            except subprocess.TimeoutExpired:
                process.kill()
            executor.shutdown()
            node.destroy_node()
            context.try_shutdown()


def main():
    """Time the steps for both cases; print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--repeat', type=int, default=20)
    parser.add_argument('--ticks', action='store_true',
                        help="a 1 kHz stream channel's missed ticks while the node shapes")
    parser.add_argument('--tree', default=os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))), help='the tree the node runs from (--ticks)')
    parser.add_argument('--trials', type=int, default=3)
    parser.add_argument('--domain', type=int, default=100 + os.getpid() % 100)
    args = parser.parse_args()
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    if args.ticks:
        print(f'1 kHz stream channel beside a {len(JOINTS)}-joint trajectory channel, node from '
              f'{args.tree}:')
        for trial in range(args.trials):
            quiet, missed, shaping_s = ticks_trial(args.tree, args.domain)
            print(f'  trial {trial}: quiet {quiet:6.1f} missed/s; shaping took {shaping_s:.3f} s '
                  f'to the shaped topic; missed meanwhile (quiet rate subtracted): '
                  f'{missed:7.1f}; load {os.getloadavg()[0]:.2f}')
        return
    train_list = trains()
    impulses = len(train_list[0])
    longest = max(t.duration for t in train_list)
    print(f'{len(JOINTS)} joints, {POINTS} quintic points over {DURATION_S:g} s; PEI-IS3*ZVD '
          f'trains of {impulses} impulses, up to {longest:.3f} s; '
          f'ROS_PYTHON_CHECK_FIELDS={os.environ.get("ROS_PYTHON_CHECK_FIELDS", "unset")}')
    for generic, kind in ((False, 'one minimum-jerk quintic'),
                          (True, '100 genuine breakpoints')):
        for case, trains_of_case in (('a train per joint', train_list),
                                     ('one train for all joints',
                                      [train_list[0]] * len(JOINTS))):
            medians, points = run(trains_of_case, args.repeat, generic)
            print(f'{kind}, {case}: shaped goal of {points} points (input {POINTS}), '
                  f'medians of {args.repeat}:')
            table(medians, points)
    print(f'load average {os.getloadavg()[0]:.2f}')


def table(medians, points):
    """Print one case's medians, ratios to deserialize and costs per shaped point."""
    for name, value in medians.items():
        ratio = value / medians['deserialize']
        label = {'shape': 'shape+message', 'message': 'message alone',
                 'floor': 'rclpy floor'}.get(name, name)
        per_point = f'{value / points * 1e6:6.2f} us/point' if name != 'deserialize' else ''
        print(f'  {label:14s} {value * 1e3:9.3f} ms  {ratio:8.1f} x deserialize  {per_point}')


if __name__ == '__main__':
    main()
