"""
The shaping plan: what the shaper parameters make, from one ShaperConfig to every axis's taps.

Pure Python on the core, no ROS import: the design worker process imports only this layer
(and the core). The parameters are the rows of :mod:`peis_ros.config.schema`; here they become
a :class:`ShaperConfig` (one mode's shaper), designed (:func:`design_train`) and discretized
(:func:`realize`), and a :class:`ShapingPlan` (the primary mode, per-axis values and extra
modes), designed for every axis of every channel (:func:`design_plan`).

The value of a shaper parameter for an axis is resolved in one place,
:meth:`ShapingPlan.value`: the node-wide value, overridden by ``<channel>.<name>``, one per
axis when it lists one per axis; an extra mode's own ``<mode>.<name>``.
"""

from typing import Any, Callable, Dict, Iterable, List, Mapping, NamedTuple, Optional, Tuple

from peis_ros.config.schema import AXIS_FIELDS, axis_parameters, check_value, ConfigError
from peis_ros.config.schema import defaults, MODE_DEFAULTS, MODE_FIELDS, mode_parameters
from peis_ros.config.schema import range_error, SHAPER_PARAMETERS, SHAPER_SPECS, users_of
from peis_ros.core.discrete import combine, DiscreteShaper, discretize
from peis_ros.core.impulse_train import ImpulseTrain
from peis_ros.core.negative import DEFAULT_NEGATIVE_AMPLITUDE
from peis_ros.core.rated import design_for_rate, rate_checked
from peis_ros.core.shapers import DEFAULT_UNCERTAINTY, make_shaper, retimed, scales_with_omega_n

__all__ = [
    'MAX_SPAN_SAMPLES', 'ShaperConfig', 'ShaperDesign', 'build_shaper', 'design_train',
    'realize', 'rescaled_design', 'ModeConfig', 'ShapingPlan', 'AxisDesign', 'PlanDesign',
    'combine_designs', 'design_plan',
]

# Longest shaper (samples) the node accepts: 200 s at 1 kHz, a PEI-IS3 of a 0.01 Hz mode. The
# streaming buffer is 2 (span + 1) x axes floats, 3.2 MB per axis at this bound.
MAX_SPAN_SAMPLES = 200_000


# ShaperConfig fields with a default (a mapping may lack them: older callers, YAML files).
_OPTIONAL_FIELDS = ('allow_negative', 'negative_amplitude', 'custom_amplitudes', 'custom_times',
                    'custom_time_unit')


def _shaper_value(name: str, value):
    """Return a shaper parameter's value as ShaperConfig holds it (lists as tuples)."""
    spec = SHAPER_SPECS.get(name)
    if spec is not None and spec.kind == 'double_array':
        return _float_tuple(name, value)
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
    uncertainty: float = DEFAULT_UNCERTAINTY
    allow_negative: bool = False
    negative_amplitude: float = DEFAULT_NEGATIVE_AMPLITUDE
    custom_amplitudes: Tuple[float, ...] = ()
    custom_times: Tuple[float, ...] = ()
    custom_time_unit: str = 's'

    @classmethod
    def from_mapping(cls, values: Dict[str, Any]) -> 'ShaperConfig':
        """Build from a name -> value mapping holding at least the shaper parameters."""
        return cls(**{name: _shaper_value(name, values[name]) for name in cls._fields
                      if name in values or name not in _OPTIONAL_FIELDS})

    @classmethod
    def defaults(cls, **values) -> 'ShaperConfig':
        """Return the node's default shaper configuration with ``values`` replaced."""
        return cls.from_mapping({**defaults(SHAPER_PARAMETERS), **values})

    def check(self) -> 'ShaperConfig':
        """Return self if every string choice is one the node knows; else raise ConfigError."""
        for name in self._fields:
            check_value(SHAPER_SPECS[name], getattr(self, name))
        return self

    def summary(self) -> str:
        """Return the values that define the shaper, e.g. for error messages."""
        def used(argument):
            return self.shaper in users_of(argument).split(', ')
        return (f'shaper={self.shaper}, humps={self.humps}, zeta={self.zeta:g}, '
                f'omega_n={self.omega_n:g} rad/s, vtol={self.vtol:g}, design={self.design}, '
                f'discretization={self.discretization}'
                + (f', uncertainty={self.uncertainty:g}' if used('uncertainty') else '')
                + (f', negative_amplitude={self.negative_amplitude:g}'
                   if used('negative_amplitude') else '')
                + (f', custom_amplitudes={list(self.custom_amplitudes)}, custom_times='
                   f'{list(self.custom_times)} {self.custom_time_unit}'
                   if used('custom_amplitudes') else '')
                + (', allow_negative=true' if self.allow_negative else ''))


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


