"""
The peis_shaper node: shapes setpoint streams live with the node's input shaper.

Every channel subscribes to a setpoint topic (``<name>`` unless ``<name>.input_topic`` says
otherwise) and publishes the shaped setpoints on ``<name>_shaped``. The node only translates:
messages to vectors (:mod:`peis_ros.channels`), parameters to a shaper design
(:mod:`peis_ros.params`), and samples to :class:`peis_ros.streaming.StreamingShaper` steps.

Run it with ``ros2 run peis_ros peis_shaper --ros-args --params-file config/peis_shaper.yaml``
or ``python -m peis_ros.shaper_node --ros-args ...``; see docs/node.md for the parameters.
"""

from collections import Counter, deque, OrderedDict
import gc
import math
import sys
import threading
import time
from typing import Dict, List, Optional, Union

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.channels import Codec, DROP_REASONS, InputRejected, make_codec
from peis_ros.compat import guard_clock_subscription
from peis_ros.compat import new_single_threaded_executor, ServiceNode, spin_events_once
from peis_ros.design_worker import DesignWorker
from peis_ros.discrete import min_sample_rate
from peis_ros.params import build_shaper, channel_parameters, check_channel_name, check_value
from peis_ros.params import ConfigError, EXECUTORS, NODE_PARAMETERS, OUTPUT_PARAMETERS
from peis_ros.params import ParameterSpec, type_word_of
from peis_ros.params import realize, SHAPER_PARAMETERS, ShaperConfig, ShaperDesign
from peis_ros.streaming import StreamingShaper
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

__all__ = ['ShaperNode', 'main', 'ConfigError']

# Message mode: warn when the measured arrival rate is off rate_hz by more than this fraction.
RATE_TOLERANCE = 0.2
# Message mode: arrivals the rate is measured over (and the fewest before judging it).
RATE_WINDOW = 50
RATE_MIN_SAMPLES = 10
# Message mode: the arrival rate is computed every this many messages.
RATE_CHECK_EVERY = 10
# Message mode: a gap longer than this many periods while the output is settled is a pause
# between moves, not a rate error (nothing was pending): the rate is measured afresh after it.
PAUSE_PERIODS = 10
# Timer mode: a tick later than this fraction of a period counts as a timer overrun.
OVERRUN_FRACTION = 0.5
# Seconds between repeats of the same warning.
WARN_THROTTLE_S = 5.0
DIAGNOSTICS_PERIOD_S = 1.0
# Seconds between two 'now shaping with' lines (the active shaper is always on /diagnostics
# and ~/impulse_train).
RETUNE_LOG_PERIOD_S = 1.0
# Shaper designs (and refusals) kept for retunes back to earlier values.
DESIGN_CACHE_SIZE = 32
# Most memory the streams' input histories may take (a StreamingShaper keeps 2 (span + 1)
# float64 rows per shaped value): a slow mode at a high rate (omega_n=1e-3 rad/s is a
# 6283 s period) would otherwise make the node allocate gigabytes.
MAX_HISTORY_BYTES = 256 * 2 ** 20
# The parameter services run in their own thread: how long (s) it may hold the GIL while the
# samples wait for it (CPython's default, 5 ms, is five ticks at 1 kHz).
SWITCH_INTERVAL_S = 2e-4
# Seconds destroy_node waits for the parameter thread to end.
PARAMETER_THREAD_JOIN_S = 2.0
# use_sim_time: a forward jump of the node clock by more than this (s) is counted as a jump.
CLOCK_JUMP_FORWARD_S = 1.0

_SHAPER_NAMES = frozenset(spec.name for spec in SHAPER_PARAMETERS)
_WRITABLE = {spec.name: spec for spec in SHAPER_PARAMETERS + OUTPUT_PARAMETERS}


