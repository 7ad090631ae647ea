"""
The peis_identifier node: finds the plant's modes from measured vibration, and retunes the shaper.

It subscribes to a measurement (``sensor_msgs/Imu`` linear_acceleration or angular_velocity
axes, ``sensor_msgs/JointState`` position/velocity/effort of some joints, a
``Float64MultiArray`` or a ``Float64``) and to the command stream (by default the shaper's
output ``setpoint_shaped``). Each measurement sample is paired with the latest command;
:class:`peis_ros.identification.adaptive.MoveWindows` cuts the pairs into windows after moves
(or the moves themselves, ``window: input_output``), and
:func:`peis_ros.identification.identify.identify` estimates the
modes of every measured axis in a worker thread. The modes go out on ``~/modes`` and
``/diagnostics``.

With ``apply: true`` the strongest mode of the axis ``target.axis`` retunes the node
``target_node`` (default ``peis_shaper``) through its parameter services, setting
``target.omega_n_parameter`` and ``target.zeta_parameter`` (node-wide ``omega_n`` and
``zeta`` by default) atomically, or, with ``target.channel`` and ``target.joint``, that axis's
element of the shaper's per-axis ``<channel>.omega_n`` and ``<channel>.zeta``
(:mod:`peis_ros.node.retune_target`), guarded by
:class:`peis_ros.identification.adaptive.RetunePolicy`. Every change and every refusal is logged
and
counted. ``apply: false`` (default) only reports.

With ``apply: true`` and ``target.schedule: rope`` (a ``law: table`` schedule of the target)
the strongest mode goes into the target's table instead: the node reads the schedule's
variable topic and type from the target's parameters, subscribes to it, and puts the mode in
at the value the variable had during the window (:class:`~peis_ros.identification.adaptive.
VariableTrack`: none when it was missing, stale or moving), replacing a breakpoint within
``target.variable_tolerance`` or adding one (:func:`~peis_ros.identification.adaptive.
table_with`). The guards are the retunes' (RetunePolicy, against the table's value there); the
new ``<schedule>.table.x`` / ``.omega_n`` / ``.zeta`` are set atomically on the target, whose
schedule checks them (a refusal is logged and counted) and shapes with them at once.

    ros2 run peis_ros peis_identifier --ros-args --params-file config/peis_identifier.yaml

(the executable is :mod:`peis_ros.node.identifier_main`: it takes the signals first).
"""

from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor
import math
import sys
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.config.schema import ConfigError, identifier_parameters
from peis_ros.core.schedule import Schedule, ScheduleError
from peis_ros.identification.adaptive import MoveWindows, REASONS, RetunePolicy, table_with
from peis_ros.identification.adaptive import VARIABLE_REASONS, VariableTrack
from peis_ros.identification.identify import identify
from peis_ros.node import compat
from peis_ros.node.parameters import declare_as_given, given_parameters
from peis_ros.node.parameters import refuse_unknown_parameters
from peis_ros.node.retune_target import AxisTarget, TargetError
from peis_ros.node.schedules import MESSAGE_TYPES, read_variable
from peis_ros.node.spinning import run_node, spin
from peis_ros.node.startup_checks import node_arguments, params_file_warnings
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

__all__ = ['IdentifierNode', 'main', 'PARAMETERS', 'MODE_FIELDS']

MEASUREMENT_TYPES = ('float64', 'float64_multi_array', 'joint_state', 'imu')
COMMAND_TYPES = ('float64', 'float64_multi_array', 'joint_state')
IMU_FIELDS = ('linear_acceleration', 'angular_velocity')
JOINT_FIELDS = ('position', 'velocity', 'effort')
# The rows of ~/modes, one column per mode (all axes, in axis order).
MODE_FIELDS = ('axis', 'frequency_hz', 'omega_n', 'zeta', 'amplitude', 'frequency_se_hz',
               'zeta_se', 'confidence', 'significance')
DIAGNOSTICS_PERIOD_S = 1.0
POLL_PERIOD_S = 0.02
WARN_THROTTLE_S = 5.0
# Measurements wait (s of source time) for the command stream to pass their stamp, then take
# the latest command (a command stream that stopped while at rest).
PAIRING_WAIT_S = 0.5
COMMAND_HISTORY = 10000