def design_train(config: ShaperConfig, sample_period: Optional[float] = None) -> ImpulseTrain:
    """
    Design the continuous shaper ``config`` describes (the costly part of build_shaper).

    With ``sample_period`` (s), SI, auto and the exact EI family are designed to hold their
    band for the discrete train run at it (:func:`peis_ros.core.rated.design_for_rate`).

    Raises
    ------
    ConfigError
        For an unknown choice, or with the core's reason when the design is impossible.

    """
    config.check()
    values = {'zeta': config.zeta, 'omega_n': config.omega_n, 'vtol': config.vtol,
              'humps': config.humps, 'method': config.design,
              'uncertainty': config.uncertainty, 'allow_negative': config.allow_negative,
              'negative_amplitude': config.negative_amplitude,
              'custom_amplitudes': config.custom_amplitudes,
              'custom_times': config.custom_times, 'custom_time_unit': config.custom_time_unit}
    try:
        if sample_period is not None:
            return design_for_rate(config.shaper, sample_period, config.discretization,
                                   **values).train
        return make_shaper(config.shaper, **values)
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
    return realize(config, design_train(config, sample_period), sample_period)


def rescaled_design(source: ShaperDesign, config: ShaperConfig,
                    sample_period: float) -> Optional[ShaperDesign]:
    """
    Return the design of ``config`` from ``source``, its design at another omega_n; or None.

    None unless ``config`` differs from ``source.config`` by omega_n alone (and ``enabled``)
    and the shaper's train only scales with omega_n (:func:`scales_with_omega_n`) and is not
    designed to the rate (:func:`peis_ros.core.rated.rate_checked`: SI, auto and the exact EI
    family must be designed and checked again). Then the train is ``source``'s retimed (no
    design: the cost of an omega_n schedule's update) and discretized at ``sample_period``
    (s), equal to :func:`build_shaper`'s to rounding.

    Raises
    ------
    ConfigError
        As :func:`realize` (the rate is too low for the new omega_n, the span too long).

    """
    old = source.config
    if old._replace(omega_n=config.omega_n, enabled=config.enabled) != config:
        return None
    if not scales_with_omega_n(config.shaper, config.custom_time_unit) or \
            rate_checked(config.shaper, config.design):
        return None
    try:
        train = retimed(source.train, old.omega_n, config.omega_n)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    return realize(config, train, sample_period)


# --------------------------------------------------------------------------------------------
# Per-axis and extra modes: the shaper of every axis of every channel.

def _float_tuple(name: str, value) -> Tuple[float, ...]:
    """Return a double array parameter as a tuple of floats (None and [] are ())."""
    if value is None:
        return ()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    try:
        return tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f'{name}={value!r} must be a list of numbers') from None


class ModeConfig(NamedTuple):
    """An extra mode: its shaper's values and the channels it applies to (() = every one)."""

    name: str
    shaper: str
    humps: int
    zeta: float
    omega_n: Optional[float]
    vtol: float
    channels: Tuple[str, ...] = ()

    def applies_to(self, channel: str) -> bool:
        """Return whether the mode shapes ``channel``."""
        return not self.channels or channel in self.channels

    def summary(self) -> str:
        """Return the mode's values, for messages."""
        where = f', channels {", ".join(self.channels)}' if self.channels else ''
        return (f'mode {self.name}: shaper={self.shaper}, humps={self.humps}, '
                f'zeta={self.zeta:g}, omega_n={self.omega_n:g} rad/s, vtol={self.vtol:g}'
                + where)


def _parameter_value(spec, value):
    """Return ``value`` of the plan parameter ``spec`` as the plan holds it (of its type)."""
    if spec.kind == 'double_array':
        return _float_tuple(spec.name, value)
    if spec.kind == 'string_array':
        return tuple(value or ())
    if spec.kind == 'integer':
        return int(value)
    if spec.kind == 'double':
        return None if value is None else float(value)
    return value


