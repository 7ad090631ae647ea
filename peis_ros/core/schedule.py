"""
Scheduled modes: a mode's natural frequency (and damping) as a function of a measured variable.

Pure numpy, no ROS. A crane's pendulum mode is ``sqrt(g / (L + offset))`` of the rope length L;
an arm's first mode moves with a joint angle (a table measured over the workspace); a printer's
with the printed mass (``a + b x``). :class:`Schedule` holds one such law and evaluates it for a
value of its variable, refusing (:class:`ScheduleError`) what would give a wrong shaper: a
variable that is not finite, outside its physical range (a negative rope length), or a
frequency the shaper cannot be designed for. A table clamps outside its breakpoints and says so
(:attr:`ScheduledMode.clamped`).

Laws
----
``pendulum``
    ``omega_n = sqrt(gravity / (L + offset))`` rad/s, L (m) the variable; gravity in m/s^2,
    offset in m (hook and load below the rope's end). ``zeta`` is not scheduled.
``linear``
    ``omega_n = a + b x`` in rad/s (``a`` in rad/s, ``b`` in rad/s per unit of x; for Hz
    multiply both by 2 pi). ``zeta`` is not scheduled.
``table``
    Breakpoints over one variable (``x``) or two (``x`` and ``y``, ``omega_n`` then a grid of
    ``len(x) x len(y)`` values, row ``i`` for ``x[i]``), interpolated linearly (bilinearly);
    ``zeta`` optionally the same way. Outside the breakpoints the variable is clamped to the
    table (the end values hold) and the result says so.

:func:`shape_scheduled` is the time-varying shaping the node applies: the streaming core's,
each increment of the input shaped by the shaper in force when it arrived.

A frequency that changes within one shaper's span
-----------------------------------------------
A shaper designed for the frequency at an increment's arrival does not cancel when the
frequency moves during its span (a crane hoisting while it travels: the span of PEI-IS2 is
longer than the hoist). What cancels is the spacing of the impulses in accumulated phase:
:func:`phase_spaced` places impulse ``i`` (at ``t_i`` in the design for ``omega_design``) at
the time ``tau_i`` where ``integral_0^tau_i omega(t) dt = omega_design t_i``, for the
frequency ``omega(t)`` the mode will have over the coming span (the planned motion of the
scheduling variable, e.g. the hoist's command). For a pendulum whose length L(t) changes, the
load's offset from the trolley ``y = L sin(theta)`` obeys, for small angles,
``y'' + Omega(t)^2 y = -a(t)`` with ``Omega^2 = (g - L'') / L`` (:func:`pendulum_frequency`;
the ``2 L' theta'`` term of the angle's equation is absorbed by ``y = L theta``), a the
trolley's acceleration. Its free motion is, to first order in the rate of change (WKB),
``Omega^(-1/2) cos(phase)``, so the impulses' amplitudes are weighted too: by
``(Omega(tau_i) / Omega(0))^(+1/2)`` when the shaper shapes a velocity command (its
impulses are impulses of acceleration), ``^(-1/2)`` for a position command
(:data:`PENDULUM_AMPLITUDE_POWER`); then renormalized to unit sum.

:func:`planned_shaper` is what the node's schedule does with a plan of its variable (a
``trajectory_msgs/JointTrajectory`` of the hoist, run as the joint_trajectory_controller
interpolates it: :class:`peis_ros.core.trajectory.HermiteTrajectory`): the frequency over the
span from the planned variable and its second derivative (:func:`planned_frequency`), past the
plan's end its last point held, and the train phase-spaced on it.
"""

import bisect
import math
from typing import Iterable, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from peis_ros.core.impulse_train import ImpulseTrain
from peis_ros.core.streaming import StreamingShaper
from peis_ros.core.trajectory import HermiteTrajectory

__all__ = ['LAWS', 'ScheduleError', 'ScheduledMode', 'Schedule', 'shape_scheduled',
           'phase_spaced', 'pendulum_frequency', 'planned_frequency', 'planned_shaper',
           'PENDULUM_AMPLITUDE_POWER',
           'OMEGA_N_MIN', 'OMEGA_N_MAX', 'VARIABLE_LIMIT']