# The node's parameters (peis_ros.config.schema), with the message types and fields it reads.
PARAMETERS = identifier_parameters(MEASUREMENT_TYPES, COMMAND_TYPES, IMU_FIELDS + JOINT_FIELDS)
_SPECS = {spec.name: spec for spec in PARAMETERS}
# The target's parameters of schedule <s> the node reads: where its variable comes from...
_SCHEDULE_SOURCE = ('topic', 'type', 'joint', 'index', 'timeout_s')
# ... and its table, read before each update.
_SCHEDULE_TABLE = ('law', 'table.x', 'table.omega_n', 'table.zeta')
# Seconds between reads of the target's schedule parameters until they are read.
SCHEDULE_READ_PERIOD_S = 1.0
_POLICY = ('min_confidence', 'max_relative_change', 'min_interval_s', 'hysteresis',
           'retune_zeta', 'zeta_hysteresis')

# The executor the node spins on (see main).
IDENTIFIER_EXECUTOR = 'single_threaded'


class MeasurementError(ValueError):
    """A measurement or command message the node cannot use (dropped and counted)."""


def _imu_reader(field: str, axes: List[str]):
    field = field or 'linear_acceleration'
    for axis in axes:
        if axis not in ('x', 'y', 'z'):
            raise ConfigError(f'measurement.axes: {axis!r} is not an Imu axis (x, y or z)')

    def read(msg):
        vector = getattr(msg, field)
        return np.array([getattr(vector, axis) for axis in axes])
    return read


def _index_list(axes: List[str], what: str) -> List[int]:
    indices = []
    for axis in axes:
        if not axis.isdigit():
            raise ConfigError(f'measurement.axes: {axis!r} is not an index of a {what}')
        indices.append(int(axis))
    return indices


def _joint_reader(field: str, axes: List[str]):
    field = field or 'position'

    def read(msg):
        values = getattr(msg, field)
        out = []
        for axis in axes:
            if axis in msg.name:
                index = list(msg.name).index(axis)
            elif axis.isdigit():
                index = int(axis)
            else:
                raise MeasurementError(f'joint {axis!r} not in the message')
            if index >= len(values):
                raise MeasurementError(f'no {field} for joint {axis!r}')
            out.append(values[index])
        return np.array(out, dtype=float)
    return read


def _array_reader(axes: List[str]):
    indices = _index_list(axes, 'Float64MultiArray')

    def read(msg):
        if max(indices) >= len(msg.data):
            raise MeasurementError(f'{len(msg.data)} values, index {max(indices)} asked')
        return np.array([msg.data[i] for i in indices], dtype=float)
    return read


