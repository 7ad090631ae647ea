"""
Parameters of the peis_shaper node: declarations, checks and the shaper they describe.

No node here, only data and pure functions, so the checks can be tested without ROS: the node
declares every :class:`ParameterSpec` with its descriptor, checks the values with
:func:`check_value` and builds its shaper with :func:`build_shaper`.
"""

import re
from typing import Any, Dict, NamedTuple, Optional, Tuple

from peis_ros.discrete import DiscreteShaper, DISCRETIZATION_METHODS, discretize
from peis_ros.shapers import DESIGN_METHODS, ImpulseTrain, make_shaper, SHAPER_NAMES
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType

__all__ = [
    'ConfigError', 'ParameterSpec', 'NODE_PARAMETERS', 'SHAPER_PARAMETERS', 'CHANNEL_TYPES',
    'MODES', 'EXECUTORS', 'RELIABILITIES', 'channel_parameters', 'check_value',
    'check_channel_name', 'ShaperConfig', 'ShaperDesign', 'build_shaper', 'design_train',
    'realize',
]

CHANNEL_TYPES = ('float64', 'float64_multi_array', 'joint_state', 'twist', 'twist_stamped')
MODES = ('timer', 'message')
EXECUTORS = ('single_threaded', 'events')
RELIABILITIES = ('reliable', 'best_effort')
# The names the core accepts (one source of truth).
DISCRETIZATIONS = DISCRETIZATION_METHODS

# ParameterType names used in messages to users, as they would write them in YAML.
_TYPE_WORDS = {
    ParameterType.PARAMETER_BOOL: 'a bool (true or false)',
    ParameterType.PARAMETER_INTEGER: 'an integer',
    ParameterType.PARAMETER_DOUBLE: 'a double',
    ParameterType.PARAMETER_STRING: 'a string',
    ParameterType.PARAMETER_STRING_ARRAY: 'a list of strings',
}


# Longest shaper (samples) the node accepts: 200 s at 1 kHz, a PEI-IS3 of a 0.01 Hz mode. The
# streaming buffer is 2 (span + 1) x axes floats, 3.2 MB per axis at this bound.
MAX_SPAN_SAMPLES = 200_000


class ConfigError(ValueError):
    """A parameter value the node cannot run with; the message says which and why."""


class ParameterSpec(NamedTuple):
    """
    One declared parameter: name, default, descriptor content and allowed string values.

    ``default`` None means "no default": the parameter is declared with its type only and is
    unset unless given (``type_`` says which type).
    """

    name: str
    default: Any
    description: str
    read_only: bool = False
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    choices: Tuple[str, ...] = ()
    type_: Optional[int] = None
    constraints: str = ''

    @property
    def parameter_type(self) -> int:
        """Return the rcl_interfaces ParameterType of the parameter."""
        if self.type_ is not None:
            return self.type_
        if isinstance(self.default, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(self.default, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(self.default, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(self.default, str):
            return ParameterType.PARAMETER_STRING
        return ParameterType.PARAMETER_STRING_ARRAY

    def descriptor(self) -> ParameterDescriptor:
        """Return the descriptor ``ros2 param describe`` shows: statically typed, with range."""
        descriptor = ParameterDescriptor(
            name=self.name, type=self.parameter_type, description=self.description,
            read_only=self.read_only, dynamic_typing=False)
        constraints = [self.constraints] if self.constraints else []
        if self.choices:
            constraints.append('one of: ' + ', '.join(self.choices))
        descriptor.additional_constraints = '; '.join(constraints)
        if self.minimum is not None:
            if self.parameter_type == ParameterType.PARAMETER_INTEGER:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(self.minimum), to_value=int(self.maximum), step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.minimum), to_value=float(self.maximum), step=0.0)]
        return descriptor

    def type_word(self) -> str:
        """Return the type as a user writes it: 'a double', 'a list of strings'..."""
        return _TYPE_WORDS[self.parameter_type]


