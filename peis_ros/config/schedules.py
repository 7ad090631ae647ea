"""
The parameters of a schedule, and what their values make: a law and the plan changes it gives.

Pure Python on the core, no ROS import. A schedule ``<s>`` (named in the node's ``schedules``
parameter) moves the primary mode of channels, or extra modes, with a measured variable
(:mod:`peis_ros.core.schedule` has the laws). Its parameters are the rows of
:func:`schedule_parameters`; :func:`build_schedule` checks their values into a
:class:`ScheduleConfig`, and :meth:`ScheduleConfig.changes` turns a scheduled mode into the
plan parameters it sets (``<channel>.omega_n`` for every axis of a channel, ``<mode>.omega_n``
for an extra mode, zeta alike where the law gives it) for
:meth:`peis_ros.config.plan.ShapingPlan.replace`.

A schedule may also read the planned motion of its variable (``<s>.plan_topic``: a
``trajectory_msgs/JointTrajectory`` such as a hoist's JTC command, ``<s>.joint`` its joint):
:func:`read_plan` checks a plan into the variable's Hermite trajectory (refused whole with the
reason), and :func:`phase_spaced_plan` re-spaces the targets' shapers of a designed plan in
accumulated phase of the planned motion (:func:`peis_ros.core.schedule.planned_shaper`).
"""

from typing import Any, Callable, Dict, Iterable, Mapping, NamedTuple, Optional, Sequence, Tuple

from peis_ros.config.plan import AxisDesign, combine_designs, PlanDesign, realize
from peis_ros.config.schema import ConfigError, ParameterSpec
from peis_ros.core.impulse_train import ImpulseTrain
from peis_ros.core.schedule import LAWS, PENDULUM_AMPLITUDE_POWER, planned_frequency, Schedule
from peis_ros.core.schedule import ScheduledMode, ScheduleError
from peis_ros.core.trajectory import HermiteTrajectory, JointTrajectoryData, raw_command
from peis_ros.core.trajectory import TrajectoryError

__all__ = ['VARIABLE_TYPES', 'SCHEDULE_FIELDS', 'LIVE_SCHEDULE_FIELDS', 'schedule_parameters',
           'ScheduleConfig', 'build_schedule', 'PLAN_WEIGHTS', 'PLAN_AMPLITUDE_POWER',
           'read_plan', 'phase_spaced_plan']

# The messages a schedule's variable comes in (peis_ros.node.schedules reads each).
VARIABLE_TYPES = ('float64', 'joint_state', 'float64_multi_array')
# <s>.plan_weights: what the targets' channels shape, and phase_spaced's amplitude power for
# it (the variable-length pendulum's WKB amplitude; 'none': the design's amplitudes kept).
PLAN_AMPLITUDE_POWER = {**PENDULUM_AMPLITUDE_POWER, 'none': 0.0}
PLAN_WEIGHTS = tuple(PLAN_AMPLITUDE_POWER)


