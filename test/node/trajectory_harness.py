"""
The harness of the trajectory tests: the stand-in JTC in this process, the node beside it.

The stand-in (jtc_standin) runs on its own rclpy context and executor thread; the peis_shaper
node is a subprocess with a trajectory channel ``arm`` between a raw topic ``/arm`` and the
stand-in's ``/arm_controller/joint_trajectory``, and its proxy action to the stand-in's.
Expected outputs are independent of peis_ros.core.trajectory: the raw message as the JTC
samples it (jtc_interpolation), convolved with the trains sum by sum.
"""

import math
import threading
import time

from jtc_interpolation import JtcTrajectory, TrajectoryPoint
from jtc_standin import JtcStandIn
import numpy as np
from peis_ros.core.shapers import make_shaper
from peis_ros.core.trajectory import quantized_train
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from ros_helpers import NodeProcess, STARTUP_TIMEOUT_S

__all__ = ['JOINTS', 'START', 'OMEGA_N', 'ZETA', 'JOIN_LEAD_NS', 'trains', 'StandInRunner',
           'node_process',
           'expected_positions', 'trajectory_yaml', 'NS']

NS = 1_000_000_000
JOINTS = ('j1', 'j2')
START = (0.2, -0.3)
OMEGA_N = (2 * math.pi * 1.5, 2 * math.pi * 2.5)  # per joint, rad/s
ZETA = 0.05
EXTRA_OMEGA_N = 2 * math.pi * 6.0  # one extra mode on both joints (zvd)
# A joined trajectory takes over this long after it arrived (its switch): ample for the
# tests' small trajectories to be shaped and taken by the stand-in first on a loaded machine.
JOIN_LEAD_S = 0.5
JOIN_LEAD_NS = int(JOIN_LEAD_S * NS)


def trains():
    """Return the train of each joint: PEI-IS3 at its mode, convolved with the extra ZVD."""
    extra = make_shaper('zvd', zeta=0.0, omega_n=EXTRA_OMEGA_N)
    return [make_shaper('pei', zeta=ZETA, omega_n=w, humps=3).convolve(extra) for w in OMEGA_N]


def node_process(domain_id, tmp_path, extra=(), margin_s=2.0):
    """
    Return the peis_shaper NodeProcess with the ``arm`` trajectory channel and its proxy.

    ``margin_s``: MoveIt's allowed_goal_duration_margin as the proxy checks it (the tests'
    1 s moves with 1.5 s shapers need more than MoveIt's default 0.5 s).
    """
    params = tmp_path / 'trajectory.yaml'
    params.write_text(f"""peis_shaper:
  ros__parameters:
    channels: [arm]
    shaper: pei
    humps: 3
    zeta: {ZETA!r}
    omega_n: {OMEGA_N[0]!r}
    modes: [tower]
    tower.shaper: zvd
    tower.zeta: 0.0
    tower.omega_n: {EXTRA_OMEGA_N!r}
    arm.type: joint_trajectory
    arm.joints: [{', '.join(JOINTS)}]
    arm.omega_n: [{', '.join(repr(w) for w in OMEGA_N)}]
    arm.output_topic: /arm_controller/joint_trajectory
    arm.state_topic: /joint_states
    arm.controller_action: /arm_controller/follow_joint_trajectory
    arm.duration_margin_s: {margin_s!r}
    arm.join_lead_s: {JOIN_LEAD_S!r}
""")
    return NodeProcess(domain_id, ['--params-file', str(params)] + list(extra))


class StandInRunner:
    """The stand-in JTC spun in a thread on its own context; a context manager."""

    def __init__(self, domain_id, lag_s=0.0):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.jtc = JtcStandIn(JOINTS, START, lag_s=lag_s, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.jtc)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)

    def __enter__(self):
        """Start spinning."""
        self.thread.start()
        return self

    def __exit__(self, *exc):
        """Stop and shut down."""
        self.executor.shutdown()
        self.jtc.destroy_node()
        self.context.try_shutdown()
        self.thread.join(10.0)

    def wait_for(self, predicate, timeout=STARTUP_TIMEOUT_S, what='condition'):
        """Wait until ``predicate()``; fail saying ``what`` otherwise."""
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, f'no {what} after {timeout} s'
            time.sleep(0.05)

    def wait_for_node(self, process):
        """Wait until the node's shaped topic and proxy are matched to the stand-in."""
        def ready():
            assert process.running(), process.output()
            return (self.jtc.count_publishers('/arm_controller/joint_trajectory') > 0
                    and self.jtc.count_subscribers('/joint_states') > 0)
        self.wait_for(ready, what='peis_shaper on the graph')
        # Matched: the stand-in's next /joint_states (every 20 ms) gives the node the state.
        time.sleep(0.5)


def expected_positions(points, receipt_ns, sample_ns, start=START, train_list=None):
    """
    Return ``sum_i A_i q(t - t_i)`` at ``sample_ns``: q the raw points as the JTC runs them.

    ``points``: TrajectoryPoint list of the raw trajectory (stamp 0), received at
    ``receipt_ns`` from rest at ``start`` (the JTC's bridge if its first point is later).
    """
    train_list = trains() if train_list is None else train_list
    raw = JtcTrajectory(points, before=(receipt_ns, TrajectoryPoint(0, start)))
    raw.sample(receipt_ns)
    out = np.zeros((len(sample_ns), len(train_list)))
    for j, train in enumerate(train_list):
        times_ns, amplitudes = quantized_train(train)
        for time_ns, amplitude in zip(times_ns, amplitudes):
            for n, t in enumerate(sample_ns):
                q = raw.sample(int(t - time_ns))
                out[n, j] += amplitude * (start[j] if q is None else q[0][j])
    return out


def trajectory_yaml(points):
    """Return a JointTrajectory as the YAML ``ros2 topic pub`` takes (stamp 0)."""
    rows = []
    for p in points:
        fields = [f'positions: {list(p.positions)}']
        if p.velocities:
            fields.append(f'velocities: {list(p.velocities)}')
        if p.accelerations:
            fields.append(f'accelerations: {list(p.accelerations)}')
        t = p.time_from_start_ns
        fields.append(f'time_from_start: {{sec: {t // NS}, nanosec: {t % NS}}}')
        rows.append('{' + ', '.join(fields) + '}')
    return f'{{joint_names: [{", ".join(JOINTS)}], points: [{", ".join(rows)}]}}'
