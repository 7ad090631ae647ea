"""
The shaper configuration: the node's parameters as data, their checks, design and realize.

Pure Python on the core, no ROS import: the design worker process imports only this layer
(and the core), and the node builds its ROS parameter descriptors from the
:class:`ParameterSpec` rows here (:mod:`peis_ros.params`). The shaper choices and their
descriptions come from the shaper registry (:data:`peis_ros.shapers.SHAPERS`).

Every string choice is checked in one place, :func:`check_value`; a :class:`ShaperConfig` is
checked by :meth:`ShaperConfig.check` on its way into :func:`design_train`.
"""

import difflib
from typing import Any, Dict, Iterable, List, NamedTuple, Optional, Tuple

from peis_ros.auto import UNCERTAINTY_MAX, UNCERTAINTY_MIN
from peis_ros.discrete import DiscreteShaper, DISCRETIZATION_METHODS, discretize
from peis_ros.shapers import DEFAULT_UNCERTAINTY, DESIGN_METHODS, ImpulseTrain, make_shaper
from peis_ros.shapers import SHAPER_NAMES, SHAPERS

__all__ = [
    'ConfigError', 'ParameterSpec', 'NODE_PARAMETERS', 'SHAPER_PARAMETERS', 'OUTPUT_PARAMETERS',
    'STARTUP_PARAMETERS', 'MODES', 'EXECUTORS', 'RELIABILITIES', 'DISCRETIZATIONS',
    'TYPE_WORDS', 'MAX_SPAN_SAMPLES', 'check_value', 'channel_parameters', 'defaults',
    'ShaperConfig', 'ShaperDesign',
    'build_shaper', 'design_train', 'realize', 'INTERFACES', 'VELOCITY_TYPES',
    'interface_parameter', 'known_parameter_names', 'unknown_parameters_error',
]

MODES = ('timer', 'message')
EXECUTORS = ('single_threaded', 'events')
RELIABILITIES = ('reliable', 'best_effort')
# What a channel commands: position (rest at the first input, held when the source goes
# quiet) or velocity (rest at zero, brought to zero shaped when the source goes quiet).
INTERFACES = ('position', 'velocity')
# The channel types whose <channel>.interface defaults to velocity.
VELOCITY_TYPES = ('twist', 'twist_stamped')
# Parameters rclpy itself declares (or reads) on every node: never unknown.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
RCLPY_PARAMETER_PREFIXES = ('qos_overrides.',)
# The names the core accepts (one source of truth).
DISCRETIZATIONS = DISCRETIZATION_METHODS

# Parameter types (the ParameterType of each is in peis_ros.params), as users write them.
TYPE_WORDS = {
    'bool': 'a bool', 'integer': 'an integer', 'double': 'a double', 'string': 'a string',
    'string_array': 'a list of strings',
}

# Longest shaper (samples) the node accepts: 200 s at 1 kHz, a PEI-IS3 of a 0.01 Hz mode. The
# streaming buffer is 2 (span + 1) x axes floats, 3.2 MB per axis at this bound.
MAX_SPAN_SAMPLES = 200_000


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


def _users(argument: str) -> str:
    """Return the names of the registered shapers whose design reads ``argument``."""
    return ', '.join(kind.name for kind in SHAPERS if argument in kind.uses)