def schedule_parameters(name: str) -> Tuple[ParameterSpec, ...]:
    """Return the parameters ``<name>.law`` etc. of schedule ``name``, in declaration order."""
    return (
        ParameterSpec(f'{name}.law', 'pendulum',
                      'How the mode follows the variable: pendulum (omega_n = sqrt(gravity / '
                      '(L + offset)), L the variable in m), linear (omega_n = linear.a + '
                      'linear.b x, rad/s) or table (table.x breakpoints, table.omega_n and '
                      'optionally table.zeta there, interpolated linearly, clamped outside).',
                      choices=LAWS),
        ParameterSpec(f'{name}.topic', name, 'Topic of the scheduling variable.',
                      read_only=True),
        ParameterSpec(f'{name}.type', 'float64',
                      'Message type of the variable: float64 (its data), joint_state (the '
                      'position of <schedule>.joint) or float64_multi_array (data[index]).',
                      read_only=True, choices=VARIABLE_TYPES),
        ParameterSpec(f'{name}.joint', '', 'joint_state: the joint whose position is the '
                      'variable; with plan_topic: the joint of the plan that is the variable.',
                      read_only=True),
        ParameterSpec(f'{name}.index', 0, 'float64_multi_array: the index of the variable in '
                      'data.', read_only=True, minimum=0, maximum=65535),
        ParameterSpec(f'{name}.applies_to', None,
                      'What the schedule moves: channel names (the primary mode of every axis '
                      'of the channel: its <channel>.omega_n) and extra mode names (their '
                      '<mode>.omega_n); zeta too where the law gives it. Required.',
                      read_only=True, type_='string_array'),
        ParameterSpec(f'{name}.offset', 0.0, 'pendulum: m added to the variable (hook and load '
                      "below the rope's end).", minimum=-1e3, maximum=1e3),
        ParameterSpec(f'{name}.gravity', 9.80665, 'pendulum: gravitational acceleration, '
                      'm/s^2.', minimum=1e-2, maximum=1e3),
        ParameterSpec(f'{name}.linear.a', 1.0, 'linear: omega_n at x = 0, rad/s (2 pi f for '
                      'f in Hz).', minimum=-1e5, maximum=1e5),
        ParameterSpec(f'{name}.linear.b', 0.0, 'linear: rad/s per unit of the variable.',
                      minimum=-1e9, maximum=1e9),
        ParameterSpec(f'{name}.table.x', None, 'table: breakpoints of the variable, strictly '
                      'increasing (at least 2).', type_='double_array'),
        ParameterSpec(f'{name}.table.omega_n', None, 'table: omega_n at each breakpoint, '
                      'rad/s.', type_='double_array'),
        ParameterSpec(f'{name}.table.zeta', None, 'table: zeta at each breakpoint; [] (the '
                      'default): zeta is not scheduled.', type_='double_array'),
        ParameterSpec(f'{name}.minimum', -1e6, 'Smallest valid variable; a smaller one is '
                      'refused and counted (pendulum: also L + offset must be > 0; the default '
                      '-1e6 means 0 for a pendulum, a length).', minimum=-1e6, maximum=1e6),
        ParameterSpec(f'{name}.maximum', 1e6, 'Largest valid variable; a larger one is refused '
                      'and counted.', minimum=-1e6, maximum=1e6),
        ParameterSpec(f'{name}.rate_hz', 20.0, 'Most shaper updates per second from this '
                      'schedule (the newest variable is used).', minimum=0.01, maximum=1000.0),
        ParameterSpec(f'{name}.dead_band', 0.0, 'No update for a change of the variable of at '
                      'most this much since the last update (units of the variable).',
                      minimum=0.0, maximum=1e6),
        ParameterSpec(f'{name}.plan_topic', '', 'Topic of the planned motion of the variable '
                      '(trajectory_msgs/JointTrajectory, e.g. the command of the hoist '
                      'joint_trajectory_controller; <schedule>.joint names the joint). While a '
                      'plan covers the moment of an update, its shaper is re-spaced in the '
                      'accumulated phase of the planned motion (the frequency from the planned '
                      'variable over the span of the shaper, its last point held past its '
                      'end). '
                      "'' (the default): no plan.", read_only=True),
        ParameterSpec(f'{name}.plan_weights', 'position',
                      "plan_topic: the impulses' amplitude weights, by what the targets' "
                      'channels command: position ((omega(tau_i) / omega(0))^-1/2), velocity '
                      '(^+1/2), by the free motion of the variable-length pendulum; or none.',
                      choices=PLAN_WEIGHTS),
        ParameterSpec(f'{name}.timeout_s', 1.0, 'Seconds without a message after which the '
                      'variable is stale: the last shaper stays, /diagnostics says so; 0: '
                      'never stale.', minimum=0.0, maximum=3600.0),
    )


# What follows '<schedule>.'; the live ones (the others are fixed at start-up).
SCHEDULE_FIELDS = tuple(spec.name.split('.', 1)[1] for spec in schedule_parameters('s'))
LIVE_SCHEDULE_FIELDS = tuple(spec.name.split('.', 1)[1] for spec in schedule_parameters('s')
                             if not spec.read_only)


