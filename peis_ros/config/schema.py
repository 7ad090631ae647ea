"""
The parameter schema of both nodes: every parameter as data, and the checks of its values.

Pure Python on the core, no ROS import. Each parameter of the peis_shaper node (node-wide, per
channel, per extra mode) and of the peis_identifier node is a :class:`ParameterSpec` row here:
name, type, default, range or string choices, description, read-only. The node layer builds the
ROS descriptors from these rows (:mod:`peis_ros.node.parameters`) and passes in the choices it
implements (the channel codecs, the executors, the QoS reliabilities, the message types the
identifier reads), so that each list is kept where its implementation is. The shaper choices
and their descriptions come from the shaper registry (:data:`peis_ros.core.shapers.SHAPERS`).

Every string choice is checked in one place, :func:`check_value`, every range by
:func:`range_error`; a name no node parameter has is refused by
:func:`unknown_parameters_error` with the closest known name. What the shaper values make (the
shaping plan and its design) is :mod:`peis_ros.config.plan`.
"""

import difflib
from typing import Any, Callable, Dict, Iterable, List, NamedTuple, Optional, Sequence, Tuple

from peis_ros.core.checks import DESIGN_METHODS, UNCERTAINTY_MAX, UNCERTAINTY_MIN
from peis_ros.core.discrete import DISCRETIZATION_METHODS
from peis_ros.core.negative import DEFAULT_NEGATIVE_AMPLITUDE
from peis_ros.core.shapers import CUSTOM_TIME_UNITS, DEFAULT_UNCERTAINTY, SHAPER_NAMES, SHAPERS
from peis_ros.identification.adaptive import WINDOW_MODES
from peis_ros.identification.identify import DEFAULT_MIN_SIGNIFICANCE, MAX_MODES

__all__ = [
    'ConfigError', 'ParameterSpec', 'TYPE_WORDS', 'check_value', 'range_error', 'users_of',
    'SHAPER_PARAMETERS', 'OUTPUT_PARAMETERS', 'startup_parameters', 'node_parameters',
    'NODE_PARAMETER_NAMES', 'MODES', 'INTERFACES', 'VELOCITY_TYPES', 'DISCRETIZATIONS',
    'channel_parameters', 'interface_parameter', 'AXIS_FIELDS', 'axis_parameters',
    'MODE_FIELDS', 'MODE_DEFAULTS', 'mode_parameters', 'identifier_parameters',
    'known_parameter_names', 'unknown_parameters_error', 'defaults', 'TRAJECTORY_TYPE',
    'STATE_TYPES', 'OVER_DURATION_CHOICES', 'trajectory_parameters', 'trajectory_parameter_names',
    'misplaced_parameters',
]

# How the samples are taken (peis_ros.node.runtime has a channel class of each).
MODES = ('timer', 'message')
# What a channel commands: position (rest at the first input, held when the source goes
# quiet) or velocity (rest at zero, brought to zero shaped when the source goes quiet).
INTERFACES = ('position', 'velocity')
# The channel types whose <channel>.interface defaults to velocity.
VELOCITY_TYPES = ('twist', 'twist_stamped')
# The names the core accepts (one source of truth).
DISCRETIZATIONS = DISCRETIZATION_METHODS

# Parameter types (the ParameterType of each is in peis_ros.node.parameters), as users write
# them.
TYPE_WORDS = {
    'bool': 'a bool', 'integer': 'an integer', 'double': 'a double', 'string': 'a string',
    'string_array': 'a list of strings', 'double_array': 'a list of doubles',
}


class ConfigError(ValueError):
    """A parameter value the node cannot run with; the message says which and why."""


class ParameterSpec(NamedTuple):
    """
    One node parameter: name, default, description, range and allowed string values.

    ``default`` None means "no default": the parameter is declared with its type only and is
    unset unless given (``type_`` says which type, one of ``TYPE_WORDS``).
    """

    name: str
    default: Any
    description: str
    read_only: bool = False
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    choices: Tuple[str, ...] = ()
    type_: Optional[str] = None
    constraints: str = ''

    @property
    def kind(self) -> str:
        """Return the parameter's type: 'bool', 'integer', 'double', 'string', 'string_array'."""
        if self.type_ is not None:
            return self.type_
        if isinstance(self.default, bool):
            return 'bool'
        if isinstance(self.default, int):
            return 'integer'
        if isinstance(self.default, float):
            return 'double'
        if isinstance(self.default, str):
            return 'string'
        return 'string_array'

    def type_word(self) -> str:
        """Return the type as a user writes it: 'a double', 'a list of strings'..."""
        word = TYPE_WORDS[self.kind]
        return word + ' (true or false)' if self.kind == 'bool' else word