LAWS = ('pendulum', 'linear', 'table')
# The natural frequencies (rad/s) a scheduled mode may take: the node's omega_n range.
OMEGA_N_MIN = 1e-3
OMEGA_N_MAX = 1e5
# phase_spaced's amplitude weights (Omega(tau_i) / Omega(0))^power for the variable-length
# pendulum, by what the shaper shapes: a velocity command (impulses of the trolley's
# acceleration meet the free motion Omega^-1/2 cos(phase)) or a position command (steps of
# position: impulse derivatives, meeting its derivative Omega^+1/2 sin(phase)).
PENDULUM_AMPLITUDE_POWER = {'velocity': 0.5, 'position': -0.5}
# |variable| beyond this is absurd for any law (a sensor's garbage, not a machine's state).
VARIABLE_LIMIT = 1e6


class ScheduleError(ValueError):
    """A schedule that cannot be built, or a variable it refuses; the message says why."""


class ScheduledMode(NamedTuple):
    """The mode a schedule gives for one value of its variable."""

    omega_n: float
    zeta: Optional[float]
    clamped: bool = False
    note: str = ''


def _finite_tuple(name: str, values) -> Tuple[float, ...]:
    try:
        result = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ScheduleError(f'{name}={values!r} must be a list of numbers') from None
    if not all(math.isfinite(v) for v in result):
        raise ScheduleError(f'{name}={list(result)} must be finite numbers')
    return result


def _check_breakpoints(name: str, values: Tuple[float, ...]) -> None:
    if len(values) < 2:
        raise ScheduleError(f'{name}={list(values)}: a table needs at least 2 breakpoints')
    for left, right in zip(values, values[1:]):
        if not right > left:
            raise ScheduleError(f'{name}={list(values)} must be strictly increasing '
                                f'({right:g} follows {left:g})')


def _check_frequency(what: str, omega_n: float) -> None:
    if not (math.isfinite(omega_n) and OMEGA_N_MIN <= omega_n <= OMEGA_N_MAX):
        raise ScheduleError(f'{what} gives omega_n={omega_n:g} rad/s, outside '
                            f'[{OMEGA_N_MIN:g}, {OMEGA_N_MAX:g}]')


def _interval(breakpoints: Tuple[float, ...], value: float) -> Tuple[int, float, bool]:
    """Return (i, t, clamped): value at breakpoints[i] + t (breakpoints[i + 1] - ...)."""
    if value <= breakpoints[0]:
        return 0, 0.0, value < breakpoints[0]
    if value >= breakpoints[-1]:
        return len(breakpoints) - 2, 1.0, value > breakpoints[-1]
    i = bisect.bisect_right(breakpoints, value) - 1
    return i, (value - breakpoints[i]) / (breakpoints[i + 1] - breakpoints[i]), False