# The parameters that define the shaper; all writable at run time.
SHAPER_PARAMETERS = (
    ParameterSpec(
        'shaper', 'pei',
        'Input shaper: pei (PEI-IS, robust, see humps and vtol), zv, zvd, zvdd, zvddd, '
        'ei, ei2, ei3 (one- to three-hump EI, humps at vtol), si (specified insensitivity: '
        'V <= vtol on omega_n (1 -+ uncertainty)), auto (the shortest of these that keeps '
        'V <= vtol on that band; the choice is on /diagnostics) or none (no shaping).',
        choices=SHAPER_NAMES),
    ParameterSpec(
        'humps', 2,
        'Humps of the PEI sensitivity curve (shaper pei only): 1, 2 or 3. More humps: wider '
        'insensitivity, 2, 3 or 4 half damped periods of delay.',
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
        'Tolerable residual vibration, a fraction (0.05 = 5 %): the hump height of pei and '
        'the EI family, the bound of si and auto (ignored by zv and zvd^k).',
        minimum=1e-3, maximum=0.5),
    ParameterSpec(
        'uncertainty', 0.2,
        'shaper si and auto: fractional uncertainty u of omega_n (0.3 for +-30 %): the band '
        'omega_n (1 - u) to omega_n (1 + u) on which V <= vtol (ignored by the others).',
        minimum=0.01, maximum=0.7),
    ParameterSpec(
        'design', 'exact',
        'PEI and EI-family design: exact (hump peaks solved to equal vtol) or fit (the '
        "published formulas: the paper's for pei, only on their region; Singhose's EI fits, "
        '5 % only for ei2 and ei3).',
        choices=DESIGN_METHODS),
    ParameterSpec(
        'discretization', 'exact',
        'How impulses between samples are realized: exact (discrete ZV factors: unit DC gain '
        'and exact notches), linear (split between neighbouring samples) or round.',
        choices=DISCRETIZATIONS),
    ParameterSpec(
        'enabled', True,
        'false: pass the input through unshaped (bumpless); true: shape it.'),
)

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

# Read-only parameters fixed at start-up.
STARTUP_PARAMETERS = (
    ParameterSpec(
        'rate_hz', 100.0,
        'Sample rate, Hz: the timer rate (mode timer) or the expected message rate (mode '
        'message). The shaper is discretized at 1/rate_hz.',
        read_only=True, minimum=1.0, maximum=10000.0),
    ParameterSpec(
        'mode', 'timer',
        'timer: sample the latest input at rate_hz (zero-order hold) and publish every tick; '
        'message: every input message is one sample at 1/rate_hz, published at once.',
        read_only=True, choices=MODES),
    ParameterSpec(
        'channels', ['setpoint'],
        'Names of the setpoint streams to shape; each has <name>.type, .input_topic, '
        '.output_topic, .axes and .joints parameters.',
        read_only=True, constraints='names of letters, digits and _, starting with a letter'),
    ParameterSpec(
        'qos_depth', 10,
        'History depth of the input subscriptions and output publishers.',
        read_only=True, minimum=1, maximum=10000),
    ParameterSpec(
        'qos_reliability', 'reliable',
        'Reliability of the input subscriptions and output publishers.',
        read_only=True, choices=RELIABILITIES),
    ParameterSpec(
        'max_axes', 256,
        'Largest number of values per message; larger messages are dropped (too_large).',
        read_only=True, minimum=1, maximum=65536),
    ParameterSpec(
        'executor', 'single_threaded',
        'rclpy executor of the samples (the parameter services have a thread of their own): '
        'single_threaded (rclpy.executors.SingleThreadedExecutor) or events '
        '(rclpy.experimental.EventsExecutor: a fraction of the CPU per callback).',
        read_only=True, choices=EXECUTORS),
)

NODE_PARAMETERS = SHAPER_PARAMETERS + OUTPUT_PARAMETERS + STARTUP_PARAMETERS

_CHANNEL_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
_RESERVED = frozenset(spec.name for spec in NODE_PARAMETERS) | {'use_sim_time', 'qos_overrides'}


def check_channel_name(name: str) -> str:
    """Return ``name`` if it can name a channel (a parameter prefix and a topic), else raise."""
    if not _CHANNEL_NAME.match(name):
        raise ConfigError(
            f'channels: {name!r} is not a valid channel name (letters, digits and _, '
            'starting with a letter; it is also the default input topic)')
    if name in _RESERVED:
        raise ConfigError(f'channels: {name!r} is the name of a node parameter; '
                          'choose another channel name')
    return name