def _format(value) -> str:
    """Return a parameter value as a user would write it in YAML."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_format(v) for v in value) + ']'
    return str(value)


def _history_bytes(span: int, values: int) -> int:
    """Return the bytes of StreamingShaper histories of ``span`` for ``values`` values."""
    return 16 * (span + 1) * values


def table_message(rows: Dict[str, np.ndarray], column_label: str) -> Float64MultiArray:
    """
    Return equal-length rows as a row-major Float64MultiArray with a labelled layout.

    ``dim[0]`` is the rows (its label the row names joined by commas, e.g.
    ``'time_s,amplitude'``), ``dim[1]`` the columns (``column_label``).
    """
    names = list(rows)
    data = np.vstack([np.asarray(rows[name], dtype=np.float64) for name in names])
    columns = data.shape[1]
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=','.join(names), size=len(names), stride=data.size),
        MultiArrayDimension(label=column_label, size=columns, stride=columns),
    ]
    msg.data = data.ravel().tolist()
    return msg


class _Channel:
    """One shaped setpoint stream: its codec, topics, streaming shaper and counters."""

    def __init__(self, name: str, codec: Codec):
        self.name = name
        self.codec = codec
        self.subscription = None
        self.publisher = None
        # Created by the first accepted input, at rest at its value.
        self.stream: Optional[StreamingShaper] = None
        self.latest: Optional[np.ndarray] = None
        self.last_output: Optional[np.ndarray] = None
        self.received = 0
        self.published = 0
        self.dropped: Counter = Counter()
        self.dropped_at_last_report = 0
        # Message mode: receive times (ns, node clock) of the latest messages.
        self.arrivals: deque = deque(maxlen=RATE_WINDOW)
        self.arrival_rate_hz = math.nan
        # Publishers matched on the input topic: now, and ever (restarts count again).
        self.publishers = 0
        self.publishers_seen = 0
        # Timer mode: time (ns, the ticks' clock: steady, or simulated) of the last accepted
        # input, None to restart the count at the next tick; whether input_timeout_s has
        # zeroed the (velocity) input.
        self.last_input_ns: Optional[int] = None
        self.timed_out = False
        self.input_timeouts = 0

    @property
    def dropped_total(self) -> int:
        """Return the number of input messages dropped so far."""
        return sum(self.dropped.values())


class ShaperNode(Node):
    """
    Shape one or more setpoint streams with one input shaper, retunable at run time.

    Parameters are declared with descriptors (``ros2 param describe``); the shaper parameters
    are writable: a change is checked by designing and discretizing the new shaper and swapped
    in bumplessly, or rejected with the reason and nothing changed.

    Raises
    ------
    ConfigError
        When a parameter value (from YAML or the command line) is unusable; the node is
        destroyed and the message names the value and why.

    """

    def __init__(self, node_name: str = 'peis_shaper', **kwargs):
        # The parameter services are served from the node's own thread (see _ParameterHost).
        kwargs['start_parameter_services'] = False
        super().__init__(node_name, **kwargs)
        self._parameter_host = None
        # Designs after start-up run in a worker process (the start-up one runs here: there
        # is no loop to stall yet).
        self._worker: Optional[DesignWorker] = None
        try:
            self._setup()
        except ConfigError:
            self.destroy_node()
            raise
        try:
            self._worker = DesignWorker()
            self._worker.start()
            self._parameter_host = _ParameterHost(self)
        except BaseException:  # e.g. a signal shut the context down meanwhile
            self.destroy_node()
            raise
        self.get_logger().info(
            f'shaping {", ".join(self._describe_channel(c) for c in self._channels)} with '
            f'{self._describe_design(self._design)} at {self._rate_hz:g} Hz, mode {self._mode}')

    def destroy_node(self) -> None:
        """Stop the design worker and the parameter thread, then destroy the node."""
        if self._worker is not None:
            self._worker.close()  # first: a design in progress ends with it
        if self._parameter_host is not None:
            self._parameter_host.close()
            self._parameter_host = None
        super().destroy_node()

    # ----------------------------------------------------------------------------------------
    # Start-up.

    def _setup(self) -> None:
        values = {spec.name: self._declare(spec) for spec in NODE_PARAMETERS}
        self._rate_hz = float(values['rate_hz'])
        self._sample_period = 1.0 / self._rate_hz
        self._period_ns = round(1e9 * self._sample_period)
        self._mode = values['mode']
        self.executor_name = values['executor']
        self._publish_when_settled = bool(values['publish_when_settled'])
        self._input_timeout_ns = round(1e9 * float(values['input_timeout_s']))
        # Held while the streams are stepped or their shaper swapped: the parameter services
        # (and the designs they start) run in their own thread.
        self._lock = threading.Lock()
        self._designs: 'OrderedDict[ShaperConfig, Union[ShaperDesign, str]]' = OrderedDict()
        self._retune_started = None
        self._longest_retune_s = 0.0
        self._longest_sample_s = 0.0
        self._clock_jumps = 0
        self._warned: Dict[tuple, float] = {}
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        try:
            self._design = self._design_for(ShaperConfig.from_mapping(values))
        except ConfigError as error:
            summary = ShaperConfig.from_mapping(values).summary()
            raise ConfigError(f'cannot build the configured shaper ({summary}, rate_hz='
                              f'{self._rate_hz:g}): {error}') from None
        self._pending_design: Optional[ShaperDesign] = None

        channel_names = list(values['channels'])
        if not channel_names:
            raise ConfigError('channels=[]: name at least one channel')
        if len(set(channel_names)) != len(channel_names):
            raise ConfigError(f'channels={_format(channel_names)} names a channel twice')
        qos = QoSProfile(
            depth=int(values['qos_depth']), history=HistoryPolicy.KEEP_LAST,
            reliability=(ReliabilityPolicy.RELIABLE if values['qos_reliability'] == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT))
        self._channels: List[_Channel] = []
        for name in channel_names:
            self._channels.append(self._make_channel(name, int(values['max_axes']), qos))
        self._stamped = any(channel.codec.stamped for channel in self._channels)
        try:
            self._check_history(self._design)
        except ConfigError as error:
            raise ConfigError(f'cannot run the configured shaper ({self._design.config.summary()}'
                              f'): {error}') from None

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        # Without rclpy's default QoS-event handlers (they only log incompatible QoS): the
        # single-threaded executor walks every handler on every wake-up, so each costs the
        # loop a few microseconds per sample. The channels keep theirs.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._train_publisher = self.create_publisher(
            Float64MultiArray, '~/impulse_train', latched, event_callbacks=quiet)
        self._taps_publisher = self.create_publisher(
            Float64MultiArray, '~/discrete_taps', latched, event_callbacks=quiet)
        self._diagnostics_publisher = self.create_publisher(
            DiagnosticArray, '/diagnostics', 10, event_callbacks=quiet)

        self._timer_overruns = 0
        self._ticks = 0
        self._missed_ticks = 0
        self._last_tick_ns = None
        # Missed ticks are periods of the timer's grid without a tick (rcl skips the periods
        # a late timer missed): the slots since the grid's first tick minus the ticks since.
        self._grid_origin_ns = None
        self._grid_ticks = 0
        self._missed_before_grid = 0
        self._tick_timer = None
        # On simulated time the ticks follow /clock. Otherwise they run on the steady clock,
        # so a step of the system clock (NTP, a manual date) neither stalls nor bursts them;
        # stamps are the node clock's time either way.
        self._tick_clock = self.get_clock() if self._use_sim_time else \
            Clock(clock_type=ClockType.STEADY_TIME)
        if self._mode == 'timer':
            self._tick_timer = self.create_timer(self._sample_period, self._on_tick,
                                                 clock=self._tick_clock)
        # Diagnostics at 1 Hz of wall time, also while a simulation is paused.
        self._diagnostics_timer = self.create_timer(
            DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._clock_rejected = 0
        self._guard_clock_topic()
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(seconds=CLOCK_JUMP_FORWARD_S),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_clock_jump)

        # Registered last: the declarations above are checked by _setup itself.
        self.add_pre_set_parameters_callback(self._convert_parameters)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._publish_shaper()

    def _declare(self, spec: ParameterSpec):
        """Declare ``spec``; return its value, or raise ConfigError naming the bad value."""
        default = spec.default if spec.default is not None else Parameter.Type(
            spec.parameter_type)
        try:
            value = self.declare_parameter(spec.name, default, spec.descriptor()).value
        except (InvalidParameterTypeException, InvalidParameterValueException):
            value = self._declare_given_value(spec)
        if value is not None:
            try:
                check_value(spec, value)
            except ConfigError as error:
                raise ConfigError(f'{error} ({spec.description})') from None
        return value

    def _declare_given_value(self, spec: ParameterSpec):
        """
        Declare ``spec`` whose given value failed the descriptor; convert it or explain.

        The given value is read through a dynamically typed declaration (the only public way
        to see an override rclpy refused). An integer for a double parameter, the commonest
        slip (``zeta: 0``), is taken as that double.
        """
        probe = self.declare_parameter(spec.name, None, ParameterDescriptor(dynamic_typing=True))
        given, given_type = probe.value, probe.type_.value
        self.undeclare_parameter(spec.name)
        expected = spec.parameter_type
        if given_type == ParameterType.PARAMETER_INTEGER and \
                expected == ParameterType.PARAMETER_DOUBLE:
            value = float(given)
            self.get_logger().info(f'{spec.name}: integer {given} read as {value!r}')
        elif given_type != expected:
            hint = ''
            if given_type == ParameterType.PARAMETER_DOUBLE and \
                    expected == ParameterType.PARAMETER_INTEGER and float(given).is_integer():
                hint = f' (write {int(given)})'
            raise ConfigError(
                f'{spec.name}={_format(given)} is {type_word_of(given_type)}; it must be '
                f'{spec.type_word()}{hint}: {spec.description}')
        else:
            value = given
        try:
            return self.declare_parameter(spec.name, value, spec.descriptor(),
                                          ignore_override=True).value
        except InvalidParameterValueException:
            raise ConfigError(
                f'{spec.name}={_format(value)} is outside [{spec.minimum:g}, {spec.maximum:g}]: '
                f'{spec.description}') from None

    def _make_channel(self, name: str, max_axes: int, qos: QoSProfile) -> _Channel:
        check_channel_name(name)
        values = {spec.name.split('.', 1)[1]: self._declare(spec)
                  for spec in channel_parameters(name, max_axes)}
        try:
            codec = make_codec(values['type'], axes=int(values['axes']), max_axes=max_axes,
                               joints=tuple(values['joints'] or ()))
        except ValueError as error:
            raise ConfigError(f'channel {name!r}: {error}') from None
        channel = _Channel(name, codec)
        events = SubscriptionEventCallbacks(
            matched=lambda info, channel=channel: self._on_matched(channel, info))
        try:
            channel.publisher = self.create_publisher(
                codec.message_type, values['output_topic'], qos)
            channel.subscription = self.create_subscription(
                codec.message_type, values['input_topic'],
                lambda msg, channel=channel: self._on_input(channel, msg), qos,
                event_callbacks=events)
        except Exception as error:  # rclpy raises several types for invalid topic names.
            raise ConfigError(
                f'channel {name!r}: input_topic={values["input_topic"]!r} or output_topic='
                f'{values["output_topic"]!r} is not a valid topic name: {error}') from None
        return channel

    @staticmethod
    def _describe_channel(channel: _Channel) -> str:
        return (f'{channel.name} ({channel.codec.type_name}: {channel.subscription.topic_name}'
                f' -> {channel.publisher.topic_name})')

    @staticmethod
    def _describe_design(design: ShaperDesign) -> str:
        if not design.config.enabled:
            return f'shaping disabled (bypass; configured {design.train.name})'
        train = design.train
        extra = ''.join(f', {key}={train.design[key]:.6g}' for key in ('eps', 'delta')
                        if key in train.design)
        return (f'{train.name} ({len(train)} impulses over {train.duration:.6g} s{extra}; '
                f'{len(design.discrete)} taps)')

    # ----------------------------------------------------------------------------------------
    # Parameters at run time.

    def _convert_parameters(self, parameters: List[Parameter]) -> List[Parameter]:
        """Take an integer sent to a double parameter (``ros2 param set ... zeta 0``) as double."""
        self._retune_started = time.perf_counter()
        converted = []
        for parameter in parameters:
            if parameter.type_ == Parameter.Type.INTEGER and self.has_parameter(parameter.name) \
                    and self.describe_parameter(parameter.name).type == \
                    ParameterType.PARAMETER_DOUBLE:
                parameter = Parameter(parameter.name, Parameter.Type.DOUBLE,
                                      float(parameter.value))
            converted.append(parameter)
        return converted

    def _check_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """Check a change by building the shaper it gives; keep it for _apply_parameters."""
        self._pending_design = None
        try:
            return self._check_changes(parameters)
        except Exception as error:  # a bug: refuse with it rather than end the service
            self._pending_design = None
            return SetParametersResult(
                successful=False, reason=f'internal error while checking the change: {error!r}'
                                         '; nothing changed')
        finally:
            self._note_retune_time()

    def _check_changes(self, parameters: List[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'use_sim_time' and \
                    bool(parameter.value) != self._use_sim_time:
                return SetParametersResult(
                    successful=False,
                    reason='use_sim_time is read at start-up (it picks the clock the ticks run '
                           'on); restart the node with -p use_sim_time:=true to change it')
        changes = {p.name: p.value for p in parameters if p.name in _WRITABLE}
        if not changes:
            return SetParametersResult(successful=True)
        shaper_changes = {n: v for n, v in changes.items() if n in _SHAPER_NAMES}
        if shaper_changes:
            current = self._design.config
            config = current._replace(**shaper_changes)
            try:
                design = self._design_for(config)
                self._check_history(design)
            except ConfigError as error:
                asked = ', '.join(f'{n}={_format(v)}' for n, v in shaper_changes.items())
                reason = str(error)
                if not reason.startswith(asked):
                    reason = f'{asked}: {reason}'
                return SetParametersResult(
                    successful=False,
                    reason=f'{reason}. Not applied; the node keeps running {current.summary()}'
                           f' at rate_hz={self._rate_hz:g}')
            self._pending_design = design
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: List[Parameter]) -> None:
        """Apply a checked change: swap the shaper in bumplessly, before the next sample."""
        for parameter in parameters:
            if parameter.name == 'publish_when_settled':
                self._publish_when_settled = bool(parameter.value)
            elif parameter.name == 'input_timeout_s':
                self._input_timeout_ns = round(1e9 * float(parameter.value))
        design, self._pending_design = self._pending_design, None
        if design is None:
            return
        active = design.active_discrete
        with self._lock:
            self._design = design
            for channel in self._channels:
                if channel.stream is not None:
                    channel.stream.set_shaper(active)
        self._publish_shaper()
        self._log('info', ('retune',), lambda: f'now shaping with '
                                               f'{self._describe_design(design)}',
                  RETUNE_LOG_PERIOD_S)
        self._note_retune_time()

    def _design_for(self, config: ShaperConfig) -> ShaperDesign:
        """
        Return the design of ``config``, from the cache when it was designed before.

        Refusals are cached too (a design that fails takes the longest). ``enabled`` does not
        change the design, so switching the bypass never designs anything.
        """
        key = config._replace(enabled=True)
        cached = self._designs.get(key)
        if cached is None:
            try:
                cached = self._build(key)
            except ConfigError as error:
                cached = str(error)
            self._designs[key] = cached
            while len(self._designs) > DESIGN_CACHE_SIZE:
                self._designs.popitem(last=False)
        else:
            self._designs.move_to_end(key)
        if isinstance(cached, str):
            raise ConfigError(cached)
        return cached._replace(config=config)

    def _build(self, config: ShaperConfig) -> ShaperDesign:
        """Design ``config`` in the worker process if there is one, else here."""
        if self._worker is not None:
            train = self._worker.design(config)
            if train is not None:
                return realize(config, train, self._sample_period)
        return build_shaper(config, self._sample_period)

    @staticmethod
    def _channel_values(channel: _Channel) -> int:
        """Return how many values the channel shapes (1 while nothing fixed it yet)."""
        if channel.stream is not None:
            return channel.stream.n_axes
        return channel.codec.size or 1

    def _check_history(self, design: ShaperDesign) -> None:
        """Raise ConfigError if the streams' histories at ``design``'s span are too large."""
        span = design.active_discrete.span
        values = sum(self._channel_values(c) for c in self._channels)
        need = _history_bytes(span, values)
        if need > MAX_HISTORY_BYTES:
            raise ConfigError(
                f'the shaper spans {span} samples ({span * self._sample_period:.6g} s at '
                f'rate_hz={self._rate_hz:g}): the history of the {values} values shaped would '
                f'take {need / 2 ** 20:.0f} MiB, more than {MAX_HISTORY_BYTES / 2 ** 20:.0f} '
                'MiB (a mode this slow needs a lower rate_hz)')

    def _note_retune_time(self) -> None:
        if self._retune_started is not None:
            self._longest_retune_s = max(self._longest_retune_s,
                                         time.perf_counter() - self._retune_started)

    # ----------------------------------------------------------------------------------------
    # Samples.

    def _on_input(self, channel: _Channel, msg) -> None:
        started = time.perf_counter()
        with self._lock:
            self._take_input(channel, msg)
        if self._mode == 'message':
            self._longest_sample_s = max(self._longest_sample_s, time.perf_counter() - started)

    def _take_input(self, channel: _Channel, msg) -> None:
        try:
            values = channel.codec.decode(msg)
        except InputRejected as rejected:
            reason, detail = rejected.reason, rejected.detail
            channel.dropped[reason] += 1
            self._warn(
                ('dropped', channel.name),
                lambda: f'channel {channel.name}: dropped a message on '
                        f'{channel.subscription.topic_name} ({reason}: {detail}); '
                        f'{channel.dropped_total} dropped so far')
            return
        if channel.stream is None:
            others = sum(self._channel_values(c) for c in self._channels if c is not channel)
            span = self._design.active_discrete.span
            need = _history_bytes(span, values.size + others)
            if need > MAX_HISTORY_BYTES:
                channel.dropped['too_large'] += 1
                self._warn(('history', channel.name), lambda: (
                    f'channel {channel.name}: dropped a message of {values.size} values: the '
                    f"history at the shaper's span of {span} samples would take "
                    f'{need / 2 ** 20:.0f} MiB, more than {MAX_HISTORY_BYTES / 2 ** 20:.0f} MiB'))
                return
        channel.received += 1
        channel.latest = values
        if channel.stream is None:
            # At rest at the first input: never command a move towards zero at start-up.
            channel.stream = StreamingShaper(
                self._design.active_discrete, self._sample_period, n_axes=values.size,
                initial=values)
        if self._mode == 'timer':
            channel.last_input_ns = self._now_ns()
            channel.timed_out = False
        else:
            self._measure_arrival(channel, self._now_ns())
            self._step(channel, self._stamp() if channel.codec.stamped else None,
                       publish_always=True)

    def _now_ns(self) -> int:
        """Return the time (ns) intervals are measured in: node clock on sim time, else steady."""
        if self._use_sim_time:
            return self.get_clock().now().nanoseconds
        return time.monotonic_ns()

    def _stamp(self) -> TimeMsg:
        """Return the node clock's time as a stamp (its ROS time is the system time)."""
        if self._use_sim_time:
            return self.get_clock().now().to_msg()
        now = time.time_ns()  # what rcl's ROS time reads without a time override
        return TimeMsg(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)

    def _measure_arrival(self, channel: _Channel, now_ns: int) -> None:
        if channel.arrivals and channel.stream.settled and \
                (now_ns - channel.arrivals[-1]) * 1e-9 > PAUSE_PERIODS * self._sample_period:
            channel.arrivals.clear()
        channel.arrivals.append(now_ns)
        if len(channel.arrivals) < RATE_MIN_SAMPLES or channel.received % RATE_CHECK_EVERY:
            return
        span_s = (channel.arrivals[-1] - channel.arrivals[0]) * 1e-9
        if span_s <= 0.0:
            return
        channel.arrival_rate_hz = (len(channel.arrivals) - 1) / span_s
        if abs(channel.arrival_rate_hz / self._rate_hz - 1.0) > RATE_TOLERANCE:
            self._warn(
                ('rate', channel.name),
                lambda: f'channel {channel.name}: messages arrive at '
                        f'{channel.arrival_rate_hz:.4g} Hz, more than {RATE_TOLERANCE:.0%} off '
                        f'rate_hz={self._rate_hz:g}; mode message takes every message as one '
                        "sample at 1/rate_hz, so the shaper's delays are scaled by the "
                        "mismatch: set rate_hz to the publisher's rate or use mode timer")

    def _on_tick(self) -> None:
        started = time.perf_counter()
        with self._lock:
            tick_ns = self._now_ns()
            self._ticks += 1
            if self._last_tick_ns is not None:
                elapsed_ns = tick_ns - self._last_tick_ns
                if elapsed_ns > (1.0 + OVERRUN_FRACTION) * self._period_ns:
                    self._timer_overruns += 1
            self._last_tick_ns = tick_ns
            if self._grid_origin_ns is None:
                self._grid_origin_ns, self._grid_ticks = tick_ns, 0
            else:
                self._grid_ticks += 1
                slots = round((tick_ns - self._grid_origin_ns) / self._period_ns)
                self._missed_ticks = self._missed_before_grid + max(slots - self._grid_ticks, 0)
            stamp = self._stamp() if self._stamped else None
            for channel in self._channels:
                if channel.stream is not None:
                    if channel.codec.velocity and not channel.timed_out:
                        self._check_input_timeout(channel, tick_ns)
                    self._step(channel, stamp, publish_always=self._publish_when_settled)
        self._longest_sample_s = max(self._longest_sample_s, time.perf_counter() - started)

    def _check_input_timeout(self, channel: _Channel, tick_ns: int) -> None:
        """Bring a velocity input to zero (shaped) when its source went quiet too long."""
        if channel.last_input_ns is None:
            channel.last_input_ns = tick_ns  # restart the count (after a clock jump)
            return
        timeout_ns = self._input_timeout_ns
        if not timeout_ns or tick_ns - channel.last_input_ns <= timeout_ns:
            return
        channel.timed_out = True
        channel.input_timeouts += 1
        if not channel.latest.any():
            return
        channel.latest = np.zeros_like(channel.latest)
        self._warn(('timeout', channel.name), lambda: (
            f'channel {channel.name}: no input on {channel.subscription.topic_name} for '
            f'{(tick_ns - channel.last_input_ns) * 1e-9:.3g} s (input_timeout_s='
            f'{self._input_timeout_ns * 1e-9:g}): bringing the velocity to zero'))

    def _guard_clock_topic(self) -> None:
        """
        Drop /clock messages rclpy cannot take (a negative time) instead of dying of them.

        rclpy's TimeSource turns every /clock message into a Time, which raises for a
        negative one, out of the executor, ending the node; the subscription's callback is
        wrapped so such a message is counted (``clock_rejected``) and ignored.
        """
        def reject(msg) -> bool:
            if msg.clock.sec >= 0:
                return False
            self._clock_rejected += 1
            self._warn(('clock_rejected',), lambda: (
                f'ignored /clock at {msg.clock.sec} s {msg.clock.nanosec} ns: a negative '
                f'time ({self._clock_rejected} so far)'))
            return True
        guard_clock_subscription(self, reject)

    def _on_clock_jump(self, jump: TimeJump) -> None:
        """
        Forget what depended on the node clock's continuity when it jumps (simulated time).

        The streams keep their state (a sample is a sample, whatever its time): the output
        goes on from where it was, one shaper step per tick. Tick intervals are measured
        afresh (a jump is not a missed tick), message-mode arrival rates too, and the next
        stamp of each stamped input is judged afresh.
        """
        if self.get_clock().now().nanoseconds == jump.delta.nanoseconds:
            return  # the first /clock message: time starts, it does not jump
        with self._lock:
            self._clock_jumps += 1
            self._last_tick_ns = None
            self._grid_origin_ns = None
            self._missed_before_grid = self._missed_ticks
            for channel in self._channels:
                channel.arrivals.clear()
                channel.codec.forget_stamps()
                channel.last_input_ns = None
        self._warn(('clock',), lambda: f'the node clock jumped by '
                                       f'{jump.delta.nanoseconds * 1e-9:+.9g} s; shaping goes '
                                       'on from the current output')

    def _warn(self, key, message) -> None:
        """Log ``message()`` as a warning unless ``key`` was logged in WARN_THROTTLE_S."""
        self._log('warn', key, message, WARN_THROTTLE_S)

    def _log(self, level: str, key, message, period_s: float) -> None:
        """
        Log ``message()`` at ``level`` unless the same ``key`` was logged in ``period_s``.

        Throttled here, not by rclpy: rclpy's logger inspects the caller's frame and source
        file on every call, throttled or not (631 us, bench/bench_callbacks.py), which a
        stream of bad messages would pay per message, and retunes in the parameter thread
        while the samples wait for the GIL.
        """
        now = time.monotonic()
        last = self._warned.get(key)
        if last is not None and now - last < period_s:
            return
        self._warned[key] = now
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if level == 'info':
            self.get_logger().info(message())
        else:
            self.get_logger().warn(message())

    def _on_matched(self, channel: _Channel, info) -> None:
        """Count publishers on a channel's input; a new one's stamps are judged afresh."""
        with self._lock:
            channel.publishers = info.current_count
            channel.publishers_seen = info.total_count
            if info.current_count_change > 0:
                channel.codec.forget_stamps()

    def _step(self, channel: _Channel, stamp, publish_always: bool) -> None:
        output = channel.stream.step(channel.latest)
        if not publish_always:
            moving = (channel.last_output is None or not channel.stream.settled
                      or not np.array_equal(output, channel.last_output))
            if not moving:
                channel.last_output = output
                return
        channel.last_output = output
        channel.publisher.publish(channel.codec.encode(output, stamp))
        channel.published += 1

    # ----------------------------------------------------------------------------------------
    # Reporting.

    def _publish_shaper(self) -> None:
        train = self._design.active_train
        discrete = self._design.active_discrete
        self._train_publisher.publish(table_message(
            {'time_s': train.times, 'amplitude': train.amplitudes}, 'impulse'))
        delays = np.asarray(discrete.delays, dtype=np.float64)
        self._taps_publisher.publish(table_message(
            {'delay_samples': delays, 'time_s': delays * discrete.sample_period,
             'weight': discrete.weights}, 'tap'))

    def _publish_diagnostics(self) -> None:
        stamp = self.get_clock().now().to_msg()
        array = DiagnosticArray()
        array.header.stamp = stamp
        array.status = [self._shaper_status()] + [self._channel_status(c)
                                                  for c in self._channels]
        self._diagnostics_publisher.publish(array)

    def _shaper_status(self) -> DiagnosticStatus:
        design = self._design
        config = design.config
        train = design.train
        discrete = design.active_discrete
        values = {
            'active': train.name if config.enabled else 'none',
            'shaper': config.shaper, 'enabled': _format(config.enabled),
            'humps': str(config.humps), 'zeta': repr(config.zeta),
            'omega_n_rad_s': repr(config.omega_n), 'vtol': repr(config.vtol),
            'design': config.design, 'discretization': config.discretization,
            'eps': repr(float(train.design['eps'])) if 'eps' in train.design else '',
            'delta': repr(float(train.design['delta'])) if 'delta' in train.design else '',
            'duration_s': repr(design.active_train.duration),
            'impulses': str(len(design.active_train)),
            'taps': str(len(discrete)),
            'rate_hz': repr(self._rate_hz),
            'min_rate_hz': repr(float(min_sample_rate(train))),
            'mode': self._mode,
            'executor': self.executor_name,
            'timer_overruns': str(self._timer_overruns),
            'ticks': str(self._ticks),
            'missed_ticks': str(self._missed_ticks),
            'longest_sample_s': repr(self._longest_sample_s),
            'longest_retune_s': repr(self._longest_retune_s),
            'designs_cached': str(len(self._designs)),
            'designs_in_worker': str(self._worker.designs if self._worker else 0),
            'clock_jumps': str(self._clock_jumps),
            'clock_rejected': str(self._clock_rejected),
        }
        return DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f'{self.get_name()}: shaper',
            message=self._describe_design(design), hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _channel_status(self, channel: _Channel) -> DiagnosticStatus:
        total = channel.dropped_total
        new_drops = total - channel.dropped_at_last_report
        channel.dropped_at_last_report = total
        level = DiagnosticStatus.OK
        if channel.stream is None:
            message = 'waiting for the first input'
        else:
            message = 'shaping'
        if new_drops:
            level = DiagnosticStatus.WARN
            reasons = ', '.join(f'{r} {channel.dropped[r]}' for r in DROP_REASONS
                                if channel.dropped[r])
            message = f'dropped {new_drops} input messages since the last report ({reasons})'
        elif self._mode == 'message' and not math.isnan(channel.arrival_rate_hz) and \
                abs(channel.arrival_rate_hz / self._rate_hz - 1.0) > RATE_TOLERANCE:
            level = DiagnosticStatus.WARN
            message = (f'messages arrive at {channel.arrival_rate_hz:.4g} Hz, rate_hz is '
                       f'{self._rate_hz:g}')
        values = {
            'type': channel.codec.type_name,
            'input_topic': channel.subscription.topic_name,
            'output_topic': channel.publisher.topic_name,
            'values': str(channel.codec.size or 0),
            'received': str(channel.received),
            'published': str(channel.published),
            'dropped': str(total),
            'publishers': str(channel.publishers),
            'publishers_seen': str(channel.publishers_seen),
        }
        if channel.codec.stamps is not None:
            values['stamp_resyncs'] = str(channel.codec.stamps.resyncs)
        if channel.codec.velocity and self._mode == 'timer':
            values['input_timeouts'] = str(channel.input_timeouts)
            values['timed_out'] = 'true' if channel.timed_out else 'false'
        values.update({f'dropped_{r}': str(channel.dropped[r]) for r in DROP_REASONS})
        if self._mode == 'message':
            values['arrival_rate_hz'] = repr(channel.arrival_rate_hz)
        return DiagnosticStatus(
            level=level, name=f'{self.get_name()}: channel {channel.name}', message=message,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])