class Schedule:
    """
    One scheduling law: :meth:`evaluate` gives the mode at a value of the variable.

    Parameters
    ----------
    law : {'pendulum', 'linear', 'table'}
        See the module docstring.
    offset, gravity : float
        pendulum: m added to the variable, and m/s^2 (> 0).
    a, b : float
        linear: ``omega_n = a + b x`` (rad/s, rad/s per unit).
    x, y : sequence of float
        table: strictly increasing breakpoints (``y`` empty for a table over one variable).
    omega_n, zeta : sequence of float
        table: the mode at the breakpoints (``len(x)``, or ``len(x) * len(y)`` row-major);
        ``zeta`` empty: not scheduled.
    minimum, maximum : float, optional
        The variable's valid range; a value outside it is refused. Default: pendulum from
        0 (a length) up, the other laws from -VARIABLE_LIMIT; never beyond +-VARIABLE_LIMIT.

    Raises
    ------
    ScheduleError
        For an unknown law, a table whose breakpoints are not strictly increasing or whose
        values do not match them, or a frequency out of range at a breakpoint.

    """

    def __init__(self, law: str, *, offset: float = 0.0, gravity: float = 9.80665,
                 a: float = 0.0, b: float = 0.0, x: Sequence[float] = (),
                 y: Sequence[float] = (), omega_n: Sequence[float] = (),
                 zeta: Sequence[float] = (), minimum: Optional[float] = None,
                 maximum: Optional[float] = None):
        if law not in LAWS:
            raise ScheduleError(f'law={law!r} is not one of: {", ".join(LAWS)}')
        self.law = law
        self.offset, self.gravity, self.a, self.b = (
            float(v) for v in (offset, gravity, a, b))
        for name in ('offset', 'gravity', 'a', 'b'):
            if not math.isfinite(getattr(self, name)):
                raise ScheduleError(f'{name}={getattr(self, name)!r} must be finite')
        if law == 'pendulum' and not self.gravity > 0.0:
            raise ScheduleError(f'gravity={self.gravity:g} m/s^2 must be > 0')
        self.x, self.y = _finite_tuple('x', x), _finite_tuple('y', y)
        self.omega_n, self.zeta = _finite_tuple('omega_n', omega_n), _finite_tuple('zeta', zeta)
        if minimum is None:
            minimum = 0.0 if law == 'pendulum' else -VARIABLE_LIMIT  # a length is >= 0
        self.minimum = float(minimum)
        self.maximum = VARIABLE_LIMIT if maximum is None else float(maximum)
        if not self.minimum < self.maximum:
            raise ScheduleError(f'minimum={self.minimum:g} must be below '
                                f'maximum={self.maximum:g}')
        if law == 'table':
            self._check_table()

    @property
    def variables(self) -> int:
        """Return how many variables the law reads (2 for a table over x and y)."""
        return 2 if self.law == 'table' and self.y else 1

    @property
    def schedules_zeta(self) -> bool:
        """Return whether the law gives zeta too (a table with zeta values)."""
        return bool(self.zeta)

    def _check_table(self) -> None:
        _check_breakpoints('x', self.x)
        size = len(self.x)
        if self.y:
            _check_breakpoints('y', self.y)
            size *= len(self.y)
        shape = f'{len(self.x)} x {len(self.y)}' if self.y else f'{len(self.x)}'
        if len(self.omega_n) != size:
            raise ScheduleError(f'table.omega_n has {len(self.omega_n)} values; the '
                                f'breakpoints need {shape}')
        if self.zeta and len(self.zeta) != size:
            raise ScheduleError(f'table.zeta has {len(self.zeta)} values; the breakpoints '
                                f'need {shape} (or none: zeta not scheduled)')
        for index, value in enumerate(self.omega_n):
            _check_frequency(f'table.omega_n[{index}]', value)
        for index, value in enumerate(self.zeta):
            if not 0.0 <= value < 1.0:
                raise ScheduleError(f'table.zeta[{index}]={value:g} must be in [0, 1)')

    def _check_variable(self, name: str, value) -> float:
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ScheduleError(f'{name}={value!r} is not a number') from None
        if not math.isfinite(value):
            raise ScheduleError(f'{name}={value!r} is not finite')
        low, high = max(self.minimum, -VARIABLE_LIMIT), min(self.maximum, VARIABLE_LIMIT)
        if not low <= value <= high:
            raise ScheduleError(f'{name}={value:g} is outside its valid range '
                                f'[{low:g}, {high:g}]')
        if self.law == 'pendulum' and value + self.offset <= 0.0:
            raise ScheduleError(f'{name}={value:g} m with offset {self.offset:g} m: the '
                                'pendulum length L + offset must be > 0')
        return value

    def evaluate(self, value, second: Optional[float] = None) -> ScheduledMode:
        """
        Return the mode at ``value`` of the variable (and ``second``, for a table over two).

        Raises
        ------
        ScheduleError
            For a variable that is not a finite number within its range, or a law that
            gives a frequency out of [OMEGA_N_MIN, OMEGA_N_MAX] there.

        """
        value = self._check_variable('variable', value)
        if self.law == 'pendulum':
            omega_n = math.sqrt(self.gravity / (value + self.offset))
            _check_frequency(f'L={value:g} m (pendulum, offset {self.offset:g} m)', omega_n)
            return ScheduledMode(omega_n, None)
        if self.law == 'linear':
            omega_n = self.a + self.b * value
            _check_frequency(f'x={value:g} (linear {self.a:g} + {self.b:g} x)', omega_n)
            return ScheduledMode(omega_n, None)
        if self.y:
            if second is None:
                raise ScheduleError('this table is over two variables: give both')
            return self._bilinear(value, self._check_variable('second variable', second))
        i, t, clamped = _interval(self.x, value)
        omega_n = self.omega_n[i] + t * (self.omega_n[i + 1] - self.omega_n[i])
        zeta = (self.zeta[i] + t * (self.zeta[i + 1] - self.zeta[i])) if self.zeta else None
        note = (f'{value:g} is outside the table [{self.x[0]:g}, {self.x[-1]:g}]: clamped'
                if clamped else '')
        return ScheduledMode(omega_n, zeta, clamped, note)

    def _bilinear(self, x: float, y: float) -> ScheduledMode:
        i, s, clamped_x = _interval(self.x, x)
        j, t, clamped_y = _interval(self.y, y)
        columns = len(self.y)

        def grid(values):
            v00, v01 = values[i * columns + j], values[i * columns + j + 1]
            v10, v11 = values[(i + 1) * columns + j], values[(i + 1) * columns + j + 1]
            return ((1 - s) * ((1 - t) * v00 + t * v01) + s * ((1 - t) * v10 + t * v11))

        notes = []
        if clamped_x:
            notes.append(f'x={x:g} is outside the table [{self.x[0]:g}, {self.x[-1]:g}]')
        if clamped_y:
            notes.append(f'y={y:g} is outside the table [{self.y[0]:g}, {self.y[-1]:g}]')
        note = '; '.join(notes) + (': clamped' if notes else '')
        return ScheduledMode(grid(self.omega_n), grid(self.zeta) if self.zeta else None,
                             bool(notes), note)

    def describe(self) -> str:
        """Return the law in words, e.g. 'pendulum sqrt(9.80665 / (L + 0))'."""
        if self.law == 'pendulum':
            return f'pendulum sqrt({self.gravity:g} / (L + {self.offset:g}))'
        if self.law == 'linear':
            return f'linear {self.a:g} + {self.b:g} x rad/s'
        over = f'{len(self.x)} x {len(self.y)}' if self.y else f'{len(self.x)}'
        return f'table of {over} breakpoints'


