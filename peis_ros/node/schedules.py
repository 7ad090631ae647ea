"""
Scheduled shaping inside the peis_shaper node: modes that move with a measured variable.

Each schedule named in the node's ``schedules`` parameter (rows:
:func:`peis_ros.config.schedules.schedule_parameters`) subscribes to its variable (a Float64,
a joint's position in a JointState, an element of a Float64MultiArray). A message is checked
at once in the subscription callback (a few microseconds on the samples' executor): a value
the law refuses (NaN, a negative length, a frequency out of range) is counted and warned
(throttled) and never used. A thread of its own (``peis_shaper schedules``) then, at most at
``<s>.rate_hz`` and only for a change above ``<s>.dead_band`` since the last update, turns the
newest value into plan changes (``<channel>.omega_n`` or ``<mode>.omega_n``, zeta where the
law gives it), designs the plan (a DesignCache of its own, so the parameter thread's is never
shared between threads) and swaps it into the streams like a parameter retune: bumplessly,
under the node's lock, and only if no other retune came in meanwhile (else it designs again
from the new plan at the next pass). A change of omega_n alone of a shaper whose train only
scales with omega_n (PEI, ZVD^k, EI fits...: :func:`peis_ros.config.plan.rescaled_design`) is
not designed: the train designed before is retimed and discretized in this thread, a fraction
of a millisecond; others (zeta changes, SI, auto, the rate-checked EI) are designed in the
node's design worker process. The latched ~/impulse_train and ~/discrete_taps follow schedule
updates at most every SHAPER_PUBLISH_PERIOD_S (the first at once, the last always). A variable
without a message for ``<s>.timeout_s`` is stale: the last shaper stays, /diagnostics says so.
With ``<s>.plan_topic`` (a trajectory_msgs/JointTrajectory carrying the variable's planned
motion, ``<s>.joint`` its joint: a hoist's JTC command), a plan is checked whole on arrival
(:func:`peis_ros.config.schedules.read_plan`: refused with the reason and counted, nothing
disturbed) and runs on the node's clock as the JTC runs it. An update while a plan covers its
moment and moves within the coming span (rate_hz as without; the measured variable's dead band
does not hold it, the coming motion is what matters) re-spaces the designed shaper in
accumulated phase of the planned motion (:func:`peis_ros.config.schedules.phase_spaced_plan`);
those trains are never cached or rescaled from. Otherwise (no plan, before its motion or after
it) the present design, as without; the first update after the plan's motion puts it back.
/diagnostics counts both.
No parameter call is made: the ROS parameters ``<channel>.omega_n`` keep the value the node
started with; the shaper in force is on /diagnostics and ~/impulse_train.
"""

import re
import threading
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.config.plan import design_plan, PlanDesign
from peis_ros.config.schedules import build_schedule, LIVE_SCHEDULE_FIELDS, phase_spaced_plan
from peis_ros.config.schedules import read_plan, schedule_parameters, ScheduleConfig
from peis_ros.config.schema import ConfigError, NODE_PARAMETER_NAMES
from peis_ros.core.schedule import planned_shaper, ScheduleError
from peis_ros.node.design_worker import DesignCache, DesignWorker
from peis_ros.node.parameters import declare, declare_if_given, declare_list, format_value
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

__all__ = ['Schedules', 'read_variable', 'plan_fields', 'MESSAGE_TYPES', 'STALE_CHECK_S',
           'SHAPER_PUBLISH_PERIOD_S']

# The message class of each <schedule>.type.
MESSAGE_TYPES = {'float64': Float64, 'joint_state': JointState,
                 'float64_multi_array': Float64MultiArray}
_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
# Longest the thread sleeps (s): how late a stale variable may be noticed at worst.
STALE_CHECK_S = 0.1
# Points at which a plan is sampled over the coming span to tell whether it moves.
PLAN_SAMPLES = 64
# Seconds between repeats of one schedule's warning of one kind.
WARN_PERIOD_S = 5.0
# Shortest time (s) between two publications of the latched shaper tables for schedule
# updates (two messages of every distinct shaper, built in Python while the samples wait for
# the GIL, and sent to every subscriber): a schedule may update at any rate_hz; the tables
# lag the shaper in force by at most this.
SHAPER_PUBLISH_PERIOD_S = 0.25


