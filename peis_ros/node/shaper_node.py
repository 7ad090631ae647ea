"""
The peis_shaper node: shapes setpoint streams live with the node's input shaper.

Every channel subscribes to a setpoint topic (``<name>`` unless ``<name>.input_topic`` says
otherwise) and publishes the shaped setpoints on ``<name>_shaped``. The node is wiring, read
top to bottom: parameters (:mod:`peis_ros.node.parameters`, rows of
:mod:`peis_ros.config.schema`) -> design (:mod:`peis_ros.config.plan`,
:mod:`peis_ros.node.design_worker`) -> channels (codecs :mod:`peis_ros.node.channels`, runtime
:mod:`peis_ros.node.runtime`) -> timer and subscriptions -> diagnostics
(:mod:`peis_ros.node.diagnostics`); the parameter services run in
:mod:`peis_ros.node.parameter_host`.

Run it with ``ros2 run peis_ros peis_shaper --ros-args --params-file config/peis_shaper.yaml``
or ``python -m peis_ros.node.shaper_main --ros-args ...``; see docs/node.md for the parameters.
"""

import gc
import sys
import threading
import time
from typing import Optional

from builtin_interfaces.msg import Time as TimeMsg
from peis_ros.config.plan import design_plan, PlanDesign, ShaperConfig, ShapingPlan
from peis_ros.config.schema import ConfigError, OUTPUT_PARAMETERS, SHAPER_PARAMETERS
from peis_ros.core.axis_shapers import aligned_shapers
from peis_ros.node import diagnostics, startup_checks
from peis_ros.node.channels import InputRejected
from peis_ros.node.compat import guard_clock_subscription
from peis_ros.node.design_worker import DesignCache, DesignWorker
from peis_ros.node.input_watch import InputTypeWatch
from peis_ros.node.parameter_host import ParameterChanges, ParameterHost
from peis_ros.node.parameters import check_channel_names
from peis_ros.node.parameters import declare_node_parameters, declare_plan_parameters
from peis_ros.node.parameters import plan_summary, qos_profile, values_summary
from peis_ros.node.runtime import Channel, MemoryBudget, Throttle, TickCounter
from peis_ros.node.schedules import Schedules
from peis_ros.node.spinning import run_node, spin
from peis_ros.node.stream_channel import make_stream_channel
from peis_ros.node.trajectory_channel import make_trajectory_channels, split_channels
from rclpy.clock import Clock, ClockType, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node

__all__ = ['ShaperNode', 'main']

# Seconds between repeats of the same warning.
WARN_THROTTLE_S = 5.0
DIAGNOSTICS_PERIOD_S = 1.0
# Seconds between two 'now shaping with' lines (the active shaper is always on /diagnostics
# and ~/impulse_train).
RETUNE_LOG_PERIOD_S = 1.0
# use_sim_time: a forward jump of the node clock by more than this (s) is counted as a jump.
CLOCK_JUMP_FORWARD_S = 1.0