def shape_scheduled(changes: Iterable[Tuple[int, object]], signal, sample_period: float,
                    initial=None, discretization: str = 'exact') -> np.ndarray:
    """
    Shape ``signal`` with a shaper that changes: the streaming core's time-varying shaping.

    Parameters
    ----------
    changes : iterable of (int, shaper)
        ``(k, shaper)``: ``shaper`` (an ImpulseTrain or DiscreteShaper, or a list of one per
        axis) is in force from input sample ``k`` on (it shapes the increment ``u[k] -
        u[k-1]`` and every later one); the first change must be at ``k = 0``. Increasing
        ``k``.
    signal : array_like
        Samples, shape ``(N,)`` or ``(N, n_axes)``.
    sample_period : float
        Sample period Ts (s).
    initial : float or array_like, optional
        Rest value before the first sample (default: the first sample).
    discretization : str
        How ImpulseTrains are discretized (see :func:`peis_ros.core.discrete.discretize`).

    Returns
    -------
    ndarray
        The shaped signal, shape of ``signal``: ``y[k] = y[k-1] + sum_i c_i du[k - n_i]``,
        each increment with the weights of the shaper in force when it arrived.

    """
    x = np.asarray(signal, dtype=np.float64)
    flat = x.ndim == 1
    x = x.reshape(x.shape[0], -1)
    changes = sorted(changes, key=lambda change: change[0])
    if not changes or changes[0][0] != 0:
        raise ValueError('changes must start with the shaper in force at k = 0')
    streaming = StreamingShaper(changes[0][1], sample_period, n_axes=x.shape[1],
                                initial=initial, discretization=discretization)
    out = np.empty_like(x)
    pending = list(changes[1:])
    for k in range(x.shape[0]):
        while pending and pending[0][0] <= k:
            streaming.set_shaper(pending.pop(0)[1])
        out[k] = streaming.step(x[k])
    return out.reshape(-1) if flat else out


