"""
Trajectory channels (``<channel>.type: joint_trajectory``): shaped JointTrajectory messages.

A channel subscribes to ``trajectory_msgs/JointTrajectory`` on ``<channel>`` (input_topic) and
publishes the shaped trajectory on ``<channel>_shaped`` (output_topic: the JTC's
``~/joint_trajectory``), shaped in continuous time by :mod:`peis_ros.core.trajectory` with
each joint's shaper of the node's plan (``<channel>.omega_n``/``zeta`` per joint in the order
of ``<channel>.joints``, extra modes). With ``<channel>.controller_action`` it also serves
the FollowJointTrajectory proxy (:mod:`peis_ros.node.trajectory_proxy`).

The channel keeps the raw command its controller runs (the last trajectory it shaped, in the
node clock's ROS time, the clock of ``header.stamp``): a trajectory arriving while the shaped
one still moves is joined to it (:func:`peis_ros.core.trajectory.join`), otherwise it starts
afresh from the joints' state (``<channel>.state_topic``). Bad input is refused whole with
the reason (counted, a throttled warning) and what runs is left as it is.
"""

import array
import concurrent.futures
from typing import Callable, List, NamedTuple, Optional

from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.config.schema import ConfigError, misplaced_parameters, trajectory_parameters
from peis_ros.config.schema import TRAJECTORY_TYPE
from peis_ros.core.trajectory import combine, DEFAULT_REPLAN_TOLERANCE, HermiteTrajectory, join
from peis_ros.core.trajectory import JointTrajectoryData
from peis_ros.core.trajectory import quantized_train, raw_command, shape_terms
from peis_ros.core.trajectory import TrajectoryError
from peis_ros.node import compat
from peis_ros.node.parameters import channel_specs, declare, declare_if_given
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = ['TrajectoryShaping', 'Prepared', 'Snapshot', 'TrajectoryChannel', 'TrajectoryError',
           'trajectory_data', 'trajectory_message', 'split_channels',
           'make_trajectory_channels']

_NS = 1_000_000_000


def _ns(stamp) -> int:
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def trajectory_data(msg: JointTrajectory, max_points: int) -> JointTrajectoryData:
    """Return the validated arrays of ``msg``; TrajectoryError says why it is refused."""
    points = msg.points
    return JointTrajectoryData.from_points(
        msg.joint_names, [_ns(p.time_from_start) for p in points],
        [p.positions for p in points], [p.velocities for p in points],
        [p.accelerations for p in points], [p.effort for p in points],
        stamp_ns=_ns(msg.header.stamp), max_points=max_points)