class ShapingPlan(NamedTuple):
    """
    What shapes every axis: the primary mode, its per-channel overrides and the extra modes.

    ``axis_values`` maps each per-axis parameter ``<channel>.omega_n`` / ``<channel>.zeta``
    of ``channels`` to its values (a tuple: empty for the node-wide value, one value for
    every axis, or one per axis). The shaper of axis ``i`` of channel ``c`` is the primary
    shaper with that axis's values (:meth:`value`), convolved with each extra mode's that
    applies to ``c``. This one description is read by the node (from its parameters), the
    design CLI (``--mode``) and :meth:`axis_shapers` (for
    :func:`peis_ros.core.streaming.shape_signal`).
    """

    primary: ShaperConfig
    channels: Tuple[str, ...] = ()
    axis_values: Tuple[Tuple[str, Tuple[float, ...]], ...] = ()
    modes: Tuple[ModeConfig, ...] = ()

    @classmethod
    def from_values(cls, values: Mapping[str, Any], channels: Iterable[str] = (),
                    modes: Iterable[str] = ()) -> 'ShapingPlan':
        """
        Build from parameter values by name (the node's, or a YAML's ros__parameters).

        Missing values are their defaults (per-channel values []); a mode without omega_n is
        refused (ConfigError).
        """
        channels = tuple(channels)
        plan = cls(ShaperConfig.defaults(), channels,
                   tuple((f'{c}.{field}', ()) for field in AXIS_FIELDS for c in channels),
                   tuple(ModeConfig(mode, **{field: MODE_DEFAULTS.get(field)
                                             for field in MODE_FIELDS}) for mode in modes))
        return plan._set(values).check(channels)

    def replace(self, changes: Mapping[str, Any]) -> 'ShapingPlan':
        """Return the plan with parameter ``changes`` (name -> value) applied, checked."""
        return self._set(changes).check(self.channels)

    def _set(self, values: Mapping[str, Any]) -> 'ShapingPlan':
        """Return the plan with those of ``values`` (name -> value) that are its parameters."""
        primary = self.primary._replace(**{name: _shaper_value(name, values[name])
                                           for name in ShaperConfig._fields if name in values})
        specs = {spec.name: spec for c in self.channels for spec in axis_parameters(c)}
        axis_values = tuple(
            (name, _parameter_value(specs[name], values[name]) if name in values else old)
            for name, old in self.axis_values)
        modes = tuple(mode._replace(**{
            spec.name.split('.', 1)[1]: _parameter_value(spec, values[spec.name])
            for spec in mode_parameters(mode.name) if spec.name in values})
            for mode in self.modes)
        return self._replace(primary=primary, axis_values=axis_values, modes=modes)

    def axis_list(self, channel: str, name: str) -> Tuple[float, ...]:
        """Return the values of ``<channel>.<name>`` (() for the node-wide value)."""
        return dict(self.axis_values).get(f'{channel}.{name}', ())

    def value(self, name: str, channel: Optional[str] = None, axis: int = 0,
              mode: Optional[ModeConfig] = None) -> Any:
        """
        Return shaper parameter ``name`` for ``axis`` of ``channel``, of extra ``mode`` if given.

        The one resolution order: the node-wide value, overridden by ``<channel>.<name>`` (its
        value for every axis, or its value for ``axis`` when it lists one per axis). An extra
        mode has its own ``<mode>.<name>`` for the values it sets (MODE_FIELDS), the
        node-wide ones for the others (design, discretization, enabled, uncertainty).
        """
        if mode is not None:
            return getattr(mode if name in MODE_FIELDS else self.primary, name)
        listed = self.axis_list(channel, name) if channel is not None else ()
        if listed:
            return listed[axis if len(listed) > 1 else 0]
        return getattr(self.primary, name)

    def config(self, channel: str, axis: int = 0,
               mode: Optional[ModeConfig] = None) -> ShaperConfig:
        """Return the ShaperConfig of ``axis`` of ``channel`` (of extra ``mode``, if given)."""
        return ShaperConfig(**{name: self.value(name, channel, axis, mode)
                               for name in ShaperConfig._fields})

    def check(self, channels: Iterable[str] = ()) -> 'ShapingPlan':
        """Return self if every value is one the node can use; else raise ConfigError why."""
        self.primary.check()
        known = set(channels) | set(self.channels)
        for name, values in self.axis_values:
            spec = SHAPER_SPECS[name.rsplit('.', 1)[1]]
            for value in values:
                error = range_error(spec, value)
                if error is not None:
                    raise ConfigError(f'{name}={list(values)}: {error} ({spec.description})')
        for mode in self.modes:
            if mode.omega_n is None:
                raise ConfigError(f'{mode.name}.omega_n is not set: extra mode {mode.name} '
                                  'needs the natural frequency of its mode, rad/s')
            for field, spec in zip(MODE_FIELDS, mode_parameters(mode.name)):
                value = getattr(mode, field)
                check_value(spec, value)
                error = range_error(spec, value)
                if error is not None:
                    raise ConfigError(f'{spec.name}={error}')
            unknown = [c for c in mode.channels if c not in known]
            if unknown and known:
                raise ConfigError(f'{mode.name}.channels={list(mode.channels)}: '
                                  f'{", ".join(map(repr, unknown))} is not a channel (channels: '
                                  f'{", ".join(sorted(known))})')
        return self

    def lengths(self, channel: str) -> Tuple[int, ...]:
        """Return the lengths of ``<channel>.omega_n`` and ``<channel>.zeta`` (AXIS_FIELDS)."""
        return tuple(len(self.axis_list(channel, name)) for name in AXIS_FIELDS)

    def per_axis(self, channel: str) -> Optional[int]:
        """Return the axes ``channel``'s per-axis values need (None: one for every axis)."""
        count = max(self.lengths(channel))
        return count if count > 1 else None

    def check_axes(self, channel: str, axes: Optional[int], what: str = '') -> None:
        """Raise ConfigError if ``channel``'s per-axis values do not fit ``axes`` axes."""
        listed = [(name, length) for name, length in zip(AXIS_FIELDS, self.lengths(channel))
                  if length > 1]
        for name, length in listed:
            if axes is not None and length != axes:
                raise ConfigError(
                    f'{channel}.{name} has {length} values but channel {channel} has {axes} '
                    f'axes{what}: give [] (the node-wide {name}), one value, or {axes}')
        for (name, length), (other, count) in zip(listed, listed[1:]):
            if length != count:
                raise ConfigError(f'{channel}.{name} has {length} values but {channel}.{other} '
                                  f'has {count}: per-axis lists must have one value per axis')

    def axis_configs(self, channel: str, axes: Optional[int] = None
                     ) -> Tuple[Tuple[ShaperConfig, ...], ...]:
        """
        Return the modes' ShaperConfigs of each axis of ``channel``, the primary first.

        One entry (every axis) unless the channel has per-axis values; then one per axis
        (``axes``, if given, must match them).
        """
        self.check_axes(channel, axes)
        modes = (None,) + tuple(mode for mode in self.modes if mode.applies_to(channel))
        return tuple(tuple(self.config(channel, axis, mode) for mode in modes)
                     for axis in range(self.per_axis(channel) or 1))

    def axis_shapers(self, channel: str, axes: int, sample_period: float) -> list:
        """Return the combined DiscreteShaper of each of ``axes`` axes (offline use)."""
        configs = self.axis_configs(channel, axes)
        designs = [combine_designs([build_shaper(c, sample_period) for c in axis],
                                   sample_period) for axis in configs]
        return [designs[axis if len(designs) > 1 else 0].active_discrete
                for axis in range(axes)]

    def summary(self) -> str:
        """Return the extra modes and per-axis values (for messages; '' if none)."""
        parts = [f'{name}={list(values)}' for name, values in self.axis_values if values]
        parts += [mode.summary() for mode in self.modes]
        return '; '.join(parts)