def channel_parameters(channel: str, max_axes: int) -> Tuple[ParameterSpec, ...]:
    """Return the read-only per-channel parameters ``<channel>.type`` etc."""
    return (
        ParameterSpec(
            f'{channel}.type', 'float64_multi_array',
            'Message type of the channel: float64, float64_multi_array (ros2_control '
            'forward_command_controller), joint_state (position and velocity shaped), twist '
            'or twist_stamped.',
            read_only=True, choices=CHANNEL_TYPES),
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
            'joint_state only: joint names in output order; inputs are mapped by name and must '
            'name exactly these joints. Unset: the names of the first message.',
            read_only=True, type_=ParameterType.PARAMETER_STRING_ARRAY),
    )


def check_value(spec: ParameterSpec, value: Any) -> Any:
    """Check a value the descriptor cannot check (string choices); return it or raise."""
    if spec.choices and value not in spec.choices:
        raise ConfigError(f'{spec.name}={value!r} is not one of: {", ".join(spec.choices)}')
    return value


class ShaperConfig(NamedTuple):
    """The shaper parameters, as the node holds them."""

    shaper: str
    humps: int
    zeta: float
    omega_n: float
    vtol: float
    design: str
    discretization: str
    enabled: bool
    uncertainty: float = 0.2

    @classmethod
    def from_mapping(cls, values: Dict[str, Any]) -> 'ShaperConfig':
        """Build from a name -> value mapping holding at least the shaper parameters."""
        return cls(**{name: values[name] for name in cls._fields})

    def summary(self) -> str:
        """Return the values that define the shaper, e.g. for error messages."""
        return (f'shaper={self.shaper}, humps={self.humps}, zeta={self.zeta:g}, '
                f'omega_n={self.omega_n:g} rad/s, vtol={self.vtol:g}, design={self.design}, '
                f'discretization={self.discretization}'
                + (f', uncertainty={self.uncertainty:g}' if self.shaper in ('si', 'auto')
                   else ''))


class ShaperDesign(NamedTuple):
    """A designed shaper: the continuous train and its realization at the node's rate."""

    config: ShaperConfig
    train: ImpulseTrain
    discrete: DiscreteShaper

    @property
    def active_train(self) -> ImpulseTrain:
        """Return the train the node applies: the identity when shaping is disabled."""
        return self.train if self.config.enabled else ImpulseTrain.identity()

    @property
    def active_discrete(self) -> DiscreteShaper:
        """Return the discrete shaper the node applies: the identity when shaping is disabled."""
        if self.config.enabled:
            return self.discrete
        return DiscreteShaper.identity(self.discrete.sample_period)


def design_train(config: ShaperConfig) -> ImpulseTrain:
    """
    Design the continuous shaper ``config`` describes (the costly part of build_shaper).

    Raises
    ------
    ConfigError
        With the core's reason when the design is impossible.

    """
    for spec in SHAPER_PARAMETERS:
        if spec.choices:
            check_value(spec, getattr(config, spec.name))
    try:
        return make_shaper(config.shaper, zeta=config.zeta, omega_n=config.omega_n,
                           vtol=config.vtol, humps=config.humps, method=config.design,
                           uncertainty=config.uncertainty)
    except ValueError as error:
        raise ConfigError(str(error)) from None


def realize(config: ShaperConfig, train: ImpulseTrain, sample_period: float) -> ShaperDesign:
    """
    Discretize ``train`` (designed from ``config``) at ``sample_period`` (s).

    Raises
    ------
    ConfigError
        With the core's reason when the discretization is impossible (rate too low).

    """
    try:
        if config.shaper == 'none':
            discrete = DiscreteShaper.identity(sample_period)
        else:
            discrete = discretize(train, sample_period, method=config.discretization)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if discrete.span > MAX_SPAN_SAMPLES:
        # The streaming buffer holds 2 (span + 1) samples per axis: refuse before allocating.
        lowest = config.omega_n * discrete.span / MAX_SPAN_SAMPLES
        raise ConfigError(
            f'omega_n={config.omega_n:g} rad/s at {1.0 / sample_period:g} Hz: the shaper spans '
            f'{discrete.span} samples ({discrete.duration:g} s), more than the '
            f'{MAX_SPAN_SAMPLES} the node buffers; use omega_n >= {lowest:.4g} rad/s or a '
            'lower rate_hz')
    return ShaperDesign(config, train, discrete)


def build_shaper(config: ShaperConfig, sample_period: float) -> ShaperDesign:
    """
    Design and discretize the shaper ``config`` describes at ``sample_period`` (s).

    Raises
    ------
    ConfigError
        With the core's reason when the design or its discretization is impossible.

    """
    return realize(config, design_train(config), sample_period)