def trajectory_message(shaped: HermiteTrajectory, frame_id: str = '') -> JointTrajectory:
    """
    Return ``shaped`` as a message: stamped at its first knot, times from there.

    Built for speed (a shaped goal has tens of thousands of points): each field is one
    ``array.array('d')`` of all points, sliced per point (the message's own type, so
    ROS_PYTHON_CHECK_FIELDS takes it as it is), times split into sec/nanosec by numpy. What is
    left, one JointTrajectoryPoint and one Duration per point, is rclpy's floor (bench/
    bench_trajectory.py, "Trajectories" in docs/benchmarks.md).
    """
    first = int(shaped.offsets_ns[0])
    start = shaped.origin_ns + first
    msg = JointTrajectory()
    msg.header.stamp = TimeMsg(sec=start // _NS, nanosec=start % _NS)
    msg.header.frame_id = frame_id
    msg.joint_names = list(shaped.joint_names)
    joints = len(shaped.joint_names)
    fields = {name: array.array('d', np.ascontiguousarray(getattr(shaped, name)).tobytes())
              for name in ('positions', 'velocities', 'accelerations')
              if getattr(shaped, name) is not None}
    seconds, nanoseconds = np.divmod(shaped.offsets_ns - first, _NS)
    points = []
    append = points.append
    fields = list(fields.items())
    for k, (sec, nanosec) in enumerate(zip(seconds.tolist(), nanoseconds.tolist())):
        begin, end = k * joints, (k + 1) * joints
        point = JointTrajectoryPoint(time_from_start=DurationMsg(sec=sec, nanosec=nanosec))
        # Assigned, not passed to the constructor: its setter takes an array.array('d') as
        # it is (checked), where the constructor would copy it once more.
        for name, values in fields:
            setattr(point, name, values[begin:end])
        append(point)
    msg.points = points
    return msg


class Prepared(NamedTuple):
    """A shaped trajectory not yet committed: what was shaped and what it is sent as."""

    raw: HermiteTrajectory
    terms: tuple               # (raw increment, trains): the shaping of each part of raw
    shaped: HermiteTrajectory
    message: JointTrajectory
    now_ns: int                # when the raw trajectory arrived
    raw_duration_s: float      # the input's end after now (what MoveIt expects)
    shaped_duration_s: float   # the shaped trajectory's end after now
    switch_ns: Optional[int]   # a join: when the new raw command takes over; None: a start
    restamp: bool              # a start with stamp 0: moved to when it is sent


class Snapshot(NamedTuple):
    """What :meth:`TrajectoryShaping.prepare` reads of the running state (taken locked)."""

    running: Optional[HermiteTrajectory]
    terms: tuple
    shaped: Optional[HermiteTrajectory]
    end_ns: int


class TrajectoryShaping:
    """
    The raw command a controller runs and the shaping of the next trajectory.

    Not thread-safe: :meth:`snapshot`, :meth:`commit`, :meth:`forget` are called with the
    channel's lock held; :meth:`prepare` reads only its snapshot, so it runs unlocked (in the
    channel's shaping thread).

    A trajectory arriving while the shaped one moves takes over ``join_lead_s`` after it
    arrived (its switch): until then the raw command, and so the shaped output, are the running
    ones, and the shaped message starts at the arrival. The controller takes it up to that lead
    later (shaping it, sending it) without the least jump; later than the switch it would jump
    by what the outputs diverged meanwhile: :meth:`finish` counts that as late.
    """

    def __init__(self, joints, max_points, allow_partial_joints=False, join_tolerance=1e-4,
                 replan_tolerance=DEFAULT_REPLAN_TOLERANCE, join_lead_s=0.1):
        self.joints = tuple(joints)
        self.max_points = int(max_points)
        self.allow_partial_joints = bool(allow_partial_joints)
        self.join_tolerance = float(join_tolerance)
        self.replan_tolerance = float(replan_tolerance)
        self.join_lead_ns = int(round(float(join_lead_s) * _NS))
        self.running: Optional[HermiteTrajectory] = None
        # The running command in parts shaped with different trains (a retune meanwhile):
        # (raw increment, trains), summing to ``running``.
        self.terms = ()
        self.shaped: Optional[HermiteTrajectory] = None  # what the controller runs
        self.end_ns = 0          # when the shaped output is at rest (ROS time, ns)
        self.generation = 0      # counts commits (a goal's end forgets only its own)
        self.late = 0            # joins sent after their switch
        self.last_late_s = 0.0   # by how much the last of them was late

    def snapshot(self) -> Snapshot:
        """Return the running state :meth:`prepare` shapes against."""
        return Snapshot(self.running, self.terms, self.shaped, self.end_ns)

    def prepare(self, msg: JointTrajectory, now_ns: int, trains,
                start_positions=None, snapshot: Optional[Snapshot] = None) -> Prepared:
        """Shape ``msg`` arriving at ``now_ns`` with one train per joint; nothing committed."""
        state = self.snapshot() if snapshot is None else snapshot
        data = trajectory_data(msg, self.max_points)
        trains = list(trains)
        duration_ns = max(int(quantized_train(t)[0][-1]) for t in trains)
        switch_ns = None
        if state.running is not None and now_ns < state.end_ns:
            origin = state.running.origin_ns
            switch_ns = now_ns + self.join_lead_ns
            if data.stamp_ns:  # a stamped start sooner than the lead is joined there
                switch_ns = max(now_ns, min(switch_ns, data.stamp_ns + int(data.times_ns[0])))
            shaped_positions = state.shaped.evaluate([(now_ns - origin) / _NS])[0]
            raw = join(state.running, data, switch_ns,
                       keep_from_ns=now_ns - origin - duration_ns,
                       allow_partial_joints=self.allow_partial_joints,
                       join_tolerance=self.join_tolerance, shaped_positions=shaped_positions,
                       replan_tolerance=self.replan_tolerance, fade_ns=duration_ns)
            terms = self._joined_terms(state, raw, trains)
        else:
            raw = raw_command(data, self.joints, now_ns, start_positions,
                              allow_partial_joints=self.allow_partial_joints)
            terms = ((raw, trains),)
        shaped = shape_terms(terms, from_ns=now_ns - raw.origin_ns,
                             max_points=self.max_points)
        raw_end = raw.origin_ns + raw.end_ns
        shaped_end = shaped.origin_ns + shaped.end_ns
        return Prepared(raw, terms, shaped, trajectory_message(shaped, msg.header.frame_id),
                        now_ns, max(0, raw_end - now_ns) / _NS,
                        max(0, shaped_end - now_ns) / _NS, switch_ns,
                        switch_ns is None and data.stamp_ns == 0)

    def _joined_terms(self, state, joined, trains):
        """Return the terms of ``joined``: the running ones, the change with ``trains``."""
        if len(state.terms) == 1 and state.terms[0][1] == trains:
            return ((joined, trains),)
        change = combine(joined, state.running, -1.0)
        terms = []
        for raw, term_trains in state.terms:
            if term_trains == trains and change is not None:
                raw, change = combine(raw, change), None
            terms.append((raw, term_trains))
        if change is not None:
            terms.append((change, trains))
        return tuple(terms)

    def finish(self, prepared: Prepared, send_ns: int) -> Prepared:
        """
        Return ``prepared`` as sent at ``send_ns``; count a join sent after its switch.

        A start with stamp 0 moves as a whole to ``send_ns`` (the JTC starts a stamp-0
        trajectory when it takes it: shaping time is not skipped), exactly: it starts at rest.
        """
        if prepared.switch_ns is not None and send_ns > prepared.switch_ns:
            self.late += 1
            self.last_late_s = (send_ns - prepared.switch_ns) / _NS
        if not prepared.restamp or send_ns <= prepared.now_ns:
            return prepared
        shift = send_ns - prepared.now_ns
        start = prepared.shaped.origin_ns + int(prepared.shaped.offsets_ns[0]) + shift
        prepared.message.header.stamp = TimeMsg(sec=start // _NS, nanosec=start % _NS)
        return prepared._replace(
            raw=prepared.raw.moved(prepared.raw.origin_ns + shift),
            terms=tuple((raw.moved(raw.origin_ns + shift), trains)
                        for raw, trains in prepared.terms),
            shaped=prepared.shaped.moved(prepared.shaped.origin_ns + shift),
            now_ns=send_ns, restamp=False)

    def commit(self, prepared: Prepared) -> int:
        """Make ``prepared`` the running command; return its generation."""
        self.running = prepared.raw
        self.terms = prepared.terms
        self.shaped = prepared.shaped
        self.end_ns = prepared.shaped.origin_ns + prepared.shaped.end_ns
        self.generation += 1
        return self.generation

    def forget(self, generation: Optional[int] = None) -> None:
        """Forget the running command (the controller stopped it), if still ``generation``."""
        if generation is None or generation == self.generation:
            self.running = None
            self.terms = ()
            self.shaped = None
            self.end_ns = 0


class TrajectoryChannel:
    """
    One joint_trajectory channel of the node: topics, state, counters and the proxy.

    ``trains_of(name)`` returns the channel's axis designs (one for every joint, or one per
    joint); ``lock`` guards the channel's state; ``warn(key, message)`` is the node's
    throttled warning.
    """

    type_name = 'joint_trajectory'

    def __init__(self, node, name: str, channel_values, lock, trains_of: Callable, warn,
                 qos):
        self.node, self.name, self.lock, self.warn = node, name, lock, warn
        self._trains_of = trains_of
        joints = tuple(channel_values.get('joints') or ())
        if not joints:
            raise ConfigError(f'channel {name!r}: a joint_trajectory channel needs '
                              f'{name}.joints, the joint names of its controller')
        self.joints = joints
        values = {spec.name.split('.', 1)[1]: declare(node, spec)
                  for spec in trajectory_parameters(name)}
        self.values = values
        self.shaping = TrajectoryShaping(joints, values['max_points'],
                                         values['allow_partial_joints'],
                                         values['join_tolerance'], values['replan_tolerance'],
                                         values['join_lead_s'])
        # Shaping runs here, off the executor: the stream channels' ticks go on meanwhile.
        # One thread: trajectories are shaped (and joined) in the order they arrived.
        self.worker = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix=f'peis-{name}-shaping')
        self.received = self.shaped = self.refused = 0
        self._late_warned = 0
        self.last_refusal = ''
        self._state = {}
        try:
            self.publisher = node.create_publisher(JointTrajectory,
                                                   channel_values['output_topic'], qos)
            self.subscription = node.create_subscription(
                JointTrajectory, channel_values['input_topic'], self._on_trajectory, qos)
            self.state_subscription = self._subscribe_state(values['state_type'],
                                                            values['state_topic'])
        except ConfigError:
            raise
        except Exception as error:  # rclpy raises several types for invalid topic names.
            raise ConfigError(f'channel {name!r}: a topic name is not valid: {error}') from None
        self.input_topic = self.subscription.topic_name
        self.output_topic = self.publisher.topic_name
        self.proxy = None
        if values['controller_action']:
            from peis_ros.node.trajectory_proxy import make_proxy
            self.proxy = make_proxy(self)

    def _subscribe_state(self, state_type: str, topic: str):
        if state_type == 'joint_state':
            return self.node.create_subscription(JointState, topic, self._on_joint_state, 10)
        try:
            from control_msgs.msg import JointTrajectoryControllerState
        except ImportError as error:
            raise ConfigError(f'channel {self.name!r}: {self.name}.state_type=controller_state '
                              f'needs control_msgs ({error})') from None
        return self.node.create_subscription(JointTrajectoryControllerState, topic,
                                             self._on_controller_state, 10)

    def _on_joint_state(self, msg) -> None:
        with self.lock:
            self._state.update(zip(msg.name, msg.position))

    def _on_controller_state(self, msg) -> None:
        with self.lock:
            self._state.update(zip(msg.joint_names, msg.reference.positions))

    def start_positions(self):
        """Return the joints' last known positions in channel order, or None."""
        if not all(joint in self._state for joint in self.joints):
            return None
        return [self._state[joint] for joint in self.joints]

    def trains(self) -> List:
        """Return the train applied to each joint now (the plan's active trains)."""
        designs = self._trains_of(self.name)
        return [designs[j if len(designs) > 1 else 0].active_train
                for j in range(len(self.joints))]

    def now_ns(self) -> int:
        """Return the node clock's ROS time (the clock of header.stamp), ns."""
        return self.node.get_clock().now().nanoseconds

    def prepare(self, msg: JointTrajectory, receipt_ns: Optional[int] = None) -> Prepared:
        """
        Shape ``msg`` (received at ``receipt_ns``, default now); TrajectoryError if refused.

        Takes the channel's lock only to read the running state: call it unlocked (from
        the shaping thread, :meth:`submit`).
        """
        with self.lock:
            self.received += 1
            snapshot = self.shaping.snapshot()
            trains, start = self.trains(), self.start_positions()
        receipt_ns = self.now_ns() if receipt_ns is None else receipt_ns
        return self.shaping.prepare(msg, receipt_ns, trains, start, snapshot)

    def submit(self, job, *args) -> concurrent.futures.Future:
        """Run ``job(*args)`` in the channel's shaping thread; an unexpected error is logged."""
        def run():
            try:
                return job(*args)
            except TrajectoryError:
                raise  # a refusal: the caller reports it
            except Exception as error:  # nothing else would see it: a thread's future
                self.node.get_logger().error(
                    f'{self.name}: shaping failed: {type(error).__name__}: {error}')
                raise
        return self.worker.submit(run)

    def finish(self, prepared: Prepared) -> Prepared:
        """Return ``prepared`` as sent now (lock held): restamped, a late join counted."""
        prepared = self.shaping.finish(prepared, self.now_ns())
        if prepared.switch_ns is not None and self.shaping.last_late_s \
                and self.shaping.late != self._late_warned:
            self._late_warned = self.shaping.late
            self.warn(('trajectory', self.name, 'late'), lambda: (
                f'{self.name}: a joined trajectory was sent '
                f'{self.shaping.last_late_s:.3f} s after its switch ({self.shaping.late} so '
                f'far): the controller jumps by what the outputs diverged meanwhile; raise '
                f'{self.name}.join_lead_s above the shaping time'))
        return prepared

    def refuse(self, what: str, error: Exception) -> str:
        """Count a refusal and warn (throttled); return the reason."""
        self.refused += 1
        reason = f'{self.name}: {what} refused: {error}'
        self.last_refusal = reason
        # Throttled per kind of refusal (the reason up to its first colon).
        self.warn(('trajectory', self.name, what, str(error).split(':')[0]),
                  lambda: f'{reason} ({self.refused} refused so far; nothing running changed)')
        return reason

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        self.submit(self._shape_and_publish, msg, self.now_ns())

    def _shape_and_publish(self, msg: JointTrajectory, receipt_ns: int) -> None:
        """Shape, commit and publish one trajectory (the shaping thread)."""
        try:
            prepared = self.prepare(msg, receipt_ns)
        except TrajectoryError as error:
            with self.lock:
                self.refuse('trajectory', error)
            return
        with self.lock:
            prepared = self.finish(prepared)
            self.shaping.commit(prepared)
            self.shaped += 1
        self.publisher.publish(prepared.message)

    def close(self) -> None:
        """Stop the shaping thread once what it has is done."""
        self.worker.shutdown(wait=False, cancel_futures=True)

    def status_values(self) -> dict:
        """Return the channel's counters for /diagnostics."""
        return {'type': self.type_name, 'joints': ', '.join(self.joints),
                'trajectories_received': str(self.received),
                'trajectories_shaped': str(self.shaped),
                'trajectories_refused': str(self.refused), 'last_refusal': self.last_refusal,
                'joins_late': str(self.shaping.late),
                'proxy': self.proxy.describe() if self.proxy else 'off'}


def split_channels(node, names):
    """
    Return (stream channel names, trajectory channel names) by their given ``<name>.type``.

    Raises ConfigError for a trajectory parameter given to a stream channel (never ignored).
    """
    overrides = compat.parameter_overrides(node)
    trajectory = [name for name in names
                  if getattr(overrides.get(f'{name}.type'), 'value', None) == TRAJECTORY_TYPE]
    stream = [name for name in names if name not in trajectory]
    misplaced = misplaced_parameters(overrides, stream)
    if misplaced:
        raise ConfigError(f'{", ".join(misplaced)}: only for channels of type '
                          f'{TRAJECTORY_TYPE}')
    interface = [f'{name}.interface' for name in trajectory if f'{name}.interface' in overrides]
    if interface:
        raise ConfigError(f'{", ".join(interface)}: a {TRAJECTORY_TYPE} channel has no '
                          'interface (its points carry positions and their derivatives)')
    return stream, trajectory


def make_trajectory_channels(node, names, max_axes, qos, lock, trains_of, warn):
    """
    Declare and build the trajectory channels ``names`` of ``node``.

    ``lock`` is theirs, not the stream channels': shaping a large goal (it can take a
    sizeable fraction of a second) never holds up the streams' lock.
    """
    channels = []
    for name in names:
        values = {spec.name.split('.', 1)[1]: declare_if_given(node, spec)
                  for spec in channel_specs(name, max_axes)}
        channels.append(TrajectoryChannel(node, name, values, lock, trains_of, warn, qos))
    return channels


def status(node_name: str, hardware_id: str, channel: TrajectoryChannel) -> DiagnosticStatus:
    """Return the ``<node>: channel <name>`` status of a trajectory channel."""
    values = {'input_topic': channel.input_topic, 'output_topic': channel.output_topic,
              **channel.status_values()}
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=f'{node_name}: channel {channel.name}',
        hardware_id=hardware_id,
        message=f'{channel.shaped} shaped, {channel.refused} refused',
        values=[KeyValue(key=k, value=v) for k, v in values.items()])