class ShaperNode(Node):
    """
    Shape one or more setpoint streams with one input shaper, retunable at run time.

    Parameters are declared with descriptors (``ros2 param describe``); a change of a shaper
    parameter is designed and swapped in bumplessly, or refused with the reason, nothing changed.

    Raises
    ------
    ConfigError
        When a parameter value (from YAML or the command line) is unusable; the node is
        destroyed and the message names the value and why.

    """

    def __init__(self, node_name: str = 'peis_shaper', **kwargs):
        # The parameter services are served from a thread of their own (ParameterHost).
        kwargs['start_parameter_services'] = False
        super().__init__(node_name, **kwargs)
        self._arguments, self._parameter_host = startup_checks.node_arguments(kwargs), None
        self._worker: Optional[DesignWorker] = None
        try:
            self._setup()
        except ConfigError:
            self.destroy_node()
            raise
        try:
            # Designs after start-up run in a worker process (the start-up one ran here:
            # there was no loop to stall yet).
            self._worker = self._designs.worker = DesignWorker()
            self._worker.start()
            self._schedules.start(self._worker)
            self._parameter_host = ParameterHost(self)
        except BaseException:  # e.g. a signal shut the context down meanwhile
            self.destroy_node()
            raise
        channels = ', '.join(f'{c.name} ({getattr(c, "codec", c).type_name}: {c.input_topic} '
                             f'-> {c.output_topic})' for c in self._channels + self._trajectories)
        shapers = diagnostics.describe_plan(self._plan_design, self._labels())
        self.get_logger().info(f'shaping {channels} with {shapers} at {self._rate_hz:g} Hz, '
                               f'mode {self._mode}')

    def destroy_node(self) -> None:
        """Stop the design worker and the parameter thread, then destroy the node."""
        if self._worker is not None:
            self._worker.close()  # first: a design in progress ends with it
            self._schedules.close()  # (built before the worker)
        if self._parameter_host is not None:
            self._parameter_host.close()
            self._parameter_host = None
        for channel in getattr(self, '_trajectories', ()):
            channel.close()  # their shaping threads
        super().destroy_node()

    # ----------------------------------------------------------------------------------------
    # Start-up: parameters -> design -> channels -> timer and subscriptions -> diagnostics.

    def _setup(self) -> None:
        values = declare_node_parameters(self)
        modes = values['modes']
        self._rate_hz = float(values['rate_hz'])
        self._sample_period = 1.0 / self._rate_hz
        self._mode = values['mode']
        self.executor_name = values['executor']
        self._publish_when_settled = bool(values['publish_when_settled'])
        self._input_timeout_ns = round(1e9 * float(values['input_timeout_s']))
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        # Held while the streams are stepped or their shaper swapped: the parameter services
        # (and the designs they start) run in their own thread.
        self._lock = threading.Lock()
        self._throttle, self._budget = Throttle(), MemoryBudget()
        self._ticks = TickCounter(round(1e9 * self._sample_period))
        self._longest_sample_s, self._clock_jumps, self._clock_rejected = 0.0, 0, 0

        # rescale: a retune of omega_n alone (a slider, an identifier's estimate) retimes the
        # design of the same shaper at another omega_n instead of designing it again.
        self._designs = DesignCache(self._sample_period, rescale=True)
        config = ShaperConfig.from_mapping(values)
        try:
            self._design = self._designs.design(config)
        except ConfigError as error:
            raise ConfigError(f'cannot build the configured shaper ({config.summary()}, '
                              f'rate_hz={self._rate_hz:g}): {error}') from None

        qos = qos_profile(values)
        names, trajectories = split_channels(self, check_channel_names(values['channels']))
        self._trajectories = make_trajectory_channels(
            self, trajectories, int(values['max_axes']), qos, threading.Lock(),
            lambda name: self._plan_design.axis_designs(name), self._warn)
        self._channels = [make_stream_channel(self, name, int(values['max_axes']), qos, self._mode,
                                              self._rate_hz, self._warn, self._on_input,
                                              self._on_matched) for name in names]
        # Per-axis values and extra modes: the shaper of every axis of every channel.
        channel_names = [c.name for c in self._channels + self._trajectories]
        plan_names = declare_plan_parameters(self, channel_names, values)
        try:
            plan = ShapingPlan.from_values(values, channel_names, modes)
            self._plan_design = self._design_plan(plan)
        except ConfigError as error:  # the reason first, then what it is about
            raise ConfigError(f'cannot build the configured shapers: {error} (rate_hz='
                              f'{self._rate_hz:g}{values_summary(values)})') from None
        try:
            self._check_history(self._plan_design)
        except ConfigError as error:
            raise ConfigError(f'cannot run the configured shaper ({self._design.config.summary()}'
                              f'): {error}') from None
        self._set_channel_shapers(self._plan_design)
        self._shown = diagnostics.reported_shapers(self._plan_design)  # what the tables show
        startup_checks.startup_warnings(self, values, self._arguments)

        # On simulated time the ticks follow /clock. Otherwise they run on the steady clock,
        # so a step of the system clock (NTP, a manual date) neither stalls nor bursts them;
        # stamps are the node clock's time either way.
        self._tick_clock = self.get_clock() if self._use_sim_time else \
            Clock(clock_type=ClockType.STEADY_TIME)
        self._tick_timer = None
        if any(channel.mode == 'timer' for channel in self._channels):
            self._tick_timer = self.create_timer(self._sample_period, self._on_tick,
                                                 clock=self._tick_clock)
        self._timer_channels = [c for c in self._channels if c.mode == 'timer']
        self._stamped = any(channel.codec.stamped for channel in self._timer_channels)

        self._reports = diagnostics.Reports(self)
        # Diagnostics at 1 Hz of wall time, also while a simulation is paused.
        self._diagnostics_timer = self.create_timer(
            DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        guard_clock_subscription(self, self._reject_clock)
        self._input_watch = InputTypeWatch(self, self._channels)
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(seconds=CLOCK_JUMP_FORWARD_S),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_clock_jump)

        self._schedules = Schedules(self, values)  # variables that move modes: node.schedules
        # Registered last: the declarations above are checked by _setup itself.
        self._changes = ParameterChanges(
            self, shaper_names=[s.name for s in SHAPER_PARAMETERS] + plan_names,
            output_names=(s.name for s in OUTPUT_PARAMETERS), design_of=self._design_of,
            apply_design=self._apply_design, apply_output=self._apply_output,
            keeps_running=lambda: (f'{self._design.config.summary()}'
                                   f'{plan_summary(self._plan_design.plan)} at '
                                   f'rate_hz={self._rate_hz:g}'))
        self._publish_shaper()

    def _design_plan(self, plan: ShapingPlan) -> PlanDesign:
        """Design every axis's shaper; the channels' axes as far as known."""
        axes = {channel.name: channel.codec.axes for channel in self._channels}
        axes.update((channel.name, len(channel.joints)) for channel in self._trajectories)
        return design_plan(plan, axes, self._designs.design, self._sample_period)

    def _check_history(self, plan_design: PlanDesign) -> None:
        """Raise ConfigError if the streams' histories at the longest span are too large."""
        span = plan_design.max_span
        for channel in self._channels:
            # An aligned channel's axes wait for its slowest: their spans grow by the delay.
            shapers = tuple(d.active_discrete for d in plan_design.axis_designs(channel.name))
            if channel.align_delays and len(shapers) > 1:
                span = max([span] + [s.span for s in aligned_shapers(shapers)])
        self._budget.check_span(span, sum(c.values for c in self._channels),
                                self._sample_period)

    def _set_channel_shapers(self, plan_design: PlanDesign) -> None:
        for channel in self._channels:
            channel.set_shaper(tuple(d.active_discrete
                                     for d in plan_design.axis_designs(channel.name)))

    # ----------------------------------------------------------------------------------------
    # Parameters at run time (ParameterChanges): a change is checked by designing it, all
    # the parameters of one request together (set_parameters_atomically: all or nothing).

    def _design_of(self, changes) -> PlanDesign:
        plan_design = self._design_plan(self._plan_design.plan.replace(changes))
        self._check_history(plan_design)
        return plan_design

    def _apply_design(self, plan_design: PlanDesign, expected=None, publish=True) -> bool:
        """
        Swap ``plan_design`` in bumplessly, before the next sample (if ``expected`` is in).

        ``publish``: publish the shaper tables now (schedules publish them at a lower rate).
        """
        labels = self._labels()
        shown = diagnostics.reported_shapers(plan_design)
        with self._lock:
            if expected is not None and self._plan_design is not expected:
                return False
            # A change that leaves every axis's shaper as it was (a value set again, one the
            # shaper does not use) swaps and republishes nothing: the tables would be the same.
            changed = shown != self._shown
            self._design = plan_design.primary
            self._plan_design = plan_design
            if changed:
                self._shown = shown
                self._set_channel_shapers(plan_design)
        if not changed:
            return True
        if publish:
            self._publish_shaper()
        self._log('info', ('retune',),
                  lambda: f'now shaping with {diagnostics.describe_plan(plan_design, labels)}',
                  RETUNE_LOG_PERIOD_S)
        return True

    def _apply_output(self, name: str, value) -> None:
        if name == 'publish_when_settled':
            self._publish_when_settled = bool(value)
        elif name == 'input_timeout_s':
            self._input_timeout_ns = round(1e9 * float(value))

    # ----------------------------------------------------------------------------------------
    # Samples: decoded here, counted and shaped by the channel (peis_ros.node.runtime).

    def _on_input(self, channel: Channel, msg) -> None:
        started = time.perf_counter()
        with self._lock:
            now_ns = self._now_ns()
            if self._ticks.overdue(now_ns):
                # The timer is stuck behind queued inputs: the tick is due before this input.
                self._tick(now_ns, by_input=True)
            try:
                values = channel.codec.decode(msg)
            except InputRejected as rejected:
                channel.drop(rejected.reason, rejected.detail)
                return
            # The other channels' values only matter to a channel's first sample (admit).
            others = 0 if channel.stream is not None else \
                sum(c.values for c in self._channels if c is not channel)
            if not channel.admit(values, channel.axis_shapers, self._budget, others):
                return
            output = channel.take(values, now_ns)
            if output is not None:
                channel.publisher.publish(channel.codec.encode(
                    output, self._stamp() if channel.codec.stamped else None))
        if channel.mode == 'message':
            self._longest_sample_s = max(self._longest_sample_s, time.perf_counter() - started)

    def _on_tick(self) -> None:
        started = time.perf_counter()
        with self._lock:
            tick_ns = self._now_ns()
            if self._ticks.ran(tick_ns):
                return  # an input ran this tick while the timer waited in the executor's queue
            self._tick(tick_ns)
        self._longest_sample_s = max(self._longest_sample_s, time.perf_counter() - started)

    def _tick(self, tick_ns: int, by_input: bool = False) -> None:
        """Step every timer channel at ``tick_ns``; publish what moved (``self._lock`` held)."""
        self._ticks.tick(tick_ns, by_input)
        stamp = self._stamp() if self._stamped else None
        for channel in self._timer_channels:
            output = channel.tick(tick_ns, self._input_timeout_ns, self._publish_when_settled)
            if output is not None:
                channel.publisher.publish(channel.codec.encode(output, stamp))

    def _on_matched(self, channel: Channel, info) -> None:
        with self._lock:
            channel.matched(info.current_count, info.total_count, info.current_count_change)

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

    # ----------------------------------------------------------------------------------------
    # The clock (simulated time).

    def _reject_clock(self, msg) -> bool:
        """Return True for a /clock message rclpy cannot take (a negative time), counted."""
        if msg.clock.sec >= 0:
            return False
        self._clock_rejected += 1
        self._warn(('clock_rejected',), lambda: (
            f'ignored /clock at {msg.clock.sec} s {msg.clock.nanosec} ns: a negative time '
            f'({self._clock_rejected} so far)'))
        return True

    def _on_clock_jump(self, jump: TimeJump) -> None:
        """
        Forget what depended on the node clock's continuity when it jumps (simulated time).

        The streams keep their state (the output goes on from where it was); tick intervals
        (a jump is no missed tick), arrival rates and the next input stamps are judged afresh.
        """
        if self.get_clock().now().nanoseconds == jump.delta.nanoseconds:
            return  # the first /clock message: time starts, it does not jump
        with self._lock:
            self._clock_jumps += 1
            self._ticks.forget()
            for channel in self._channels:
                channel.forget_clock()
        self._warn(('clock',), lambda: f'the node clock jumped by '
                                       f'{jump.delta.nanoseconds * 1e-9:+.9g} s; shaping goes '
                                       'on from the current output')

    # ----------------------------------------------------------------------------------------
    # Reporting.

    def _warn(self, key, message) -> None:
        """Log ``message()`` as a warning unless ``key`` was logged in WARN_THROTTLE_S."""
        self._log('warn', key, message, WARN_THROTTLE_S)

    def _log(self, level: str, key, message, period_s: float) -> None:
        """Log ``message()`` at ``level`` unless ``key`` was logged in ``period_s`` (Throttle)."""
        if not self._throttle.due(key, time.monotonic(), period_s):
            return
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if level == 'info':
            self.get_logger().info(message())
        else:
            self.get_logger().warn(message())

    def _labels(self):
        return {**{c.name: diagnostics.axis_labeller(c) for c in self._channels},
                **{c.name: c.joints.__getitem__ for c in self._trajectories}}

    def _publish_shaper(self) -> None:
        self._reports.publish_shaper(self._plan_design, self._labels())

    def _publish_diagnostics(self) -> None:
        ticks = self._ticks
        counters = {
            'rate_hz': repr(self._rate_hz), 'mode': self._mode, 'executor': self.executor_name,
            'timer_overruns': str(ticks.timer_overruns), 'ticks': str(ticks.ticks),
            'missed_ticks': str(ticks.missed_ticks),
            'ticks_run_by_input': str(ticks.ticks_run_by_input),
            'longest_sample_s': repr(self._longest_sample_s),
            'longest_retune_s': repr(self._changes.longest_retune_s),
            'designs_cached': str(len(self._designs)),
            'designs_in_worker': str(self._worker.designs if self._worker else 0),
            'designs_starved': str(self._worker.starved if self._worker else 0),
            'designs_rescaled': str(self._designs.rescaled),
            'clock_jumps': str(self._clock_jumps), 'clock_rejected': str(self._clock_rejected),
        }
        self._reports.publish_diagnostics(self._design, self._plan_design, self._channels,
                                          counters, self._trajectories, self._schedules.statuses())


def main(args=None) -> int:
    """Run the node until SIGINT/SIGTERM (any number: exit 0, see shaper_main); 1: bad params."""
    def run(node):
        # What is built so far lives as long as the process: exempt it from the collector, whose
        # full passes would stall the ticks (bench/bench_callbacks.py); later ones scan the new.
        gc.collect()
        gc.freeze()
        spin(node, node.executor_name)
    return run_node('peis_shaper', ShaperNode, run, args)


if __name__ == '__main__':
    sys.exit(main())