def check_value(spec: ParameterSpec, value: Any) -> Any:
    """Check a value against the string choices of ``spec``; return it or raise ConfigError."""
    if spec.choices and value not in spec.choices:
        raise ConfigError(f'{spec.name}={value!r} is not one of: {", ".join(spec.choices)}')
    return value


def range_error(spec: ParameterSpec, value: float) -> Optional[str]:
    """Return '<value> is outside [<minimum>, <maximum>]' if ``value`` is, else None."""
    if spec.minimum is None or spec.minimum <= value <= spec.maximum:
        return None
    return f'{value:g} is outside [{spec.minimum:g}, {spec.maximum:g}]'


def users_of(argument: str) -> str:
    """Return the names of the registered shapers whose design reads ``argument``."""
    return ', '.join(kind.name for kind in SHAPERS if argument in kind.uses)


# --------------------------------------------------------------------------------------------
# The peis_shaper node.

# The parameters that define the shaper; all writable at run time.
SHAPER_PARAMETERS = (
    ParameterSpec(
        'shaper', 'pei',
        'Input shaper: ' + '; '.join(f'{kind.name} ({kind.summary})' for kind in SHAPERS)
        + '.',
        choices=SHAPER_NAMES),
    ParameterSpec(
        'humps', 2,
        f'Humps of the PEI sensitivity curve (used by {users_of("humps")}): 1, 2 or 3. More '
        'humps: wider insensitivity, 2, 3 or 4 half damped periods of delay.',
        minimum=1, maximum=3),
    ParameterSpec(
        'zeta', 0.05,
        'Damping ratio of the mode to cancel (0 <= zeta < 1; 0.0 undamped).',
        minimum=0.0, maximum=0.99),
    ParameterSpec(
        'omega_n', 12.566370614359172,
        'Natural frequency of the mode to cancel, rad/s (2*pi*f for f in Hz; default 2 Hz).',
        minimum=1e-3, maximum=1e5),
    ParameterSpec(
        'vtol', 0.05,
        'Tolerable residual vibration, a fraction (0.05 = 5 %): the hump height, or the bound '
        f'on the uncertainty band, of {users_of("vtol")} (ignored by the other shapers).',
        minimum=1e-3, maximum=0.5),
    ParameterSpec(
        'uncertainty', DEFAULT_UNCERTAINTY,
        f'Fractional uncertainty u of omega_n (used by {users_of("uncertainty")}; 0.3 for '
        '+-30 %): the band omega_n (1 - u) to omega_n (1 + u) on which V <= vtol.',
        minimum=UNCERTAINTY_MIN, maximum=UNCERTAINTY_MAX),
    ParameterSpec(
        'design', 'exact',
        f'Design method (used by {users_of("method")}): exact (hump peaks solved to equal vtol) '
        "or fit (the published formulas: the paper's for pei, only on their region; "
        "Singhose's EI fits, 5 % only for ei2 and ei3).",
        choices=DESIGN_METHODS),
    ParameterSpec(
        'discretization', 'exact',
        'How impulses between samples are realized: exact (discrete ZV factors: unit DC gain '
        'and exact notches), linear (split between neighbouring samples) or round.',
        choices=DISCRETIZATIONS),
    ParameterSpec(
        'allow_negative', False,
        'true: allow shapers with negative impulses (um_zv, um_zvd, sna, a custom sequence '
        'with a negative amplitude; auto considers them only then). Shorter, but their shaped '
        'command swings back and forth and their gain above the mode exceeds 1: they can '
        'exceed actuator limits and excite higher modes (docs/node.md, "Negative shapers").'),
    ParameterSpec(
        'negative_amplitude', DEFAULT_NEGATIVE_AMPLITUDE,
        f'The size P of the negative impulse -P of {users_of("negative_amplitude")} '
        '(1: unity magnitude).',
        minimum=1e-3, maximum=1.0),
    ParameterSpec(
        'custom_amplitudes', None,
        f'{users_of("custom_amplitudes")}: the impulse amplitudes, summing to 1 within 1e-9.',
        type_='double_array', constraints='finite; as many as custom_times'),
    ParameterSpec(
        'custom_times', None,
        f'{users_of("custom_times")}: the impulse times, from 0, strictly increasing, in '
        'custom_time_unit.',
        type_='double_array', constraints='finite; the first 0; increasing'),
    ParameterSpec(
        'custom_time_unit', 's',
        f'{users_of("custom_time_unit")}: the unit of custom_times: s, or periods '
        '(2 pi / omega_n: the sequence follows omega_n).',
        choices=CUSTOM_TIME_UNITS),
    ParameterSpec(
        'enabled', True,
        'false: pass the input through unshaped (bumpless); true: shape it.'),
)
SHAPER_SPECS = {spec.name: spec for spec in SHAPER_PARAMETERS}