def read_variable(type_name: str, msg, joint: str = '', index: int = 0) -> float:
    """Return the variable a message carries; raise ValueError why there is none."""
    if type_name == 'float64':
        return float(msg.data)
    if type_name == 'joint_state':
        names = list(msg.name)
        if joint not in names:
            raise ValueError(f'joint {joint!r} is not in the message (joints: {names})')
        at = names.index(joint)
        if at >= len(msg.position):
            raise ValueError(f'the message has no position for joint {joint!r}')
        return float(msg.position[at])
    if index >= len(msg.data):
        raise ValueError(f'index {index} is beyond the {len(msg.data)} values of the message')
    return float(msg.data[index])


def _ns(time_msg) -> int:
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def plan_fields(msg) -> Dict[str, object]:
    """Return a JointTrajectory's fields as :func:`read_plan`'s keyword arguments."""
    points = list(msg.points)
    return {'joint_names': list(msg.joint_names), 'stamp_ns': _ns(msg.header.stamp),
            'times_ns': [_ns(p.time_from_start) for p in points],
            'positions': [list(p.positions) for p in points],
            'velocities': [list(p.velocities) for p in points],
            'accelerations': [list(p.accelerations) for p in points],
            'effort': [list(p.effort) for p in points]}


class _Runner:
    """One schedule's state: its config, the newest accepted variable and its counters."""

    def __init__(self, config: ScheduleConfig, values: Dict[str, object]):
        self.config = config
        self.type_name = values['type']
        self.topic = values['topic']
        self.joint = values['joint']
        self.index = int(values['index'])
        self.lock = threading.Lock()
        self.latest: Optional[float] = None
        self.received_ns: Optional[int] = None
        self.received = self.refused = self.clamped = self.updates = 0
        self.last_refusal = ''
        self.note = ''
        self.stale = False
        self.applied_value: Optional[float] = None
        self.applied_mode = None
        self.updated_ns = -(1 << 62)
        self.force = False  # evaluate the newest value again (the law changed)
        self.subscription = None
        # The plan of the variable: its trajectory and the monotonic ns of its origin.
        self.plan = None
        self.plan_origin_ns = 0
        self.plans_received = self.plans_refused = 0
        self.last_plan_refusal = ''
        self.planned_updates = self.present_updates = 0
        self.plan_in_force = False  # the shaper in force is phase-spaced on a plan
        self.plan_subscription = None
        self.plan_topic = ''

    def covering_plan(self, now_ns: int, span_s: float, dead_band: float):
        """
        Return (plan, its offset in s at monotonic ``now_ns``) if a plan covers it and moves.

        Moves: the planned variable changes by more than ``dead_band`` over the coming
        ``span_s`` (the longest shaper's; sampled at PLAN_SAMPLES points).
        """
        plan = self.plan
        if plan is None:
            return None
        offset_ns = now_ns - self.plan_origin_ns
        if not int(plan.offsets_ns[0]) <= offset_ns <= plan.end_ns:
            return None
        from_s = offset_ns * 1e-9
        ahead = plan.evaluate(from_s + np.linspace(0.0, span_s, PLAN_SAMPLES), joint=0)
        if not np.max(np.abs(ahead - ahead[0])) > dead_band:
            return None
        return plan, from_s