def pendulum_frequency(length_m, length_accel_m_s2=0.0, gravity: float = 9.80665,
                       offset_m: float = 0.0):
    """
    Return ``sqrt((g - L'') / (L + offset))`` (rad/s): the sway of a pendulum whose length moves.

    The load's offset ``y = L sin(theta)`` from the suspension point obeys ``y'' + Omega^2 y =
    -a`` (small angles) with this Omega: the rope's acceleration ``L''`` (m/s^2, positive
    lengthening) changes the apparent gravity. Arrays broadcast.

    Raises
    ------
    ScheduleError
        For a length L + offset that is not > 0 or an L'' that is not below g.

    """
    length = np.asarray(length_m, dtype=np.float64) + float(offset_m)
    apparent = float(gravity) - np.asarray(length_accel_m_s2, dtype=np.float64)
    if not (np.all(length > 0.0) and np.all(apparent > 0.0)):
        raise ScheduleError("a pendulum needs L + offset > 0 and L'' < g: got L + offset "
                            f"down to {np.min(length):g} m, L'' up to "
                            f'{float(gravity) - np.min(apparent):g} m/s^2')
    result = np.sqrt(apparent / length)
    return float(result) if result.ndim == 0 else result


def phase_spaced(train: ImpulseTrain, omega_design: float, omega_of_time,
                 amplitude_power: float = 0.0, step_s: Optional[float] = None) -> ImpulseTrain:
    """
    Re-space a shaper's impulses in accumulated phase, for a frequency that changes in its span.

    Parameters
    ----------
    train : ImpulseTrain
        The shaper designed for the constant frequency ``omega_design``.
    omega_design : float
        rad/s, > 0: the frequency ``train`` was designed for.
    omega_of_time : callable
        ``omega_of_time(tau)``: the mode's frequency (rad/s, > 0) at ``tau`` seconds after the
        increment the shaper will shape (an array of tau in, an array out), e.g. from the
        planned motion of the scheduling variable.
    amplitude_power : float
        Amplitude ``i`` times ``(omega(tau_i) / omega(0))^amplitude_power``, then renormalized
        to unit sum: 0 keeps the amplitudes; for the variable-length pendulum see
        :data:`PENDULUM_AMPLITUDE_POWER`.
    step_s : float, optional
        Integration step (s) of the accumulated phase (trapezoid); default a 2000th of the
        span at ``omega(0)``.

    Returns
    -------
    ImpulseTrain
        Impulse ``i`` at ``tau_i`` with ``integral_0^tau_i omega = omega_design t_i`` (for a
        constant ``omega`` equal to ``omega_design``: ``train`` itself, times unchanged). Its
        design record adds ``phase_spaced: 1``.

    Raises
    ------
    ScheduleError
        For an ``omega_design`` or a frequency that is not finite and > 0.

    """
    omega_design = float(omega_design)
    if not (math.isfinite(omega_design) and omega_design > 0.0):
        raise ScheduleError(f'omega_design={omega_design!r} must be a finite frequency > 0')
    phases = omega_design * np.asarray(train.times)
    omega_start = float(np.asarray(omega_of_time(np.zeros(1)), dtype=np.float64)[0])
    if not (math.isfinite(omega_start) and omega_start > 0.0):
        raise ScheduleError(f'omega(0)={omega_start!r} must be a finite frequency > 0')
    step = float(step_s) if step_s else max(phases[-1] / omega_start / 2000.0, 1e-9)
    grids, phase_chunks, omega_chunks = [np.zeros(1)], [np.zeros(1)], [np.array([omega_start])]
    # Integrate in chunks until the phase of the last impulse is reached: a mode that slows
    # down needs a longer span than the design's (up to 100 times it).
    while phase_chunks[-1][-1] < phases[-1]:
        if grids[-1][-1] > 1e2 * phases[-1] / omega_start:
            raise ScheduleError(f'omega(tau) reaches only {phase_chunks[-1][-1]:g} rad of the '
                                f'{phases[-1]:g} rad the shaper spans by tau = '
                                f'{grids[-1][-1]:g} s')
        chunk = grids[-1][-1] + step * np.arange(1, 1001)
        values = np.asarray(omega_of_time(chunk), dtype=np.float64)
        if not (np.all(np.isfinite(values)) and np.all(values > 0.0)):
            raise ScheduleError(f'omega(tau) must be finite and > 0; got {values.min():g} '
                                f'rad/s by tau = {chunk[-1]:g} s')
        increments = np.cumsum(0.5 * step * (np.concatenate((omega_chunks[-1][-1:],
                                                             values[:-1])) + values))
        grids.append(chunk)
        phase_chunks.append(phase_chunks[-1][-1] + increments)
        omega_chunks.append(values)
    grid, phase, omegas = (np.concatenate(c) for c in (grids, phase_chunks, omega_chunks))
    times = np.interp(phases, phase, grid)
    times[0] = 0.0
    weights = np.asarray(train.amplitudes) * (
        np.interp(times, grid, omegas) / omega_start) ** float(amplitude_power)
    design = dict(train.design)
    design['phase_spaced'] = 1.0
    return ImpulseTrain(times, weights / math.fsum(weights), name=train.name, design=design)