# Writable parameters that do not change the shaper.
OUTPUT_PARAMETERS = (
    ParameterSpec(
        'publish_when_settled', True,
        'Timer mode: keep publishing at rate_hz when the output has settled (controllers '
        'expect a steady stream); false: publish only while the output moves.'),
    ParameterSpec(
        'input_timeout_s', 0.5,
        'Timer mode, twist and twist_stamped channels: seconds (steady clock, or simulated time '
        'with use_sim_time) without an '
        'accepted input after which the velocity command is brought to zero, shaped (a source '
        'that died must not leave its last velocity streaming); 0: never. Position channels '
        'hold their last setpoint.',
        minimum=0.0, maximum=3600.0),
)


def startup_parameters(executors: Sequence[str], default_executor: str,
                       reliabilities: Sequence[str]) -> Tuple[ParameterSpec, ...]:
    """
    Return the read-only parameters fixed at start-up.

    ``executors`` (with the default one) and ``reliabilities`` are the node layer's: it spins
    the executors (:mod:`peis_ros.node.spinning`) and maps the reliabilities to rclpy's QoS
    (:mod:`peis_ros.node.parameters`).
    """
    return (
        ParameterSpec(
            'rate_hz', 100.0,
            'Sample rate, Hz: the timer rate (mode timer) or the expected message rate (mode '
            'message). The shaper is discretized at 1/rate_hz.',
            read_only=True, minimum=1.0, maximum=10000.0),
        ParameterSpec(
            'mode', 'timer',
            'timer: sample the latest input at rate_hz (zero-order hold) and publish every '
            'tick; message: every input message is one sample at 1/rate_hz, published at once.',
            read_only=True, choices=MODES),
        ParameterSpec(
            'channels', ['setpoint'],
            'Names of the setpoint streams to shape; each has <name>.type, .interface, '
            '.input_topic, .output_topic, .axes and (joint_state) .joints parameters.',
            read_only=True, constraints='names of letters, digits and _, starting with a letter'),
        ParameterSpec(
            'qos_depth', 10,
            'History depth of the input subscriptions and output publishers.',
            read_only=True, minimum=1, maximum=10000),
        ParameterSpec(
            'qos_reliability', 'reliable',
            'Reliability of the input subscriptions and output publishers.',
            read_only=True, choices=tuple(reliabilities)),
        ParameterSpec(
            'max_axes', 256,
            'Largest number of values per message; larger messages are dropped (too_large).',
            read_only=True, minimum=1, maximum=65536),
        ParameterSpec(
            'executor', default_executor,
            'rclpy executor of the samples (the parameter services have a thread of their '
            'own): events (rclpy.experimental.EventsExecutor, the default: about half the CPU '
            'of the other at 1 kHz, spun in spin_once loops) or single_threaded '
            '(rclpy.executors.SingleThreadedExecutor).',
            read_only=True, choices=tuple(executors)),
        ParameterSpec(
            'modes', None,
            'Names of extra modes to cancel besides the primary one (shaper, omega_n, zeta...); '
            'each has live <mode>.shaper, .humps, .zeta, .omega_n (required), .vtol and '
            '.channels parameters. An axis is shaped by the primary shaper convolved with every '
            "extra mode's that applies to its channel. Declared only when given (default none).",
            read_only=True, type_='string_array',
            constraints='names of letters, digits and _, starting with a letter; not a channel'),
        ParameterSpec(
            'schedules', None,
            'Names of schedules: each moves the primary mode of channels, or extra modes, with a '
            'measured variable (<schedule>.law, .topic, .applies_to ...: '
            'peis_ros.config.schedules, docs/node.md). Declared only when given (default none).',
            read_only=True, type_='string_array',
            constraints='names of letters, digits and _; not a channel or mode'),
    )