class Schedules:
    """
    The node's schedules: their parameters, subscriptions, thread and diagnostics.

    ``node`` is the ShaperNode (its channels, sample period, plan design, ``_apply_design``
    with an ``expected`` plan, ``_check_history`` and ``_warn``); ``values`` the node-wide
    parameter values (``schedules``, ``modes``). Raises ConfigError for a schedule whose
    parameters make none (the node does not start).
    """

    def __init__(self, node, values: Dict[str, object]):
        self.node = node
        self.names = tuple(values.get('schedules') or ())
        self.channels = [c.name for c in node._channels]
        self.modes = tuple(values['modes'])
        self.cache = DesignCache(node._sample_period, rescale=True)
        self.runners: Dict[str, _Runner] = {}
        self.longest_update_s = self.total_update_s = 0.0
        self.applied_updates = self.design_refusals = 0
        self._closing = False
        self._wake = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._pending: Dict[str, ScheduleConfig] = {}
        # The shaper tables: behind the shaper in force since a schedule update, published at.
        self._tables_behind = False
        self._tables_published_ns = -(1 << 62)
        for name in self.names:
            self._declare(name, values)
        if self.names:
            node.add_on_set_parameters_callback(self._check)
            node.add_post_set_parameters_callback(self._apply)

    def _declare(self, name: str, node_values: Dict[str, object]) -> None:
        if not isinstance(name, str) or not _NAME.match(name):
            raise ConfigError(f'schedules: {name!r} is not a valid schedule name (letters, '
                              'digits and _, starting with a letter)')
        if name in self.channels or name in self.modes or name in NODE_PARAMETER_NAMES:
            raise ConfigError(f'schedules: {name!r} is also a channel, an extra mode '
                              'or a node parameter: choose another schedule name')
        values = {}
        for spec in schedule_parameters(name):
            if spec.kind == 'double_array':
                values[spec.name] = declare_list(self.node, spec)
            elif spec.default is None:
                values[spec.name] = declare_if_given(self.node, spec)
            else:
                values[spec.name] = declare(self.node, spec)
        config = build_schedule(name, values, self.channels, self.modes)
        fields = {key.split('.', 1)[1]: value for key, value in values.items()}
        if fields['type'] == 'joint_state' and not fields['joint']:
            raise ConfigError(f'{name}.type=joint_state needs {name}.joint: the joint whose '
                              'position is the variable')
        runner = _Runner(config, fields)
        runner.subscription = self.node.create_subscription(
            MESSAGE_TYPES[runner.type_name], runner.topic,
            lambda msg, runner=runner: self._on_variable(runner, msg), 10)
        runner.topic = runner.subscription.topic_name
        if config.plan_topic:
            runner.plan_subscription = self.node.create_subscription(
                JointTrajectory, config.plan_topic,
                lambda msg, runner=runner: self._on_plan(runner, msg), 10)
            runner.plan_topic = runner.plan_subscription.topic_name
        self.runners[name] = runner

    # ----------------------------------------------------------------------------------------
    # The variable's messages (the samples' executor: cheap).

    def _on_variable(self, runner: _Runner, msg) -> None:
        try:
            value = read_variable(runner.type_name, msg, runner.joint, runner.index)
            mode = runner.config.schedule.evaluate(value)
        except (ValueError, ScheduleError) as error:
            reason = str(error)
            with runner.lock:
                runner.refused += 1
                runner.last_refusal = reason
            name = runner.config.name
            self.node._warn(('schedule', name, 'refused'), lambda: (
                f'schedule {name}: refused the variable on {runner.topic} ({reason}); the '
                f'shaper in force stays ({runner.refused} refused so far)'))
            return
        with runner.lock:
            runner.latest = value
            runner.received_ns = time.monotonic_ns()
            runner.received += 1
            if mode.clamped:
                runner.clamped += 1
                name = runner.config.name
                self.node._warn(('schedule', name, 'clamped'),
                                lambda: f'schedule {name}: {mode.note}')
        self._wake.set()

    def _on_plan(self, runner: _Runner, msg, monotonic_ns: Optional[int] = None) -> None:
        # monotonic_ns: the update thread's clock at arrival (given by simulations).
        receipt_ns = self.node.get_clock().now().nanoseconds
        monotonic_ns = time.monotonic_ns() if monotonic_ns is None else monotonic_ns
        with runner.lock:
            config, current = runner.config, runner.latest
        try:
            plan = read_plan(config, runner.joint, receipt_ns=receipt_ns, current=current,
                             **plan_fields(msg))
        except ConfigError as error:
            reason = str(error)
            with runner.lock:
                runner.plans_refused += 1
                runner.last_plan_refusal = reason
            name = config.name
            self.node._warn(('schedule', name, 'plan'), lambda: (
                f'schedule {name}: {reason}; the plan in force stays '
                f'({runner.plans_refused} refused so far)'))
            return
        with runner.lock:
            runner.plan, runner.plan_origin_ns = plan, monotonic_ns
            runner.plans_received += 1
        self._wake.set()

    # ----------------------------------------------------------------------------------------
    # The thread: updates at most at rate_hz, designed off the samples' thread.

    def start(self, worker: Optional[DesignWorker]) -> None:
        """Start the update thread, its designs in ``worker`` (None: in this process)."""
        self.cache.worker = worker
        if not self.names or self._thread is not None:
            return
        # The start-up designs: the first omega_n update is rescaled from them.
        plan_design = self.node._plan_design
        self.cache.add(plan_design.primary)
        for _, designs in plan_design.channels:
            for axis_design in designs:
                for design in axis_design.designs:
                    self.cache.add(design)
        self._thread = threading.Thread(target=self._run, name='peis_shaper schedules',
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread (a design in progress ends with the worker)."""
        self._closing = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def _run(self) -> None:
        while not self._closing:
            try:
                wait_s = self.update(time.monotonic_ns())
            except Exception as error:  # a bug: say it, keep the shaper in force, go on
                self.node.get_logger().error(f'schedule update failed: {error!r}')
                wait_s = STALE_CHECK_S
            self._wake.wait(wait_s)
            self._wake.clear()

    def update(self, now_ns: int) -> float:
        """Apply what is due at ``now_ns``; return how long (s) the thread may wait."""
        wait_s = self._update(now_ns)
        return min(wait_s, self._publish_tables(now_ns))

    def _publish_tables(self, now_ns: int) -> float:
        """Publish the shaper tables if behind and the period is over; return the wait (s)."""
        if not self._tables_behind:
            return STALE_CHECK_S
        wait_ns = self._tables_published_ns + round(SHAPER_PUBLISH_PERIOD_S * 1e9) - now_ns
        if wait_ns > 0:
            return wait_ns * 1e-9
        self._tables_behind = False
        self._tables_published_ns = now_ns
        self.node._publish_shaper()
        return STALE_CHECK_S

    def _update(self, now_ns: int) -> float:
        changes, due, wait_s = {}, [], STALE_CHECK_S
        for runner in self.runners.values():
            with runner.lock:
                config, value, received_ns = runner.config, runner.latest, runner.received_ns
            period_ns = round(1e9 / config.rate_hz)
            self._check_stale(runner, config, received_ns, now_ns)
            covering = None
            if runner.plan is not None:
                span_s = self.node._plan_design.max_span * self.node._sample_period
                with runner.lock:
                    covering = runner.covering_plan(now_ns, span_s, config.dead_band)
            # While a plan covers now and moves within the coming span, every period updates
            # (the dead band of the measured variable does not hold it: the coming motion is
            # what matters); the first update after that puts the present design back.
            fresh = value is not None and (
                runner.force or runner.applied_value is None or covering is not None
                or runner.plan_in_force
                or abs(value - runner.applied_value) > config.dead_band)
            if fresh and now_ns - runner.updated_ns < period_ns:
                wait_s = min(wait_s, (runner.updated_ns + period_ns - now_ns) * 1e-9)
                fresh = False
            mode = None
            if fresh:
                try:
                    mode = config.schedule.evaluate(value)
                except ScheduleError:  # the law changed since the message came: refused
                    mode = None
            if mode is not None:
                due.append((runner, value, mode, config, covering))
            else:
                mode = runner.applied_mode  # what is in force stays (or comes back)
            if mode is not None:
                changes.update(config.changes(mode))
        if not due or not changes:
            # Nothing new (a message within the rate period or the dead band): the plan holds
            # what is in force; not rebuilt and compared at every message (tens of us each).
            return wait_s
        base = self.node._plan_design
        try:
            plan = base.plan.replace(changes)
        except ConfigError as error:
            return self._refuse_design(due, error, wait_s)
        planned = any(d[4] is not None or d[0].plan_in_force for d in due)
        if plan == base.plan and not planned:
            self._mark(due, now_ns)
            return wait_s
        started = time.perf_counter()
        try:
            plan_design = self._design(plan)
        except ConfigError as error:
            if self._closing:  # the worker was closed under the design: nothing to say
                return wait_s
            return self._refuse_design(due, error, wait_s)
        spaced = []
        for entry in due:
            result = self._phase_space(entry, plan_design)
            if result is not None:
                plan_design = result
            spaced.append(result is not None)
        due = [entry[:4] + (flag,) for entry, flag in zip(due, spaced)]
        if not self.node._apply_design(plan_design, expected=base, publish=False):
            return 0.0  # a parameter retune came in meanwhile: design again from it
        self._tables_behind = True
        took_s = time.perf_counter() - started
        self.longest_update_s = max(self.longest_update_s, took_s)
        self.total_update_s += took_s
        self.applied_updates += 1
        self._mark(due, now_ns)
        return wait_s

    def _phase_space(self, due, plan_design: PlanDesign) -> Optional[PlanDesign]:
        """Return ``plan_design`` phase-spaced on the runner's covering plan, or None."""
        runner, _, _, config, covering = due
        if covering is None:
            return None
        trajectory, from_s = covering

        def spaced(train, omega_design):
            return planned_shaper(train, omega_design, config.schedule, trajectory, 0, from_s,
                                  config.amplitude_power)

        try:
            result = phase_spaced_plan(plan_design, config, spaced, self.node._sample_period)
            self.node._check_history(result)
        except ConfigError as error:  # the present design instead: said and counted
            reason = str(error)
            with runner.lock:
                runner.plans_refused += 1
                runner.last_plan_refusal = reason
            self.node._warn(('schedule', config.name, 'plan'), lambda: (
                f'schedule {config.name}: the plan cannot space the shaper ({reason}); '
                'the present design instead'))
            return None
        return result

    def _design(self, plan) -> PlanDesign:
        node = self.node
        axes = {channel.name: channel.codec.axes for channel in node._channels}
        plan_design = design_plan(plan, axes, self.cache.design, node._sample_period)
        node._check_history(plan_design)
        return plan_design

    def _mark(self, due, now_ns: int) -> None:
        for runner, value, mode, config, spaced in due:
            runner.applied_value, runner.applied_mode = value, mode
            runner.plan_in_force = bool(spaced)
            if spaced:
                runner.planned_updates += 1
            else:
                runner.present_updates += 1
            runner.updated_ns = now_ns
            # A law set live while this update was designed (the identifier's table) is
            # still to be evaluated: its force stays.
            runner.force = runner.config is not config
            runner.updates += 1
            runner.note = mode.note

    def _refuse_design(self, due, error: ConfigError, wait_s: float) -> float:
        self.design_refusals += 1
        for runner, value, _, config, _ in due:
            with runner.lock:
                runner.refused += 1
                runner.last_refusal = f'{value:g}: {error}'
            runner.applied_value = value  # not designed again until the variable moves
            runner.force = runner.config is not config  # (or the law changes)
        self.node._warn(('schedule', 'design'), lambda: (
            f'schedule update refused ({error}); the shaper in force stays'))
        return wait_s

    def _check_stale(self, runner: _Runner, config: ScheduleConfig,
                     received_ns: Optional[int], now_ns: int) -> None:
        stale = (received_ns is not None and config.timeout_s > 0.0
                 and now_ns - received_ns > config.timeout_s * 1e9)
        if stale and not runner.stale:
            self.node._warn(('schedule', config.name, 'stale'), lambda: (
                f'schedule {config.name}: no message on {runner.topic} for '
                f'{config.timeout_s:g} s; the last shaper stays'))
        runner.stale = stale

    # ----------------------------------------------------------------------------------------
    # Live parameters: checked by building the schedule, applied at the next update.

    def _check(self, parameters) -> SetParametersResult:
        self._pending = {}
        asked = {}
        for parameter in parameters:
            name, _, field = parameter.name.partition('.')
            if name in self.runners and field in LIVE_SCHEDULE_FIELDS:
                asked.setdefault(name, {})[parameter.name] = parameter.value
        for name, changes in asked.items():
            values = {spec.name: self.node.get_parameter(spec.name).value
                      for spec in schedule_parameters(name)}
            values.update(changes)
            try:
                self._pending[name] = build_schedule(name, values, self.channels, self.modes)
            except ConfigError as error:
                self._pending = {}
                listed = ', '.join(f'{k}={format_value(v)}' for k, v in changes.items())
                return SetParametersResult(successful=False, reason=(
                    f'{listed}: {error}. Not applied; schedule {name} keeps '
                    f'{self.runners[name].config.schedule.describe()}'))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        pending, self._pending = self._pending, {}
        for name, config in pending.items():
            runner = self.runners[name]
            with runner.lock:
                runner.config = config
            runner.force = True  # evaluate the newest value with the new law
            runner.updated_ns = -(1 << 62)
        if pending:
            self._wake.set()

    # ----------------------------------------------------------------------------------------
    # Diagnostics.

    def statuses(self) -> List[DiagnosticStatus]:
        """Return one /diagnostics status per schedule."""
        node = self.node
        result = []
        for name, runner in self.runners.items():
            with runner.lock:
                config, latest = runner.config, runner.latest
                counts = (runner.received, runner.refused, runner.clamped)
                refusal = runner.last_refusal
            mode = runner.applied_mode
            level, message = DiagnosticStatus.OK, ''
            if latest is None:
                level = DiagnosticStatus.WARN
                message = (f'waiting for the variable on {runner.topic}: shaping with the '
                           'configured omega_n')
            elif runner.stale:
                level = DiagnosticStatus.WARN
                message = (f'stale: no message on {runner.topic} for more than '
                           f'{config.timeout_s:g} s; the last shaper stays')
            elif mode is not None:
                message = f'omega_n {mode.omega_n:.6g} rad/s at {runner.applied_value:g}'
                if mode.clamped:
                    level, message = DiagnosticStatus.WARN, f'{message} ({mode.note})'
            values = {
                'law': config.schedule.describe(), 'topic': runner.topic,
                'applies_to': ', '.join(config.channels + config.modes),
                'variable': '' if latest is None else repr(latest),
                'scheduled_value': '' if runner.applied_value is None
                else repr(runner.applied_value),
                'omega_n_rad_s': '' if mode is None else repr(mode.omega_n),
                'zeta': '' if mode is None or mode.zeta is None else repr(mode.zeta),
                'clamped': format_value(bool(mode and mode.clamped)),
                'stale': format_value(runner.stale), 'updates': str(runner.updates),
                'received': str(counts[0]), 'refused': str(counts[1]),
                'clamped_messages': str(counts[2]), 'last_refusal': refusal,
                'longest_update_s': repr(self.longest_update_s),
                'rescaled_designs': str(self.cache.rescaled),
                'mean_update_s': repr(self.total_update_s / max(self.applied_updates, 1)),
                'plan_topic': runner.plan_topic,
                'shaper_from': ('' if runner.updates == 0 else 'plan (phase-spaced)'
                                if runner.plan_in_force else 'present design'),
                'planned_updates': str(runner.planned_updates),
                'present_updates': str(runner.present_updates),
                'plans_received': str(runner.plans_received),
                'plans_refused': str(runner.plans_refused),
                'last_plan_refusal': runner.last_plan_refusal,
            }
            result.append(DiagnosticStatus(
                level=level, name=f'{node.get_name()}: schedule {name}', message=message,
                hardware_id=node.get_fully_qualified_name(),
                values=[KeyValue(key=k, value=v) for k, v in values.items()]))
        return result