class _ParameterHost:
    """
    The node's parameter services, served from a thread of their own.

    A change of a shaper parameter is checked by designing the new shaper, which takes
    milliseconds (tens for a refused three-hump design); in the executor that runs the
    samples, every tick due meanwhile would be late or missed. So the node is created without
    parameter services, and rclpy's ParameterService is set up for it on a hidden helper node
    (``_<node>_parameters``, same namespace, same service names ``<node>/set_parameters``
    etc.) spun by rclpy's EventsExecutor in a daemon thread. The services call the node's
    own parameter methods, so every callback and check is the node's; the swap of the shaper
    into the streams is guarded by the node's lock. The switch interval of the interpreter is
    lowered to SWITCH_INTERVAL_S so that the samples get the GIL back within that time while
    a design runs. The node keeps working however it is spun (its own ``main`` or a user's
    executor).
    """

    def __init__(self, node: 'ShaperNode'):
        self.node = node
        self.helper = Node(f'_{node.get_name()}_parameters', namespace=node.get_namespace(),
                           context=node.context, use_global_arguments=False,
                           enable_rosout=False, start_parameter_services=False)
        # rclpy's ParameterService, its services on the helper, its calls to the node (it
        # holds a weak reference to the proxy: keep the proxy).
        self.proxy = ServiceNode(node, self.helper)
        self.service = ParameterService(self.proxy)
        if sys.getswitchinterval() > SWITCH_INTERVAL_S:
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        # The events executor: rclpy's single-threaded one, waiting in a second thread when
        # the signal handler shuts the context down, crashed the process (SIGSEGV in rcl_wait)
        # in 7 of 65 shutdowns under load; this one in none of 80.
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(self.helper)
        self._closing = False
        self.thread = threading.Thread(target=self._serve, name='peis_shaper parameters',
                                       daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while True:
            try:
                while self.node.context.ok() and not self._closing:
                    spin_events_once(self.executor)
                return
            except Exception as error:
                # See spin(): after shutdown the context goes away under the executor. Before
                # it, an error out of a callback must not end the parameter services.
                if not self.node.context.ok():
                    return
                self.node.get_logger().error(f'parameter service callback failed: {error!r}')

    def close(self) -> None:
        """Stop the thread and destroy the helper node."""
        self._closing = True
        self.executor.wake()
        self.thread.join(PARAMETER_THREAD_JOIN_S)
        self.executor.shutdown()
        self.helper.destroy_node()


def spin(node: Node, executor_name: str = 'single_threaded') -> None:
    """
    Spin ``node`` with the executor ``executor_name`` (one of EXECUTORS) until shutdown.

    events spins rclpy.experimental.EventsExecutor through spin_once loops (its spin() runs
    no callbacks in this rclpy).
    """
    if executor_name not in EXECUTORS:
        raise ValueError(f'executor {executor_name!r} is not one of {", ".join(EXECUTORS)}')
    context = node.context
    try:
        if executor_name == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=context)
        else:
            executor = new_single_threaded_executor(context)
    except Exception:
        if context.ok():
            raise
        return
    try:
        executor.add_node(node)
        if executor_name == 'events':
            while context.ok():
                spin_events_once(executor)
        else:
            executor.spin()
    except Exception:
        # rclpy's signal handler shuts the context down from its own thread, wherever the
        # executor is (in its wait, in a callback's publish): the error that follows is the
        # end asked for, not a failure.
        if context.ok():
            raise
    finally:
        executor.shutdown()


def main(args=None) -> int:
    """Run the peis_shaper node until SIGINT/SIGTERM; return 1 if its parameters are unusable."""
    try:
        rclpy.init(args=args)
    except Exception as error:  # rcl's argument or params-file parse error
        print(f'peis_shaper: cannot start ROS: {error}', file=sys.stderr)
        return 1
    node = None
    try:
        node = ShaperNode()
        # Everything built so far lives as long as the process (modules, the node, its
        # design): exempt it from the collector, whose full pass over it takes ~28 ms, a
        # stall of as many ticks at 1 kHz. Later full passes scan only newer objects.
        gc.collect()
        gc.freeze()
        spin(node, node.executor_name)
    except ConfigError as error:
        rclpy.logging.get_logger('peis_shaper').fatal(f'refusing to start: {error}')
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A signal shut the context down while the node was being built: the end asked for.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