def node_parameters(executors: Sequence[str], default_executor: str,
                    reliabilities: Sequence[str]) -> Tuple[ParameterSpec, ...]:
    """Return every node-wide parameter, in declaration order (see startup_parameters)."""
    return (SHAPER_PARAMETERS + OUTPUT_PARAMETERS
            + startup_parameters(executors, default_executor, reliabilities))


# The names of the node-wide parameters (they do not depend on the node layer's choices).
NODE_PARAMETER_NAMES = tuple(spec.name for spec in node_parameters((), '', ()))


def channel_parameters(channel: str, max_axes: int,
                       types: Tuple[str, ...] = ()) -> Tuple[ParameterSpec, ...]:
    """Return the read-only per-channel parameters ``<channel>.type`` etc.; ``types``: choices."""
    return (
        ParameterSpec(
            f'{channel}.type', 'float64_multi_array',
            'Message type of the channel: float64, float64_multi_array (ros2_control '
            'forward_command_controller), joint_state (position and velocity shaped), twist, '
            'twist_stamped or joint_trajectory (trajectory_msgs/JointTrajectory, shaped '
            "exactly in the joint_trajectory_controller's interpolation).",
            read_only=True, choices=tuple(types)),
        ParameterSpec(
            f'{channel}.input_topic', channel,
            'Topic the setpoints come in on (relative names resolve in the node namespace).',
            read_only=True),
        ParameterSpec(
            f'{channel}.output_topic', f'{channel}_shaped',
            'Topic the shaped setpoints go out on.', read_only=True),
        ParameterSpec(
            f'{channel}.axes', 0,
            'Number of values (joints for joint_state) per message; 0: fixed by the first '
            'message.', read_only=True, minimum=0, maximum=max_axes),
        ParameterSpec(
            f'{channel}.joints', None,
            'joint_state and joint_trajectory only: joint names in output order; inputs are '
            'mapped by name and must '
            'name exactly these joints. Declared only when given (a non-empty list); without '
            'it the names of the first message are the joints.',
            read_only=True, type_='string_array'),
        ParameterSpec(
            f'{channel}.align_delays', False,
            'true: delay each axis by the difference between the largest group delay '
            "(centroid sum A_i t_i) of the channel's shapers and its own, so that every axis "
            'has the same delay and a coordinated move keeps its path (per-axis omega_n); '
            'kept on every retune.', read_only=True),
    )


def interface_parameter(channel: str, channel_type: str) -> ParameterSpec:
    """Return the read-only ``<channel>.interface``, its default given by the channel's type."""
    default = 'velocity' if channel_type in VELOCITY_TYPES else 'position'
    return ParameterSpec(
        f'{channel}.interface', default,
        'What the channel commands (default velocity for twist and twist_stamped, else '
        'position). position: the shaper starts at rest at the first input and holds the last '
        'setpoint when the input goes quiet. velocity: it starts at rest at zero (the first '
        'command is shaped from 0) and, in timer mode, brings the command to zero, shaped, '
        'after input_timeout_s without input (e.g. a forward velocity controller).',
        read_only=True, choices=INTERFACES)


# The shaper parameters a channel may set per axis: <channel>.omega_n, <channel>.zeta.
AXIS_FIELDS = ('omega_n', 'zeta')
_AXIS_WORDS = {'omega_n': 'Natural frequency of the primary mode per axis, rad/s',
               'zeta': 'Damping ratio of the primary mode per axis'}