def planned_frequency(schedule: Schedule, values, second_derivatives) -> np.ndarray:
    """
    Return the mode's frequency (rad/s) along a planned motion of the schedule's variable.

    ``values`` and ``second_derivatives`` are the planned variable and its second time
    derivative at the same times (arrays). pendulum: :func:`pendulum_frequency` with the
    schedule's gravity and offset (the rope's acceleration changes the apparent gravity);
    linear: ``a + b x``; a table over one variable: interpolated, clamped to its ends (as
    :meth:`Schedule.evaluate`).

    Raises
    ------
    ScheduleError
        For a table over two variables (a plan carries one), a value outside the schedule's
        valid range, or a frequency out of [OMEGA_N_MIN, OMEGA_N_MAX].

    """
    values = np.asarray(values, dtype=np.float64)
    if schedule.variables != 1:
        raise ScheduleError('a table over two variables cannot follow a plan of one')
    low = max(schedule.minimum, -VARIABLE_LIMIT)
    high = min(schedule.maximum, VARIABLE_LIMIT)
    if not (np.all(np.isfinite(values)) and np.all(values >= low) and np.all(values <= high)):
        bad = values[~(np.isfinite(values) & (values >= low) & (values <= high))][0]
        raise ScheduleError(f'the planned variable reaches {bad:g}, outside its valid range '
                            f'[{low:g}, {high:g}]')
    if schedule.law == 'pendulum':
        omega = np.asarray(pendulum_frequency(values, second_derivatives, schedule.gravity,
                                              schedule.offset), dtype=np.float64)
    elif schedule.law == 'linear':
        omega = schedule.a + schedule.b * values
    else:
        omega = np.interp(values, schedule.x, schedule.omega_n)
    omega = np.atleast_1d(omega)
    outside = ~(np.isfinite(omega) & (omega >= OMEGA_N_MIN) & (omega <= OMEGA_N_MAX))
    if np.any(outside):
        _check_frequency(f'the planned variable {schedule.describe()}', float(omega[outside][0]))
    return omega


def planned_shaper(train: ImpulseTrain, omega_design: float, schedule: Schedule,
                   plan: HermiteTrajectory, joint: int, from_s: float,
                   amplitude_power: float = 0.0) -> ImpulseTrain:
    """
    Return ``train`` phase-spaced on the frequency a plan of the variable gives from ``from_s``.

    Parameters
    ----------
    train, omega_design
        The shaper designed for the constant frequency ``omega_design`` (rad/s).
    schedule : Schedule
        The law from the variable to the frequency (:func:`planned_frequency`).
    plan : HermiteTrajectory
        The variable's planned motion, interpolated as the joint_trajectory_controller does;
        before its first knot and after its last it holds (at rest).
    joint : int
        The index of the variable's joint in ``plan``.
    from_s : float
        The time (s after ``plan``'s origin) of the first increment the shaper shapes.
    amplitude_power : float
        :func:`phase_spaced`'s amplitude weights (:data:`PENDULUM_AMPLITUDE_POWER`).

    Raises
    ------
    ScheduleError
        As :func:`planned_frequency` and :func:`phase_spaced`.

    """
    def omega_of_time(tau):
        at = float(from_s) + np.asarray(tau, dtype=np.float64)
        # Linear segments (positions only) give L'' = 0 between the knots.
        values, accelerations = plan.evaluate_orders(at, (0, 2), joint)
        return planned_frequency(schedule, values, accelerations)

    return phase_spaced(train, omega_design, omega_of_time, amplitude_power)