class AxisDesign(NamedTuple):
    """The shaper of one axis (or all axes of a channel): its modes' designs, combined."""

    designs: Tuple[ShaperDesign, ...]
    train: ImpulseTrain
    discrete: DiscreteShaper

    @property
    def enabled(self) -> bool:
        """Return whether shaping is on (the primary's ``enabled``)."""
        return self.designs[0].config.enabled

    @property
    def active_train(self) -> ImpulseTrain:
        """Return the train applied: the identity when shaping is disabled."""
        return self.train if self.enabled else ImpulseTrain.identity()

    @property
    def active_discrete(self) -> DiscreteShaper:
        """Return the discrete shaper applied: the identity when shaping is disabled."""
        if self.enabled:
            return self.discrete
        return DiscreteShaper.identity(self.discrete.sample_period)

    def describe(self) -> str:
        """Return e.g. 'pei2*zvd (24 impulses over 0.6 s; 60 taps)'."""
        if not self.enabled:
            return f'none (bypass; configured {self.train.name})'
        return (f'{self.train.name} ({len(self.train)} impulses over '
                f'{self.train.duration:.6g} s; {len(self.discrete)} taps)')


def combine_designs(designs: Iterable[ShaperDesign], sample_period: float) -> AxisDesign:
    """
    Return the axis shaper of the modes' ``designs`` (primary first): convolved, checked.

    Each mode was discretized on its own (every notch exact at any rate); the taps are
    convolved (:func:`peis_ros.core.discrete.combine`). Raises ConfigError when the combined
    shaper spans more than MAX_SPAN_SAMPLES.
    """
    designs = tuple(designs)
    if len(designs) == 1:
        return AxisDesign(designs, designs[0].train, designs[0].discrete)
    train = designs[0].train
    for design in designs[1:]:
        train = train.convolve(design.train)
    discrete = combine([design.discrete for design in designs], sample_period)
    if discrete.span > MAX_SPAN_SAMPLES:
        raise ConfigError(
            f'the combined shaper {train.name} spans {discrete.span} samples '
            f'({discrete.duration:g} s at {1.0 / sample_period:g} Hz), more than the '
            f'{MAX_SPAN_SAMPLES} the node buffers')
    return AxisDesign(designs, train, discrete)