_AXIS_UNITS = {'omega_n': ' rad/s', 'zeta': ''}


def axis_parameters(channel: str) -> Tuple[ParameterSpec, ...]:
    """Return the live per-axis ``<channel>.omega_n`` and ``<channel>.zeta`` (double arrays)."""
    order = ('one value for every axis of the channel, or one per axis (joint_state: in the '
             'order of <channel>.joints, else of the first message)')
    return tuple(
        ParameterSpec(
            f'{channel}.{field}', None,
            f'{_AXIS_WORDS[field]}: [] the node-wide {field}, {order}.', type_='double_array',
            constraints=f'each {SHAPER_SPECS[field].minimum:g} .. '
                        f'{SHAPER_SPECS[field].maximum:g}{_AXIS_UNITS[field]}; 0, 1 or axes '
                        'values')
        for field in AXIS_FIELDS)


# The shaper parameters an extra mode sets (<mode>.shaper...); the others are the node-wide
# ones. Their defaults (omega_n has none: it is required).
MODE_FIELDS = ('shaper', 'humps', 'zeta', 'omega_n', 'vtol')
MODE_DEFAULTS = {'shaper': 'zvd', 'humps': 2, 'zeta': 0.0, 'vtol': 0.05}
_MODE_WORDS = {
    'shaper': "Shaper of extra mode {mode} (any of the node's shaper choices; default zvd).",
    'humps': 'Humps of extra mode {mode} (pei, default 2).',
    'zeta': 'Damping ratio of extra mode {mode} (default 0.0).',
    'omega_n': 'Natural frequency of extra mode {mode}, rad/s (required).',
    'vtol': 'Tolerable residual vibration of extra mode {mode} (default 0.05).',
}


def mode_parameters(mode: str) -> Tuple[ParameterSpec, ...]:
    """Return the live parameters ``<mode>.shaper`` etc. of extra mode ``mode``."""
    specs = tuple(
        SHAPER_SPECS[field]._replace(
            name=f'{mode}.{field}', default=MODE_DEFAULTS.get(field),
            description=_MODE_WORDS[field].format(mode=mode),
            type_=SHAPER_SPECS[field].kind)
        for field in MODE_FIELDS)
    return specs + (ParameterSpec(
        f'{mode}.channels', None,
        f'Channels extra mode {mode} applies to; [] (the default): every channel.',
        type_='string_array'),)


# --------------------------------------------------------------------------------------------
# The peis_identifier node.