class ScheduleConfig(NamedTuple):
    """A checked schedule: its law, what it moves, and how often."""

    name: str
    schedule: Schedule
    channels: Tuple[str, ...]
    modes: Tuple[str, ...]
    rate_hz: float
    dead_band: float
    timeout_s: float
    plan_topic: str = ''
    amplitude_power: float = PLAN_AMPLITUDE_POWER['position']

    def changes(self, mode: ScheduledMode) -> Dict[str, Any]:
        """Return the plan parameter changes that put ``mode`` in force on the targets."""
        changes: Dict[str, Any] = {}
        for channel in self.channels:
            changes[f'{channel}.omega_n'] = (mode.omega_n,)
            if mode.zeta is not None:
                changes[f'{channel}.zeta'] = (mode.zeta,)
        for extra in self.modes:
            changes[f'{extra}.omega_n'] = mode.omega_n
            if mode.zeta is not None:
                changes[f'{extra}.zeta'] = mode.zeta
        return changes


def build_schedule(name: str, values: Mapping[str, Any], channels: Iterable[str],
                   modes: Iterable[str]) -> ScheduleConfig:
    """
    Check schedule ``name``'s parameter ``values`` (by full name); return its ScheduleConfig.

    Raises
    ------
    ConfigError
        Naming the parameter: an empty or unknown ``applies_to``, a law's values that make no
        schedule (a table that is not strictly increasing, of the wrong length, a frequency
        out of range).

    """
    def get(field: str, default: Optional[Any] = None):
        value = values.get(f'{name}.{field}', default)
        return default if value is None else value

    channels, modes = tuple(channels), tuple(modes)
    targets = tuple(get('applies_to', ()))
    if not targets:
        raise ConfigError(f'{name}.applies_to is not set: schedule {name} needs the channels '
                          f'(channels: {list(channels)}) or extra modes (modes: {list(modes)}) '
                          'it moves')
    unknown = [t for t in targets if t not in channels and t not in modes]
    if unknown:
        raise ConfigError(f'{name}.applies_to={list(targets)}: {", ".join(map(repr, unknown))} '
                          f'is neither a channel ({list(channels)}) nor an extra mode '
                          f'({list(modes)})')
    if len(set(targets)) != len(targets):
        raise ConfigError(f'{name}.applies_to={list(targets)} names a target twice')
    law = get('law', 'pendulum')
    minimum, maximum = float(get('minimum', -1e6)), float(get('maximum', 1e6))
    try:
        schedule = Schedule(
            law, offset=get('offset', 0.0), gravity=get('gravity', 9.80665),
            a=get('linear.a', 1.0), b=get('linear.b', 0.0), x=get('table.x', ()),
            omega_n=get('table.omega_n', ()), zeta=get('table.zeta', ()),
            minimum=None if minimum == -1e6 else minimum, maximum=maximum)
    except ScheduleError as error:
        raise ConfigError(f'schedule {name} ({law}): {error}') from None
    plan_topic = str(get('plan_topic', ''))
    weights = get('plan_weights', 'position')
    if weights not in PLAN_AMPLITUDE_POWER:
        raise ConfigError(f'{name}.plan_weights={weights!r} is not one of: '
                          f'{", ".join(PLAN_WEIGHTS)}')
    if plan_topic and not get('joint', ''):
        raise ConfigError(f'{name}.plan_topic={plan_topic!r} needs {name}.joint: the joint of '
                          'the plan that is the variable')
    if plan_topic and schedule.variables != 1:
        raise ConfigError(f'{name}.plan_topic: a table over two variables cannot follow the '
                          'plan of one joint')
    return ScheduleConfig(name, schedule, tuple(t for t in targets if t in channels),
                          tuple(t for t in targets if t in modes), float(get('rate_hz', 20.0)),
                          float(get('dead_band', 0.0)), float(get('timeout_s', 1.0)),
                          plan_topic, PLAN_AMPLITUDE_POWER[weights])