# The parameters that define the shaper; all writable at run time.
SHAPER_PARAMETERS = (
    ParameterSpec(
        'shaper', 'pei',
        'Input shaper: ' + '; '.join(f'{kind.name} ({kind.summary})' for kind in SHAPERS)
        + '.',
        choices=SHAPER_NAMES),
    ParameterSpec(
        'humps', 2,
        f'Humps of the PEI sensitivity curve (used by {_users("humps")}): 1, 2 or 3. More '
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
        f'on the uncertainty band, of {_users("vtol")} (ignored by the other shapers).',
        minimum=1e-3, maximum=0.5),
    ParameterSpec(
        'uncertainty', DEFAULT_UNCERTAINTY,
        f'Fractional uncertainty u of omega_n (used by {_users("uncertainty")}; 0.3 for '
        '+-30 %): the band omega_n (1 - u) to omega_n (1 + u) on which V <= vtol.',
        minimum=UNCERTAINTY_MIN, maximum=UNCERTAINTY_MAX),
    ParameterSpec(
        'design', 'exact',
        f'Design method (used by {_users("method")}): exact (hump peaks solved to equal vtol) '
        "or fit (the published formulas: the paper's for pei, only on their region; "
        "Singhose's EI fits, 5 % only for ei2 and ei3).",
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
_SHAPER_SPECS = {spec.name: spec for spec in SHAPER_PARAMETERS}


def channel_parameters(channel: str, max_axes: int,
                       types: Tuple[str, ...] = ()) -> Tuple[ParameterSpec, ...]:
    """Return the read-only per-channel parameters ``<channel>.type`` etc.; ``types``: choices."""
    return (
        ParameterSpec(
            f'{channel}.type', 'float64_multi_array',
            'Message type of the channel: float64, float64_multi_array (ros2_control '
            'forward_command_controller), joint_state (position and velocity shaped), twist '
            'or twist_stamped.',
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
            'joint_state only: joint names in output order; inputs are mapped by name and must '
            'name exactly these joints. Declared only when given (a non-empty list); without '
            'it the names of the first message are the joints.',
            read_only=True, type_='string_array'),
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


def known_parameter_names(channels: Iterable[str], max_axes: int = 256) -> List[str]:
    """Return the names of every parameter the node declares with ``channels``."""
    names = [spec.name for spec in NODE_PARAMETERS]
    for channel in channels:
        names += [spec.name for spec in channel_parameters(channel, max_axes)]
        names.append(f'{channel}.interface')
    return names


def unknown_parameters_error(given: Iterable[str], known: Iterable[str]) -> Optional[str]:
    """
    Return the refusal of the ``given`` parameter names that are not ``known``, or None.

    rclpy's own parameters (use_sim_time, start_type_description_service, qos_overrides.*)
    are known to every node. Each unknown name comes with the closest known one, if any, so
    that a misspelling (``omegan_n``) is never silently ignored: ``unknown parameter
    'omegan_n' (did you mean 'omega_n'?)``.
    """
    known = list(known)
    allowed = set(known) | set(RCLPY_PARAMETERS)
    unknown = sorted(name for name in set(given) if name not in allowed
                     and not name.startswith(RCLPY_PARAMETER_PREFIXES))
    if not unknown:
        return None
    described = []
    for name in unknown:
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        described.append(f"'{name}'" + (f" (did you mean '{close[0]}'?)" if close else ''))
    plural = 's' if len(unknown) > 1 else ''
    return f'unknown parameter{plural} {", ".join(described)}'


def defaults(specs=NODE_PARAMETERS) -> Dict[str, Any]:
    """Return the default value of each parameter of ``specs`` by name."""
    return {spec.name: spec.default for spec in specs}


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
    uncertainty: float = DEFAULT_UNCERTAINTY

    @classmethod
    def from_mapping(cls, values: Dict[str, Any]) -> 'ShaperConfig':
        """Build from a name -> value mapping holding at least the shaper parameters."""
        return cls(**{name: values[name] for name in cls._fields})

    @classmethod
    def defaults(cls, **values) -> 'ShaperConfig':
        """Return the node's default shaper configuration with ``values`` replaced."""
        return cls.from_mapping({**defaults(SHAPER_PARAMETERS), **values})

    def check(self) -> 'ShaperConfig':
        """Return self if every string choice is one the node knows; else raise ConfigError."""
        for name in self._fields:
            check_value(_SHAPER_SPECS[name], getattr(self, name))
        return self

    def summary(self) -> str:
        """Return the values that define the shaper, e.g. for error messages."""
        return (f'shaper={self.shaper}, humps={self.humps}, zeta={self.zeta:g}, '
                f'omega_n={self.omega_n:g} rad/s, vtol={self.vtol:g}, design={self.design}, '
                f'discretization={self.discretization}'
                + (f', uncertainty={self.uncertainty:g}'
                   if self.shaper in _users('uncertainty').split(', ') else ''))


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
        For an unknown choice, or with the core's reason when the design is impossible.

    """
    config.check()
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
        With the core's reason when the discretization is impossible (rate too low), or
        when the shaper spans more than MAX_SPAN_SAMPLES.

    """
    try:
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
        For an unknown choice, or with the core's reason when the design or its
        discretization is impossible.

    """
    return realize(config, design_train(config), sample_period)