def identifier_parameters(measurement_types: Sequence[str], command_types: Sequence[str],
                          fields: Sequence[str]) -> Tuple[ParameterSpec, ...]:
    """
    Return the parameters of the peis_identifier node.

    ``measurement_types``, ``command_types`` and the message ``fields`` it reads are the
    node's (:mod:`peis_ros.node.identifier_node` has a reader of each).
    """
    return (
        ParameterSpec('measurement.type', 'float64',
                      'Message type of the measurement: float64, float64_multi_array, '
                      'joint_state or imu.', read_only=True, choices=tuple(measurement_types)),
        ParameterSpec('measurement.topic', 'measurement', 'Topic of the measurement (relative '
                      'names resolve in the node namespace).', read_only=True),
        ParameterSpec('measurement.field', '',
                      'imu: linear_acceleration (default) or angular_velocity; joint_state: '
                      'position (default), velocity or effort; ignored otherwise.',
                      read_only=True, choices=('',) + tuple(fields)),
        ParameterSpec('measurement.axes', ['0'],
                      'The measured axes, each identified on its own: imu x, y, z; joint_state '
                      'joint names (or indices); float64_multi_array indices; float64 ignores '
                      'it.', read_only=True),
        ParameterSpec('measurement.rate_hz', 100.0,
                      'Sample rate of the measurement, Hz: its samples are taken as uniformly '
                      'spaced at this rate (one sample per message).', read_only=True,
                      minimum=0.01, maximum=100000.0),
        ParameterSpec('command.type', 'float64_multi_array',
                      'Message type of the command stream: float64, float64_multi_array or '
                      'joint_state (positions).', read_only=True, choices=tuple(command_types)),
        ParameterSpec('command.topic', 'setpoint_shaped',
                      "The command the machine follows (the shaper's output; its input works "
                      'too).', read_only=True),
        ParameterSpec('command.index', 0,
                      'input_output windows: the command value (index) the measured axes '
                      'respond to.', read_only=True, minimum=0, maximum=65535),
        ParameterSpec('window.kind', 'residual',
                      'What is analysed: residual (output only: the vibration once the command '
                      'is at rest after a move) or input_output (the move and the rest after '
                      'it, against the command).', read_only=True, choices=WINDOW_MODES),
        ParameterSpec('window.min_s', 1.0,
                      'Shortest window analysed, s (longer than the gaps between the steps of '
                      'a shaped command).', minimum=0.01, maximum=3600.0),
        ParameterSpec('window.max_s', 2.0, 'Longest window, s: a window is analysed once this '
                      'long, or when the next move starts.', minimum=0.01, maximum=3600.0),
        ParameterSpec('window.settle_s', 0.02, 'Time the command must rest before the window '
                      'starts, s.', minimum=0.0, maximum=60.0),
        ParameterSpec('window.lead_s', 0.1,
                      'input_output: samples before the move taken too, s.',
                      minimum=0.0, maximum=60.0),
        ParameterSpec('rest_tolerance', 1e-9, 'Largest change of a command value between '
                      'samples that counts as rest (command units).', minimum=0.0, maximum=1e9),
        ParameterSpec('max_modes', MAX_MODES, 'Most modes identified per axis.', minimum=1,
                      maximum=MAX_MODES),
        ParameterSpec('trend_order', 1, 'Degree of the polynomial trend co-fitted per window '
                      '(-1 none, 0 offset, 1 offset and drift...).', minimum=-1, maximum=5),
        ParameterSpec('min_significance', DEFAULT_MIN_SIGNIFICANCE,
                      'Least drop of the residual sum of squares, in noise variances, a mode '
                      'must explain (pure noise reaches about 2 ln N).', minimum=1.0,
                      maximum=1e12),
        ParameterSpec('apply', False, 'true: retune target_node with the strongest mode of '
                      'target.axis (guarded), or put it into the table of target.schedule; '
                      'false: only report.'),
        ParameterSpec('target_node', 'peis_shaper', 'The shaper node to retune (its parameter '
                      'services), e.g. peis_shaper or /arm/peis_shaper.', read_only=True),
        ParameterSpec('target.axis', 0, 'Index into measurement.axes of the axis whose '
                      'strongest mode retunes the target.', minimum=0, maximum=65535),
        ParameterSpec('target.omega_n_parameter', 'omega_n', "The target's natural frequency "
                      'parameter (rad/s), a double (node-wide retunes: target.channel empty).',
                      read_only=True),
        ParameterSpec('target.zeta_parameter', 'zeta', "The target's damping ratio parameter.",
                      read_only=True),
        ParameterSpec('target.channel', '', 'A channel of the target: retune one axis of it '
                      "(its element of the target's <channel>.omega_n and <channel>.zeta, the "
                      "other axes kept) instead of the node-wide parameters; '' (default): "
                      'node-wide.', read_only=True),
        ParameterSpec('target.joint', '', 'With target.channel: the axis retuned, a joint name '
                      '(of <channel>.joints) or an index.', read_only=True),
        ParameterSpec('target.schedule', '', 'A table schedule of the target (one of its '
                      'schedules, law table): apply puts the mode into <schedule>.table at the '
                      'value of the variable of the schedule during the window (its topic and '
                      'type read from the target), with the same guards, instead of retuning '
                      "omega_n and zeta; '' (default): no schedule.", read_only=True,
                      constraints='a schedule name of the target; not with target.channel'),
        ParameterSpec('target.variable_tolerance', 0.01,
                      'target.schedule: the most the variable may move during a window (units '
                      'of the variable; more: no update), and how near an existing breakpoint '
                      'the value must be to replace it (else a breakpoint is added).',
                      minimum=0.0, maximum=1e6),
        ParameterSpec('min_confidence', 0.9, 'Least confidence (probability that the true '
                      'frequency is within 1 % of the estimate) that may retune.', minimum=0.0,
                      maximum=1.0),
        ParameterSpec('max_relative_change', 0.3, 'Largest relative omega_n change per retune; '
                      'a larger one is clipped to it.', minimum=0.001, maximum=10.0),
        ParameterSpec('min_interval_s', 1.0, 'Least time between two retunes, s.', minimum=0.0,
                      maximum=86400.0),
        ParameterSpec('hysteresis', 0.02, 'No retune for a relative omega_n change below this '
                      'fraction.', minimum=0.0, maximum=1.0),
        ParameterSpec('retune_zeta', True, 'Also retune the damping ratio (to the estimate).'),
        ParameterSpec('zeta_hysteresis', 0.02, 'No retune of zeta alone for a change below this '
                      '(absolute).', minimum=0.0, maximum=1.0),
    )