class PlanDesign(NamedTuple):
    """
    The designed plan: the primary design and each channel's axis designs.

    ``channels`` maps a channel to its AxisDesigns: one (every axis) or one per axis.
    """

    plan: ShapingPlan
    primary: ShaperDesign
    channels: Tuple[Tuple[str, Tuple[AxisDesign, ...]], ...]

    def axis_designs(self, channel: str) -> Tuple[AxisDesign, ...]:
        """Return ``channel``'s axis designs."""
        return dict(self.channels)[channel]

    def distinct(self, labels: Mapping[str, Callable[[int], str]] = None
                 ) -> List[Tuple[AxisDesign, List[str]]]:
        """
        Return every distinct shaper with what it serves, in channel order.

        Each entry is ``(design, ['arm[0]', 'setpoint (all axes)' ...])``; ``labels`` maps a
        channel to a function giving the label of its axis ``i`` (e.g. the joint name).
        """
        found: Dict[Tuple[DiscreteShaper, ImpulseTrain], Tuple[AxisDesign, List[str]]] = {}
        for channel, designs in self.channels:
            for axis, design in enumerate(designs):
                if len(designs) == 1:
                    served = f'{channel} (all axes)'
                else:
                    label = labels.get(channel) if labels else None
                    served = f'{channel}[{axis}]' + (f' ({label(axis)})' if label else '')
                key = (design.active_discrete, design.active_train)
                found.setdefault(key, (design, []))[1].append(served)
        return list(found.values())

    @property
    def max_span(self) -> int:
        """Return the longest active span of any axis (samples)."""
        return max(d.active_discrete.span for _, designs in self.channels for d in designs)


def design_plan(plan: ShapingPlan, channel_axes: Mapping[str, Optional[int]],
                design: Callable[[ShaperConfig], ShaperDesign],
                sample_period: float) -> PlanDesign:
    """
    Design every shaper ``plan`` needs for the channels of ``channel_axes`` (name -> axes).

    ``design`` designs one mode's ShaperConfig (a DesignCache's ``design``). Errors of the
    primary shaper keep the core's message; those of extra modes and per-axis values say
    which mode or axis.

    Raises
    ------
    ConfigError
        Why a shaper cannot be designed, a per-axis list does not fit a channel's axes, or
        a combined shaper is too long.

    """
    primary = design(plan.primary)
    designed: Dict[Tuple[ShaperConfig, ...], AxisDesign] = {}
    channels = []
    for channel, axes in channel_axes.items():
        plan.check_axes(channel, axes)
        per_axis = []
        for axis, configs in enumerate(plan.axis_configs(channel)):
            if configs not in designed:
                modes = []
                for index, config in enumerate(configs):
                    if index == 0 and config == plan.primary:
                        modes.append(primary)
                        continue
                    try:
                        modes.append(design(config))
                    except ConfigError as error:
                        if index == 0:
                            what = f'{channel} axis {axis} ({config.summary()})'
                        else:
                            what = [m for m in plan.modes if m.applies_to(channel)][index - 1]
                            what = what.summary()
                        raise ConfigError(f'{what}: {error}') from None
                try:
                    designed[configs] = combine_designs(modes, sample_period)
                except ConfigError as error:
                    raise ConfigError(f'channel {channel}: {error}') from None
            per_axis.append(designed[configs])
        channels.append((channel, tuple(per_axis)))
    return PlanDesign(plan, primary, tuple(channels))