class IdentifierNode(Node):
    """Identify modes from the measurement after moves; optionally retune the shaper."""

    def __init__(self, node_name: str = 'peis_identifier', **kwargs):
        super().__init__(node_name, **kwargs)
        given_apply = compat.parameter_overrides(self).get('apply')
        if given_apply is not None and given_apply.type_ == Parameter.Type.STRING:
            raise ConfigError(f'apply={given_apply.value!r}: apply is true or false; to put the '
                              'identified mode into a table schedule of the target give apply: '
                              'true and target.schedule: <the schedule name>')
        self._values = {spec.name: declare_as_given(self, spec) for spec in PARAMETERS}
        refuse_unknown_parameters(given_parameters(self), _SPECS)
        for warning in params_file_warnings(self.get_fully_qualified_name(),
                                            node_arguments(kwargs)):
            self.get_logger().warning(warning)
        v = self._values
        if v['window.min_s'] > v['window.max_s']:
            raise ConfigError(f'window.min_s={v["window.min_s"]!r} is longer than '
                              f'window.max_s={v["window.max_s"]!r}')
        self._rate = float(v['measurement.rate_hz'])
        self._axes = list(v['measurement.axes'])
        kind = v['measurement.type']
        if kind == 'imu':
            if v['measurement.field'] not in ('',) + IMU_FIELDS:
                raise ConfigError(f'measurement.field={v["measurement.field"]!r}: an imu '
                                  f'measurement is one of {", ".join(IMU_FIELDS)}')
            self._read = _imu_reader(v['measurement.field'], self._axes)
            msg_type = Imu
        elif kind == 'joint_state':
            if v['measurement.field'] not in ('',) + JOINT_FIELDS:
                raise ConfigError(f'measurement.field={v["measurement.field"]!r}: a '
                                  f'joint_state measurement is one of {", ".join(JOINT_FIELDS)}')
            self._read = _joint_reader(v['measurement.field'], self._axes)
            msg_type = JointState
        elif kind == 'float64_multi_array':
            self._read = _array_reader(self._axes)
            msg_type = Float64MultiArray
        else:
            self._axes = ['0']
            self._read = lambda msg: np.array([msg.data], dtype=float)
            msg_type = Float64
        if not self._axes:
            raise ConfigError('measurement.axes=[]: name at least one axis')
        if v['target.axis'] >= len(self._axes):
            raise ConfigError(f'target.axis={v["target.axis"]} but measurement.axes has '
                              f'{len(self._axes)}')
        self._axis_target = None
        if v['target.channel']:
            if not v['target.joint']:
                raise ConfigError(f'target.channel={v["target.channel"]!r} needs target.joint: '
                                  'the joint name or index of the axis to retune')
            self._axis_target = AxisTarget(v['target.channel'], v['target.joint'])
        elif v['target.joint']:
            raise ConfigError(f'target.joint={v["target.joint"]!r} needs target.channel: the '
                              "shaper's channel the joint belongs to")
        self._schedule = v['target.schedule']
        if self._schedule:
            if self._axis_target is not None:
                raise ConfigError(f'target.schedule={self._schedule!r} and target.channel='
                                  f'{v["target.channel"]!r}: a table schedule moves the channels '
                                  'it applies to; give one of them')
            if not self._schedule.replace('_', 'a').isalnum() or \
                    not self._schedule[0].isalpha():
                raise ConfigError(f'target.schedule={self._schedule!r} is not a schedule name '
                                  '(letters, digits and _, starting with a letter)')
        # The variable beside the sample pairs (its timeout once read from the target), as
        # many as an input_output window of a long move may hold.
        self._variable = VariableTrack(self._variable_history(v), 0.0,
                                       v['target.variable_tolerance'])
        self._schedule_source: Optional[Dict] = None
        self._schedule_read_s = -math.inf
        self._schedule_reading = False
        self._variable_sub = None
        self._window_variable = None
        self._windows = self._make_windows()
        self._policy = RetunePolicy(**{name: v[name] for name in _POLICY})
        self._counts: Counter = Counter()
        self._dropped: Counter = Counter()
        self._last_modes: List = []
        self._last_message = 'waiting for the first window'
        # Commands by source timestamp (ns), and measurements waiting for their command.
        self._command_times: deque = deque(maxlen=COMMAND_HISTORY)
        self._command_values: deque = deque(maxlen=COMMAND_HISTORY)
        self._waiting: deque = deque()
        self._pending = None
        self._retune_in_flight = False
        self._warned: Dict[str, float] = {}
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='identify')
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._measurement_sub = self.create_subscription(
            msg_type, v['measurement.topic'], self._on_measurement, qos)
        command_type = {'float64': Float64, 'float64_multi_array': Float64MultiArray,
                        'joint_state': JointState}[v['command.type']]
        self._command_sub = self.create_subscription(
            command_type, v['command.topic'], self._on_command, qos)
        self._modes_pub = self.create_publisher(Float64MultiArray, '~/modes', 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._target = AsyncParameterClient(self, v['target_node'])
        self.create_timer(POLL_PERIOD_S, self._poll, clock=self._steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'identifying {kind} {self._measurement_sub.topic_name} axes {self._axes} at '
            f'{self._rate:g} Hz, windows {v["window.kind"]} after moves of '
            f'{self._command_sub.topic_name}; apply={str(v["apply"]).lower()} '
            f'(target {self._target_label()})')

    def _target_label(self) -> str:
        """Return e.g. 'peis_shaper', 'peis_shaper, setpoint axis 0' for messages."""
        target = self._values['target_node']
        if self._axis_target is not None:
            return f'{target}, {self._axis_target.describe()}'
        if self._schedule:
            return f'{target}, schedule {self._schedule}'
        return target

    # ----------------------------------------------------------------------------------------
    # Parameters.

    def _variable_history(self, values) -> int:
        """Return how many pairs' variable values to keep: a residual window and more."""
        return max(COMMAND_HISTORY, round((values['window.max_s'] + values['window.lead_s']
                                           + values['window.settle_s']) * self._rate) + 2)

    def _make_windows(self) -> MoveWindows:
        v = self._values
        return MoveWindows(
            kind=v['window.kind'], min_samples=max(1, round(v['window.min_s'] * self._rate)),
            max_samples=max(1, round(v['window.max_s'] * self._rate)),
            settle_samples=round(v['window.settle_s'] * self._rate),
            pre_samples=round(v['window.lead_s'] * self._rate),
            rest_tolerance=v['rest_tolerance'])

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for parameter in parameters:
            if parameter.name in _SPECS:
                values[parameter.name] = parameter.value
        if values['window.min_s'] > values['window.max_s']:
            return SetParametersResult(successful=False, reason='window.min_s is longer than '
                                                                'window.max_s')
        if values['target.axis'] >= len(self._axes):
            return SetParametersResult(successful=False, reason=f'target.axis must be below '
                                                                f'{len(self._axes)}')
        self._values = values
        self._policy.__dict__.update({name: values[name] for name in _POLICY})
        self._variable.tolerance = float(values['target.variable_tolerance'])
        if any(p.name.startswith('window.') or p.name == 'rest_tolerance'
               for p in parameters):
            self._windows = self._make_windows()
            self._variable.keep(self._variable_history(values))
        return SetParametersResult(successful=True)

    # ----------------------------------------------------------------------------------------
    # Samples.

    def _warn(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= WARN_THROTTLE_S:
            self._warned[key] = now
            self.get_logger().warning(message)

    def _on_command(self, msg, info) -> None:
        try:
            if isinstance(msg, Float64):
                values = np.array([msg.data], dtype=float)
            elif isinstance(msg, JointState):
                values = np.array(msg.position, dtype=float)
            else:
                values = np.array(msg.data, dtype=float)
            if values.size == 0 or not np.all(np.isfinite(values)):
                raise MeasurementError('empty or not finite')
        except MeasurementError as error:
            self._dropped['command'] += 1
            self._warn('command', f'dropped a command message: {error} '
                                  f'({self._dropped["command"]} so far)')
            return
        stamp = int(info['source_timestamp'])
        if self._command_times and stamp < self._command_times[-1]:
            self._dropped['command_out_of_order'] += 1
            return
        self._command_times.append(stamp)
        self._command_values.append(values)
        self._pair(stamp)

    def _on_measurement(self, msg, info) -> None:
        try:
            values = self._read(msg)
            if not np.all(np.isfinite(values)):
                raise MeasurementError('a NaN or infinite value')
        except MeasurementError as error:
            self._dropped['measurement'] += 1
            self._warn('measurement', f'dropped a measurement message: {error} '
                                      f'({self._dropped["measurement"]} so far)')
            return
        # The sample's time: the header stamp of Imu and JointState (when set), else the time
        # it was sent; commands are timed by when they were sent.
        header = getattr(msg, 'header', None)
        if header is not None and (header.stamp.sec or header.stamp.nanosec):
            stamp = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
        else:
            stamp = int(info['source_timestamp'])
        self._waiting.append((stamp, values))
        self._pair(self._command_times[-1] if self._command_times else None)

    def _pair(self, command_stamp: Optional[int]) -> None:
        """
        Pair the waiting measurements with the command at their source timestamps.

        The executor may deliver the two streams in any order (one queue is served ahead of
        the other under load), so each measurement waits until a command stamped at or after
        it has arrived (or PAIRING_WAIT_S of newer measurements: the command stream paused),
        and takes the latest command stamped before it.
        """
        if not self._command_times:
            self._waiting.clear()
            return
        newest = self._waiting[-1][0] if self._waiting else 0
        wait_ns = int(PAIRING_WAIT_S * 1e9)
        while self._waiting:
            stamp, values = self._waiting[0]
            if stamp > command_stamp and newest - stamp < wait_ns:
                return
            self._waiting.popleft()
            # The latest command stamped at or before it: near the end, searched from there.
            index = len(self._command_times) - 1
            while index >= 0 and self._command_times[index] > stamp:
                index -= 1
            if index < 0:
                continue  # before the first command
            self._add_pair(self._command_values[index], values)

    def _add_pair(self, command: np.ndarray, values: np.ndarray) -> None:
        if self._schedule:
            self._variable.sample(time.monotonic())
        window = self._windows.add(command, values)
        if window is None:
            return
        if self._pending is not None:
            self._counts['windows_skipped_busy'] += 1
            return
        self._counts['windows'] += 1
        # The variable over the window's pairs (the last ones; one more at worst: the pair
        # that started the next move).
        self._window_variable = self._variable.at(window.measurement.shape[0] + 1) \
            if self._schedule else None
        self._pending = self._worker.submit(self._identify, window)

    def _identify(self, window):
        v = self._values
        results = []
        index = min(v['command.index'], window.command.shape[1] - 1)
        command = window.command[:, index] if window.kind == 'input_output' else None
        for axis in range(window.measurement.shape[1]):
            try:
                results.append(identify(window.measurement[:, axis], self._rate,
                                        command=command, max_modes=v['max_modes'],
                                        trend_order=v['trend_order'],
                                        min_significance=v['min_significance']))
            except ValueError as error:
                results.append(str(error))
        return window, results

    # ----------------------------------------------------------------------------------------
    # Results and retunes.

    def _poll(self) -> None:
        if self._schedule and self._schedule_source is None:
            self._read_schedule_source()
        if self._pending is None or not self._pending.done():
            return
        future, self._pending = self._pending, None
        try:
            window, results = future.result()
        except Exception as error:  # a bug in the core: report, keep running
            self._counts['identification_errors'] += 1
            self.get_logger().error(f'identification failed: {error!r}')
            return
        modes = []
        for axis, result in enumerate(results):
            if isinstance(result, str):
                self._counts['identification_errors'] += 1
                self._warn('identify', f'axis {self._axes[axis]}: {result}')
                continue
            modes += [(axis, mode) for mode in result.modes]
        self._last_modes = modes
        self._publish_modes(modes)
        target_modes = [mode for axis, mode in modes if axis == self._values['target.axis']]
        strongest = max(target_modes, key=lambda m: m.amplitude) if target_modes else None
        summary = ', '.join(f'{self._axes[a]}: {m.frequency_hz:.5g} Hz zeta {m.zeta:.3g} '
                            f'(conf {m.confidence:.2f})' for a, m in modes) or 'no mode'
        self._last_message = f'move {window.move}: {summary}'
        self.get_logger().info(f'window after move {window.move} '
                               f'({window.measurement.shape[0]} samples): {summary}')
        if strongest is None:
            self._counts['no_mode'] += 1
        if self._values['apply'] and self._schedule:
            self._consider_schedule(strongest, self._window_variable)
        elif self._values['apply']:
            self._consider_retune(strongest)

    def _publish_modes(self, modes) -> None:
        msg = Float64MultiArray()
        columns = len(modes)
        msg.layout.dim = [
            MultiArrayDimension(label=','.join(MODE_FIELDS), size=len(MODE_FIELDS),
                                stride=len(MODE_FIELDS) * columns),
            MultiArrayDimension(label='mode', size=columns, stride=columns)]
        data = []
        for field in MODE_FIELDS:
            for axis, mode in modes:
                data.append(float(axis) if field == 'axis' else float(getattr(mode, field)))
        msg.data = data
        self._modes_pub.publish(msg)

    def _skipped(self, mode) -> bool:
        """Return whether ``mode`` is skipped (a retune in flight, or no mode); count why."""
        if self._retune_in_flight:
            self._counts['skipped_retune_in_flight'] += 1
            return True
        if mode is None:
            self._counts['skipped_no_mode'] += 1
            return True
        return False

    def _target_ready(self) -> bool:
        """Return whether the target's parameter services answer; count and warn if not."""
        if self._target.services_are_ready():
            return True
        self._counts['target_unavailable'] += 1
        self._warn('target', f'target node {self._values["target_node"]}: parameter '
                             'services not available; not retuned')
        return False

    def _consider_retune(self, mode) -> None:
        if self._skipped(mode):
            return
        if not self._target_ready():
            return
        self._retune_in_flight = True
        if self._axis_target is not None:
            names = self._axis_target.names()
            future = self._target.get_parameters(names)
            future.add_done_callback(lambda f: self._on_axis_values(f, mode, names))
            return
        names = [self._values['target.omega_n_parameter'], self._values['target.zeta_parameter']]
        started = time.monotonic()
        future = self._target.get_parameters(names)
        future.add_done_callback(lambda f: self._on_current(f, mode, names, started))

    def _target_values(self, future, keys, names) -> Optional[dict]:
        """Return the target's answer to a get of ``names`` as {key: value}; None on error."""
        try:
            return dict(zip(keys, (parameter_value_to_python(v)
                                   for v in future.result().values), strict=True))
        except Exception as error:
            self._target_error(f'cannot read {names}: {error!r}')
            return None

    def _target_error(self, message: str) -> None:
        self._retune_in_flight = False
        self._counts['target_errors'] += 1
        self._warn('target', f'{self._values["target_node"]}: {message}; not retuned')

    def _on_axis_values(self, future, mode, names) -> None:
        """Got the target channel's lists (and node-wide values): read its joints if named."""
        values = self._target_values(future, names, names)
        if values is None:
            return
        if not self._axis_target.by_name:
            self._decide_axis(mode, values, None)
            return
        joints_name = self._axis_target.joints_name()
        request = self._target.get_parameters([joints_name])
        # rclpy answers nothing for an undeclared name: no joints.
        request.add_done_callback(lambda f: self._decide_axis(
            mode, values, [parameter_value_to_python(v) for v in f.result().values][0]
            if f.exception() is None and f.result().values else None))

    def _decide_axis(self, mode, values, joints) -> None:
        """Retune the target axis: its element of the channel's lists (RetunePolicy guards)."""
        target = self._axis_target
        try:
            index, axes = target.locate(values, joints)
        except TargetError as error:
            self._target_error(str(error))
            return
        omega_n, zeta = target.current(values, index, axes)
        decision = self._policy.decide(mode, omega_n, zeta, time.monotonic())
        if not decision.retune:
            self._retune_in_flight = False
            self._counts[f'skipped_{decision.reason}'] += 1
            self.get_logger().info(f'not retuned ({decision.reason}, {target.describe()}): '
                                   f'{decision.message}')
            return
        lists = target.changes(values, index, axes, decision.omega_n,
                               decision.zeta if self._values['retune_zeta'] else None)
        request = self._target.set_parameters_atomically(
            [Parameter(name, Parameter.Type.DOUBLE_ARRAY, value) for name, value in lists.items()])
        request.add_done_callback(lambda f: self._on_set(f, decision))

    def _on_current(self, future, mode, names, started) -> None:
        try:
            values = [parameter_value_to_python(v) for v in future.result().values]
            omega_n, zeta = float(values[0]), float(values[1])
        except Exception as error:
            self._retune_in_flight = False
            self._counts['target_errors'] += 1
            self._warn('target', f'cannot read {names} of {self._values["target_node"]}: '
                                 f'{error!r}')
            return
        now = time.monotonic()
        decision = self._policy.decide(mode, omega_n, zeta, now)
        if not decision.retune:
            self._retune_in_flight = False
            self._counts[f'skipped_{decision.reason}'] += 1
            self.get_logger().info(f'not retuned ({decision.reason}): {decision.message}')
            return
        parameters = [Parameter(names[0], Parameter.Type.DOUBLE, float(decision.omega_n))]
        if self._values['retune_zeta']:
            parameters.append(Parameter(names[1], Parameter.Type.DOUBLE, float(decision.zeta)))
        request = self._target.set_parameters_atomically(parameters)
        request.add_done_callback(lambda f: self._on_set(f, decision))

    def _on_set(self, future, decision) -> None:
        self._retune_in_flight = False
        target = self._target_label().replace(',', '')
        try:
            result = future.result().result
        except Exception as error:
            self._counts['target_errors'] += 1
            self.get_logger().error(f'retune of {target} failed: {error!r}')
            return
        if result.successful:
            self._policy.applied(time.monotonic())
            self._counts['retunes'] += 1
            if decision.clipped:
                self._counts['retunes_clipped'] += 1
            self.get_logger().info(f'retuned {target}: {decision.message}')
        else:
            self._counts['refused'] += 1
            self.get_logger().warning(f'{target} refused the retune ({decision.message}): '
                                      f'{result.reason}')

    # ----------------------------------------------------------------------------------------
    # A table schedule of the target (target.schedule).

    def _read_schedule_source(self) -> None:
        """Read where the schedule's variable comes from (the target's parameters), once."""
        now = time.monotonic()
        if self._schedule_reading or now - self._schedule_read_s < SCHEDULE_READ_PERIOD_S or \
                not self._target.services_are_ready():
            return
        self._schedule_read_s, self._schedule_reading = now, True
        names = [f'{self._schedule}.{field}' for field in _SCHEDULE_SOURCE]
        self._target.get_parameters(names).add_done_callback(
            lambda f: self._on_schedule_source(f, names))

    def _on_schedule_source(self, future, names) -> None:
        self._schedule_reading = False
        try:
            values = [parameter_value_to_python(v) for v in future.result().values]
        except Exception as error:
            self._warn('schedule', f'cannot read {names} of {self._values["target_node"]}: '
                                   f'{error!r}; trying again')
            return
        if len(values) != len(names) or any(value is None for value in values):
            self._warn('schedule', f'{self._values["target_node"]} has no schedule '
                                   f'{self._schedule!r} ({", ".join(names)} not all declared); '
                                   'no table update until it has')
            return
        source = dict(zip(_SCHEDULE_SOURCE, values))
        if source['type'] not in MESSAGE_TYPES:
            self._warn('schedule', f'schedule {self._schedule}: variable type '
                                   f'{source["type"]!r} is not one of {", ".join(MESSAGE_TYPES)}')
            return
        source['topic'] = self._variable_topic(str(source['topic']))
        self._variable.timeout_s = float(source['timeout_s'])
        self._variable_sub = self.create_subscription(
            MESSAGE_TYPES[source['type']], source['topic'],
            lambda msg: self._on_variable(msg, source), 10)
        self._schedule_source = source
        self.get_logger().info(f'schedule {self._schedule}: the variable comes from '
                               f'{source["topic"]} ({source["type"]}); timeout '
                               f'{source["timeout_s"]:g} s')

    def _variable_topic(self, topic: str) -> str:
        """Return the target's variable topic as the target resolves it (its namespace)."""
        if topic.startswith('/'):
            return topic
        target = self._values['target_node']
        if not target.startswith('/'):
            target = self.get_namespace().rstrip('/') + '/' + target
        namespace = target.rpartition('/')[0]
        if topic.startswith('~'):
            return target + topic[1:]
        return f'{namespace}/{topic}'

    def _on_variable(self, msg, source) -> None:
        try:
            value = read_variable(source['type'], msg, source['joint'], int(source['index']))
            if not math.isfinite(value):
                raise ValueError(f'{value!r} is not finite')
        except ValueError as error:
            self._dropped['variable'] += 1
            self._warn('variable', f'dropped a variable message of schedule {self._schedule}: '
                                   f'{error} ({self._dropped["variable"]} so far)')
            return
        self._variable.received(value, time.monotonic())

    def _consider_schedule(self, mode, variable) -> None:
        """Put ``mode`` into the target's table at the window's variable (guarded)."""
        if self._skipped(mode):
            return
        if self._schedule_source is None:
            self._counts['skipped_no_variable'] += 1
            self.get_logger().info(f'schedule {self._schedule} not updated: where its variable '
                                   f'comes from is not read from {self._values["target_node"]} '
                                   'yet')
            return
        if variable.reason:
            self._counts[f'skipped_{variable.reason}'] += 1
            self.get_logger().info(f'schedule {self._schedule} not updated '
                                   f'({variable.reason}): {variable.message}')
            return
        if not self._target_ready():
            return
        self._retune_in_flight = True
        names = [f'{self._schedule}.{field}' for field in _SCHEDULE_TABLE]
        self._target.get_parameters(names).add_done_callback(
            lambda f: self._decide_schedule(f, mode, variable.value, names))

    def _decide_schedule(self, future, mode, at: float, names) -> None:
        """Got the target's table: decide (RetunePolicy, against its value at ``at``), set."""
        values = self._target_values(future, _SCHEDULE_TABLE, names)
        if values is None:
            return
        name = self._schedule
        if values['law'] != 'table':
            self._target_error(f'schedule {name} has law {values["law"]}, not table: no table '
                               'to put the mode into')
            return
        x, omega_n, zeta = (list(values[f'table.{k}'] or ()) for k in ('x', 'omega_n', 'zeta'))
        try:
            current = Schedule('table', x=x, omega_n=omega_n, zeta=zeta).evaluate(at)
        except ScheduleError as error:
            self._target_error(f'schedule {name}: {error}')
            return
        scheduled_zeta = current.zeta is not None
        new_zeta = float(min(max(mode.zeta, 0.0), 0.99))
        decision = self._policy.decide(mode, current.omega_n,
                                       current.zeta if scheduled_zeta else new_zeta,
                                       time.monotonic())
        where = f'schedule {name} at {at:g}'
        if not decision.retune:
            self._retune_in_flight = False
            self._counts[f'skipped_{decision.reason}'] += 1
            self.get_logger().info(f'not retuned ({decision.reason}, {where}): '
                                   f'{decision.message}')
            return
        x, omega_n, zeta, replaced = table_with(
            x, omega_n, zeta, at, decision.omega_n,
            decision.zeta if self._values['retune_zeta'] else None,
            self._values['target.variable_tolerance'])
        change = (f'breakpoint {x[replaced]:g} replaced' if replaced is not None
                  else f'breakpoint {at:g} added')
        decision = decision._replace(message=f'at {at:g} ({change}): {decision.message}')
        parameters = [Parameter(f'{name}.table.x', Parameter.Type.DOUBLE_ARRAY, x),
                      Parameter(f'{name}.table.omega_n', Parameter.Type.DOUBLE_ARRAY, omega_n)]
        if scheduled_zeta:
            parameters.append(Parameter(f'{name}.table.zeta', Parameter.Type.DOUBLE_ARRAY, zeta))
        request = self._target.set_parameters_atomically(parameters)
        request.add_done_callback(lambda f: self._on_set(f, decision))

    # ----------------------------------------------------------------------------------------
    # Diagnostics.

    def _publish_diagnostics(self) -> None:
        values = {'apply': str(self._values['apply']).lower(),
                  'target_node': self._values['target_node'],
                  'windows': str(self._counts['windows']),
                  'retunes': str(self._counts['retunes']),
                  'retunes_clipped': str(self._counts['retunes_clipped']),
                  'refused': str(self._counts['refused']),
                  'no_mode': str(self._counts['no_mode']),
                  'target_unavailable': str(self._counts['target_unavailable']),
                  'target_errors': str(self._counts['target_errors']),
                  'identification_errors': str(self._counts['identification_errors']),
                  'windows_skipped_busy': str(self._counts['windows_skipped_busy']),
                  'dropped_measurements': str(self._dropped['measurement']),
                  'dropped_commands': str(self._dropped['command'])}
        values.update({f'skipped_{reason}': str(self._counts[f'skipped_{reason}'])
                       for reason in REASONS + VARIABLE_REASONS})
        if self._schedule:
            values['schedule'] = self._schedule
            values['variable'] = '' if self._variable.latest is None \
                else repr(self._variable.latest)
            values['dropped_variables'] = str(self._dropped['variable'])
        for index, (axis, mode) in enumerate(self._last_modes):
            values[f'mode{index}'] = (f'axis {self._axes[axis]} f={mode.frequency_hz!r} Hz '
                                      f'zeta={mode.zeta!r} conf={mode.confidence:.3f}')
        level = DiagnosticStatus.WARN if self._counts['refused'] or \
            self._counts['target_unavailable'] else DiagnosticStatus.OK
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [DiagnosticStatus(
            level=level, name=f'{self.get_name()}: identifier', message=self._last_message,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])]
        self._diagnostics_pub.publish(array)

    @property
    def counts(self) -> Counter:
        """Return the counters (windows, retunes, refusals, skips by reason...)."""
        return self._counts

    def destroy_node(self) -> None:
        """Stop the worker thread, then destroy the node."""
        self._worker.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()


def main(args=None) -> int:
    """Run the node until SIGINT/SIGTERM (any number: exit 0: identifier_main); 1: bad params."""
    # On SingleThreadedExecutor, not the shaper's default: spun by rclpy 7.1's EventsExecutor
    # the node ended at start-up with 'SystemError: null argument to internal routine' out of
    # spin_once (the adaptive demo, apply true; docs/benchmarks.md). It runs at the
    # measurement's rate (100 Hz in the shipped configuration), not at the servo rate.
    return run_node('peis_identifier', IdentifierNode,
                    lambda node: spin(node, IDENTIFIER_EXECUTOR), args)


if __name__ == '__main__':
    sys.exit(main())