def read_plan(config: ScheduleConfig, joint: str, joint_names: Sequence[str],
              times_ns: Sequence[int], positions, velocities=None, accelerations=None,
              effort=None, stamp_ns: int = 0, receipt_ns: int = 0,
              current: Optional[float] = None) -> HermiteTrajectory:
    """
    Check a plan of the variable (a JointTrajectory's fields); return its motion of ``joint``.

    The whole message is checked as :class:`peis_ros.core.trajectory.JointTrajectoryData`
    checks a trajectory (finite values, strictly increasing times, the last point at rest...),
    then ``joint`` must be in it, and the law must accept every planned value at the knots.
    It runs as the joint_trajectory_controller would run it (``header.stamp`` ``stamp_ns`` 0:
    from ``receipt_ns``, the clock's ns when it came; a first point after that bridged from
    ``current``, the measured variable): the returned trajectory of the one joint has its
    origin (``origin_ns``) at ``receipt_ns``.

    Raises
    ------
    ConfigError
        Why the plan is refused (it changes nothing).

    """
    try:
        data = JointTrajectoryData.from_points(joint_names, times_ns, positions, velocities,
                                               accelerations, effort, stamp_ns=stamp_ns)
    except TrajectoryError as error:
        raise ConfigError(f'plan refused: {error}') from None
    if joint not in data.joint_names:
        raise ConfigError(f'plan refused: joint {joint!r} is not in it (joints: '
                          f'{list(data.joint_names)})')
    column = [data.joint_names.index(joint)]
    single = data._replace(joint_names=(joint,), positions=data.positions[:, column],
                           velocities=None if data.velocities is None
                           else data.velocities[:, column],
                           accelerations=None if data.accelerations is None
                           else data.accelerations[:, column])
    try:
        plan = raw_command(single, (joint,), int(receipt_ns),
                           None if current is None else [float(current)])
        second = (plan.accelerations[:, 0] if plan.accelerations is not None
                  else [0.0] * len(plan.offsets_ns))
        planned_frequency(config.schedule, plan.positions[:, 0], second)
    except (TrajectoryError, ScheduleError) as error:
        raise ConfigError(f'plan refused: {error}') from None
    return plan


def phase_spaced_plan(plan_design: PlanDesign, config: ScheduleConfig,
                      spaced: Callable[[ImpulseTrain, float], ImpulseTrain],
                      sample_period: float) -> PlanDesign:
    """
    Return ``plan_design`` with the shapers of ``config``'s targets phase-spaced by ``spaced``.

    ``spaced(train, omega_design)`` re-spaces one mode's train (designed for the constant
    ``omega_design``, rad/s): :func:`peis_ros.core.schedule.planned_shaper` over the plan.
    The target channels' primary mode on every axis, and the target extra modes on every
    channel they shape, are re-spaced, discretized and combined again; the other modes and
    channels are kept as designed. Disabled shapers stay as they are.

    Raises
    ------
    ConfigError
        Why a train cannot be re-spaced (the plan gives a frequency out of range) or
        discretized (the span is too long).

    """
    plan = plan_design.plan
    done: Dict[int, AxisDesign] = {}
    channels = []
    for channel, designs in plan_design.channels:
        extra = [m.name for m in plan.modes if m.applies_to(channel)]
        targets = ([0] if channel in config.channels else []) + [
            1 + extra.index(mode) for mode in config.modes if mode in extra]
        axis_designs = []
        for axis_design in designs:
            if not targets or not axis_design.enabled:
                axis_designs.append(axis_design)
                continue
            if id(axis_design) not in done:
                modes = list(axis_design.designs)
                for index in targets:
                    design = modes[index]
                    try:
                        train = spaced(design.train, design.config.omega_n)
                    except ScheduleError as error:
                        raise ConfigError(f'schedule {config.name}: {error}') from None
                    modes[index] = realize(design.config, train, sample_period)
                done[id(axis_design)] = combine_designs(modes, sample_period)
            axis_designs.append(done[id(axis_design)])
        channels.append((channel, tuple(axis_designs)))
    return plan_design._replace(channels=tuple(channels))