# --------------------------------------------------------------------------------------------
# Names.

# --------------------------------------------------------------------------------------------
# A joint_trajectory channel's own parameters (``<channel>.type: joint_trajectory``). Besides
# the parameters every channel has (input_topic, output_topic, joints) and the per-joint
# ``<channel>.omega_n`` / ``<channel>.zeta``, a trajectory channel has these, all read-only.
# They are declared only on trajectory channels; given to another channel, they are refused
# (:func:`misplaced_parameters`).

TRAJECTORY_TYPE = 'joint_trajectory'
# Where the joints' current state comes from: sensor_msgs/JointState (positions by name) or
# the JTC's control_msgs/JointTrajectoryControllerState (its reference: the last command).
STATE_TYPES = ('joint_state', 'controller_state')
# A goal whose shaped duration exceeds MoveIt's allowance: refused, or accepted with a warning.
OVER_DURATION_CHOICES = ('refuse', 'accept')


def trajectory_parameters(channel: str) -> Tuple[ParameterSpec, ...]:
    """Return the read-only parameters of trajectory channel ``channel``."""
    return (
        ParameterSpec(
            f'{channel}.state_topic', 'joint_states',
            "Topic of the joints' current state, the start of a trajectory whose first point "
            'is later than time_from_start 0 (nothing running).', read_only=True),
        ParameterSpec(
            f'{channel}.state_type', 'joint_state',
            'Message type of state_topic: joint_state (sensor_msgs/JointState) or '
            'controller_state (control_msgs/JointTrajectoryControllerState, its reference).',
            read_only=True, choices=STATE_TYPES),
        ParameterSpec(
            f'{channel}.max_points', 20000,
            'Most points of a trajectory taken in and of a shaped trajectory sent out; more '
            'is refused with the count (never truncated).', read_only=True, minimum=2,
            maximum=10_000_000),
        ParameterSpec(
            f'{channel}.allow_partial_joints', False,
            'Take trajectories naming only some joints (the others hold where they are, which '
            "must be at rest); like the JTC's allow_partial_joints_goal.", read_only=True),
        ParameterSpec(
            f'{channel}.join_tolerance', 1e-4,
            'A trajectory starting at time_from_start 0 while a shaped one runs must start '
            'where the running raw command is, within this (position units); it is then '
            'taken to start exactly there.', read_only=True, minimum=0.0, maximum=1e3),
        ParameterSpec(
            f'{channel}.replan_tolerance', 0.05,
            "A replan (time_from_start 0 while a shaped trajectory runs, MoveIt's kind) starts "
            'at the robot: within this (position units) of the running shaped command it is '
            'joined bumplessly (the raw command follows it offset, the offset fading over the '
            "shaper's duration); farther, and not at the raw command, it is refused.",
            read_only=True, minimum=0.0, maximum=1e3),
        ParameterSpec(
            f'{channel}.join_lead_s', 0.1,
            'A trajectory arriving while one runs takes over this long after it arrived '
            '(the running one goes on until then): shaping and sending it must fit in it, or '
            'the controller jumps by what the outputs diverged (counted, warned).',
            read_only=True, minimum=0.0, maximum=60.0),
        ParameterSpec(
            f'{channel}.controller_action', '',
            "The controller's FollowJointTrajectory action (e.g. "
            '/arm_controller/follow_joint_trajectory); non-empty: serve the proxy action '
            'action_server that shapes each goal and forwards it there.', read_only=True),
        ParameterSpec(
            f'{channel}.action_server', '~/follow_joint_trajectory',
            'Name of the proxy FollowJointTrajectory action (with controller_action).',
            read_only=True),
        ParameterSpec(
            f'{channel}.controller_timeout_s', 5.0,
            "How long a goal waits for the controller's action server before it is refused.",
            read_only=True, minimum=0.0, maximum=3600.0),
        ParameterSpec(
            f'{channel}.duration_scaling', 1.2,
            "MoveIt's allowed_execution_duration_scaling: a shaped goal may last this times "
            "the goal's duration plus duration_margin_s.", read_only=True, minimum=1.0,
            maximum=1e3),
        ParameterSpec(
            f'{channel}.duration_margin_s', 0.5,
            "MoveIt's allowed_goal_duration_margin, s.", read_only=True, minimum=0.0,
            maximum=3600.0),
        ParameterSpec(
            f'{channel}.over_duration', 'refuse',
            'A goal whose shaped duration exceeds that allowance: refuse (rejected, the reason '
            'logged) or accept (forwarded, a warning logged).', read_only=True,
            choices=OVER_DURATION_CHOICES),
    )


def trajectory_parameter_names(channels: Iterable[str]) -> List[str]:
    """Return the names of the trajectory parameters of ``channels``."""
    return [spec.name for channel in channels for spec in trajectory_parameters(channel)]


def misplaced_parameters(given: Iterable[str], stream_channels: Iterable[str]) -> List[str]:
    """Return the ``given`` trajectory parameters that name a channel of another type."""
    names = set(trajectory_parameter_names(stream_channels))
    return sorted(name for name in given if name in names)


def known_parameter_names(channels: Iterable[str], max_axes: int = 256,
                          modes: Iterable[str] = ()) -> List[str]:
    """Return the names of the shaper node's parameters with ``channels`` and ``modes``."""
    names = list(NODE_PARAMETER_NAMES)
    for channel in channels:
        names += [spec.name for spec in channel_parameters(channel, max_axes)]
        names.append(f'{channel}.interface')
        names += [spec.name for spec in axis_parameters(channel)]
        names += [spec.name for spec in trajectory_parameters(channel)]
    for mode in modes:
        names += [spec.name for spec in mode_parameters(mode)]
    return names


def unknown_parameters_error(given: Iterable[str], known: Iterable[str],
                             allowed: Iterable[str] = (),
                             allowed_prefixes: Tuple[str, ...] = (),
                             explain: Optional[Callable[[str], Optional[str]]] = None
                             ) -> Optional[str]:
    """
    Return the refusal of the ``given`` parameter names that are not ``known``, or None.

    Names in ``allowed`` or starting with one of ``allowed_prefixes`` (those rclpy declares
    on every node: :func:`peis_ros.node.parameters.refuse_unknown_parameters`) pass too but
    are never suggested. Each unknown name comes with the closest known one, if any, so that a
    misspelling (``omegan_n``) is never silently ignored: ``unknown parameter 'omegan_n' (did
    you mean 'omega_n'?)``; ``explain(name)``, when given and not None for the name, says
    instead why the name is unknown.
    """
    known = list(known)
    allowed = set(known) | set(allowed)
    unknown = sorted(name for name in set(given) if name not in allowed
                     and not name.startswith(tuple(allowed_prefixes)))
    if not unknown:
        return None
    described = []
    for name in unknown:
        why = explain(name) if explain is not None else None
        if why is not None:
            described.append(f"'{name}' ({why})")
            continue
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        described.append(f"'{name}'" + (f" (did you mean '{close[0]}'?)" if close else ''))
    plural = 's' if len(unknown) > 1 else ''
    return f'unknown parameter{plural} {", ".join(described)}'


def defaults(specs: Optional[Iterable[ParameterSpec]] = None) -> Dict[str, Any]:
    """Return the default value of each parameter of ``specs`` (the shaper node's) by name."""
    if specs is None:  # the peis_shaper node's node-wide parameters (peis_design, peis_identify)
        specs = node_parameters((), '', ())
    return {spec.name: spec.default for spec in specs}
