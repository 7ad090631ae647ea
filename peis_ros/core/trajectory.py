"""
Joint trajectories as the joint_trajectory_controller (JTC) interpolates them, and their shaping.

Pure numpy, no ROS. The JTC of ros2_controllers (Jazzy; joint_trajectory_controller/src/
trajectory.cpp, ``Trajectory::interpolate_between_points``) interpolates each segment by the
fields both of its points carry: positions only -> linear, positions and velocities -> cubic
Hermite, positions, velocities and accelerations -> quintic Hermite; after the last point it
holds (``Trajectory::sample``, "whole animation has played out"); before the first point, if that
is later than the moment it received the trajectory, it bridges from its current state
(``set_point_before_trajectory_msg``, velocities and accelerations zero-filled).

A raw command is therefore a Hermite spline of degree d in {1, 3, 5}: continuous with its first
r = (d - 1) / 2 derivatives. A sum of time-shifted copies of it, ``sum_i A_i q(t - t_i)`` (an input
shaper applied in continuous time), is again a polynomial of degree <= d between the union of
the breakpoints ``t_k + t_i`` and continuous to the same order. Its values and first r
derivatives at those union times therefore determine it, and the JTC's own Hermite interpolation
of them reproduces the convolution exactly (the Hermite interpolant of a polynomial of degree
<= d is that polynomial). :func:`shape_trajectory` builds that trajectory; nothing is resampled.

Times are integer nanoseconds (as ``builtin_interfaces/Duration`` carries them) relative to an
origin the caller chooses; impulse times are rounded to the nanosecond (a change far below any
mode's period), so every union time is an exact nanosecond count.

Rules (:class:`TrajectoryError` names the first broken one; the input is refused whole): the
JTC's ``validate_trajectory_msg`` (joint_trajectory_controller.cpp) is the floor: joint names not
empty, points not empty, times strictly increasing, per-point fields of the joints' length,
no effort, zero velocity at the last point, no trajectory ending in the past. Added here: no
duplicate joints, every value finite, every point the same fields (one interpolation degree),
accelerations only with velocities, the last point at rest (velocities and accelerations
zero: the hold after it is at rest, so anything else is a jump the JTC cannot follow either),
at most ``max_points`` points in and out (refused with the count, never truncated).
"""

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

__all__ = ['TrajectoryError', 'JointTrajectoryData', 'HermiteTrajectory', 'raw_command',
           'join', 'shape_trajectory', 'shape_terms', 'combine', 'convolve', 'quantized_train',
           'without_redundant_knots',
           'DEFAULT_MAX_POINTS', 'DEFAULT_JOIN_TOLERANCE',
           'DEFAULT_REPLAN_TOLERANCE']

# Largest trajectory taken in and sent out (points). A union of breakpoints past it is refused:
# the shaped message would be larger than a controller is built to take at once.
DEFAULT_MAX_POINTS = 20000
# A trajectory that starts at time_from_start 0 while another runs must start where the running
# raw command is (positions, velocities, accelerations); within this (units of the positions) it
# is taken to start exactly there.
DEFAULT_JOIN_TOLERANCE = 1e-4
# A replanned trajectory (time_from_start 0 while one runs) starts at the robot's state, near
# the running *shaped* command: within this of it (position units) it is joined as a replan.
# MoveIt checks its start against the robot's state to allowed_start_tolerance (0.01 rad); this
# allows for that and the robot's tracking error.
DEFAULT_REPLAN_TOLERANCE = 0.05
# The JTC's test for a zero velocity at the last point: |v| <= FLT_EPSILON
# (validate_trajectory_msg, "allow_nonzero_velocity_at_trajectory_end").
_REST_TOLERANCE = float(np.finfo(np.float32).eps)
_NS = 1_000_000_000


class TrajectoryError(ValueError):
    """A trajectory refused whole; the message says which rule it breaks."""


def _degree(velocities, accelerations):
    if velocities is None:
        return 1
    return 3 if accelerations is None else 5


class JointTrajectoryData(NamedTuple):
    """
    A validated ``trajectory_msgs/JointTrajectory``, as arrays.

    Attributes
    ----------
    joint_names : tuple of str
    times_ns : ndarray of int64, shape (N,)
        ``time_from_start`` of each point in ns, strictly increasing, >= 0.
    positions : ndarray, shape (N, J)
    velocities, accelerations : ndarray, shape (N, J), or None where the points carry none.
    stamp_ns : int
        ``header.stamp`` in ns; 0 means "when received" (the JTC's rule).

    """

    joint_names: tuple
    times_ns: np.ndarray
    positions: np.ndarray
    velocities: Optional[np.ndarray]
    accelerations: Optional[np.ndarray]
    stamp_ns: int

    @property
    def degree(self) -> int:
        """Return the JTC's interpolation degree of these points: 1, 3 or 5."""
        return _degree(self.velocities, self.accelerations)

    @classmethod
    def from_points(cls, joint_names: Sequence[str], times_ns: Sequence[int],
                    positions, velocities=None, accelerations=None, effort=None,
                    stamp_ns: int = 0, max_points: int = DEFAULT_MAX_POINTS):
        """
        Validate per-point fields (lists of per-joint lists; empty lists for absent fields).

        Raises :class:`TrajectoryError` with the reason for the first rule the input breaks.
        """
        names = tuple(str(name) for name in joint_names)
        if not names:
            raise TrajectoryError('empty joint_names')
        if len(set(names)) != len(names):
            repeated = sorted({name for name in names if names.count(name) > 1})
            raise TrajectoryError(f'duplicate joint names: {", ".join(repeated)}')
        count = len(times_ns)
        if count == 0:
            raise TrajectoryError('empty trajectory (no points)')
        if count > max_points:
            raise TrajectoryError(f'{count} points: more than max_points={max_points}')
        times = np.array([int(t) for t in times_ns], dtype=np.int64)
        if times[0] < 0:
            raise TrajectoryError(f'point 0 has a negative time_from_start ({times[0]} ns)')
        steps = np.diff(times)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0))
            raise TrajectoryError(
                f'times not strictly increasing: point {i} at {times[i] / _NS:.9f} s, '
                f'point {i + 1} at {times[i + 1] / _NS:.9f} s')
        joints = len(names)
        fields = {}
        for field, rows in (('positions', positions), ('velocities', velocities),
                            ('accelerations', accelerations), ('effort', effort)):
            rows = [[] for _ in range(count)] if rows is None else list(rows)
            if len(rows) != count:
                raise TrajectoryError(f'{field}: {len(rows)} rows for {count} points')
            lengths = {len(row) for row in rows}
            if lengths == {0}:
                fields[field] = None
                continue
            if field == 'effort':
                raise TrajectoryError('points carry effort: only positions, velocities and '
                                      'accelerations are shaped (the JTC takes effort only '
                                      'with an effort command interface)')
            for i, row in enumerate(rows):
                if len(row) != joints:
                    what = 'none' if not row else len(row)
                    raise TrajectoryError(
                        f'point {i} has {what} {field} for {joints} joints (every point must '
                        'carry the same fields: the JTC would change interpolation degree)')
            array = np.array(rows, dtype=np.float64)
            if not np.all(np.isfinite(array)):
                i, j = (int(k) for k in np.argwhere(~np.isfinite(array))[0])
                raise TrajectoryError(f'{field}[{j}] of point {i} ({names[j]}) is '
                                      f'{float(array[i, j])!r}: every value must be finite')
            fields[field] = array
        if fields['positions'] is None:
            raise TrajectoryError('no positions: trajectories of velocities or accelerations '
                                  'alone are not shaped')
        if fields['accelerations'] is not None and fields['velocities'] is None:
            raise TrajectoryError('accelerations without velocities: the JTC interpolates '
                                  'such points by neither cubic nor quintic Hermite')
        for field in ('velocities', 'accelerations'):
            last = fields[field]
            if last is not None and np.any(np.abs(last[-1]) > _REST_TOLERANCE):
                j = int(np.argmax(np.abs(last[-1]) > _REST_TOLERANCE))
                raise TrajectoryError(
                    f'the last point is not at rest: {field} of {names[j]} is '
                    f'{last[-1, j]:.9g} (the JTC holds after the last point, so the shaped '
                    'trajectory must end at rest there)')
        return cls(names, times, fields['positions'], fields['velocities'],
                   fields['accelerations'], int(stamp_ns))


# --------------------------------------------------------------------------------------------
# Hermite splines on a normalized interval: s = (t - t_a) / T in [0, 1].

def _hermite_matrix(degree):
    """Monomial coefficients in s from the end data [y0, y0' T, y0'' T^2, y1, y1' T, ...]."""
    order = (degree + 1) // 2
    rows = []
    for end in (0.0, 1.0):
        for m in range(order):
            row = []
            for k in range(degree + 1):
                if k < m:
                    row.append(0.0)
                else:
                    row.append(math.factorial(k) / math.factorial(k - m) * end ** (k - m))
            rows.append(row)
    return np.linalg.inv(np.array(rows))


_HERMITE = {degree: _hermite_matrix(degree) for degree in (1, 3, 5)}
# Values (times x joints) evaluated per vectorized step: their arrays (256 kB) stay in the cache
# and are reused, where whole-array temporaries of MBs cost more in page faults than in
# arithmetic.
_CHUNK_VALUES = 1 << 15
# _FALLING[k][m] = k! / (k - m)!: the factor of s^(k - m) in the m-th derivative of s^k.
_FALLING = [[math.factorial(k) // math.factorial(k - m) if m <= k else 0 for m in range(6)]
            for k in range(6)]


class HermiteTrajectory:
    """
    A trajectory as the JTC runs it: Hermite segments between knots, held outside them.

    ``offsets_ns`` are the knot times in ns after ``origin_ns``; ``positions`` (and
    ``velocities``, ``accelerations`` for degree 3 and 5) the values at the knots, shape (M, J).
    Before the first knot it is at rest at the first knot's positions, after the last at rest at
    the last's. Instances are treated as immutable.
    """

    def __init__(self, joint_names, origin_ns, offsets_ns, positions, velocities=None,
                 accelerations=None):
        self.joint_names = tuple(joint_names)
        self.origin_ns = int(origin_ns)
        self.offsets_ns = np.asarray(offsets_ns, dtype=np.int64)
        self.positions = np.asarray(positions, dtype=np.float64)
        self.velocities = None if velocities is None else np.asarray(velocities, np.float64)
        self.accelerations = (None if accelerations is None
                              else np.asarray(accelerations, np.float64))
        self.degree = _degree(self.velocities, self.accelerations)
        if self.offsets_ns.ndim != 1 or self.offsets_ns.size == 0 \
                or np.any(np.diff(self.offsets_ns) <= 0):
            raise ValueError('knot times must be a non-empty strictly increasing 1-D array')
        self._coefficients = None
        self._table = None

    def moved(self, origin_ns: int) -> 'HermiteTrajectory':
        """Return the same trajectory from another origin (later or earlier as a whole)."""
        moved = HermiteTrajectory.__new__(HermiteTrajectory)
        moved.__dict__.update(self.__dict__)  # the arrays and caches are origin-relative
        moved.origin_ns = int(origin_ns)
        return moved

    @property
    def times(self) -> np.ndarray:
        """Knot times in s after the origin."""
        return self.offsets_ns / _NS

    @property
    def end_ns(self) -> int:
        """Time of the last knot in ns after the origin: at rest from then on."""
        return int(self.offsets_ns[-1])

    def _fields(self):
        return [f for f in (self.positions, self.velocities, self.accelerations)
                if f is not None]

    def coefficients(self):
        """Return per-segment monomial coefficients in s, shape (M - 1, degree + 1, J)."""
        if self._coefficients is None:
            widths = np.diff(self.offsets_ns) / _NS
            data = []
            for end in (slice(None, -1), slice(1, None)):
                for m, field in enumerate(self._fields()):
                    data.append(field[end] * (widths ** m)[:, None])
            data = np.stack(data, axis=1)  # (M - 1, degree + 1, J)
            self._coefficients = np.einsum('kc,scj->skj', _HERMITE[self.degree], data)
        return self._coefficients

    def _tables(self):
        """
        Return (starts_s, inverse widths_s, coefficient table) with the holds as segments.

        Row 0 is the hold before the first knot, rows 1 .. M - 1 the segments, row M the hold
        after the last: constant polynomials, so a time anywhere is evaluated by the row
        ``searchsorted(knots, t, 'right')`` without masks. Table shape (M + 1, degree + 1, J),
        contiguous per coefficient and joint: ``table[k, j]`` is coefficient k of joint j in every
        row, shape (degree + 1, J, M + 1).
        """
        if self._table is None:
            knots = self.times
            rows = knots.size + 1
            joints = self.positions.shape[1]
            table = np.zeros((self.degree + 1, joints, rows))
            table[0, :, 0] = self.positions[0]
            table[0, :, -1] = self.positions[-1]
            if knots.size > 1:
                table[:, :, 1:-1] = self.coefficients().transpose(1, 2, 0)
            starts = np.concatenate((knots[:1], knots))
            inverse = np.ones(rows)
            if knots.size > 1:
                inverse[1:-1] = _NS / np.diff(self.offsets_ns)
            self._table = (starts, inverse, table)
        return self._table

    def evaluate(self, offsets_s, order=0, joint=None):
        """
        Return the derivative ``order`` (0, 1, 2) at times ``offsets_s`` (s after the origin).

        Shape (n, J); (n,) for one ``joint`` index; (n, G) for a list of G joint indices.
        """
        return self.evaluate_orders(offsets_s, (order,), joint)[0]

    def evaluate_orders(self, offsets_s, orders, joints=None):
        """Return :meth:`evaluate` for each of ``orders``, the segment search done once."""
        if joints is None or not np.isscalar(joints):
            return [value.T for value in self._evaluate_rows(offsets_s, orders, joints)]
        return [value[0] for value in self._evaluate_rows(offsets_s, orders, [joints])]

    def _evaluate_rows(self, offsets_s, orders, joints=None):
        """Return the derivatives ``orders`` at ``offsets_s``, each of shape (G, n)."""
        t = np.asarray(offsets_s, dtype=np.float64).ravel()
        starts, inverse, table = self._tables()
        if joints is not None:
            table = table[:, joints]
        outs = [np.empty((table.shape[1], t.size)) for _ in orders]
        step = max(1, _CHUNK_VALUES // table.shape[1])
        for first in range(0, t.size, step):
            chunk = slice(first, first + step)
            self._evaluate_chunk(t[chunk], orders, starts, inverse, table,
                                 [out[:, chunk] for out in outs])
        return outs

    def _evaluate_chunk(self, t, orders, starts, inverse, table, outs):
        row = np.searchsorted(self.times, t, side='right')
        scale = inverse[row]
        s = (t - starts[row]) * scale
        # One gather of each coefficient row, then Horner for each derivative, in place, in
        # rows of joints (s broadcast along the contiguous axis).
        gathered = [np.take(table[k], row, axis=1) for k in range(self.degree + 1)]
        for order, out in zip(orders, outs):
            if order > self.degree:
                out[:] = 0.0
                continue
            np.multiply(gathered[self.degree], _FALLING[self.degree][order], out=out)
            for k in range(self.degree - 1, order - 1, -1):
                out *= s
                if order:
                    out += gathered[k] * _FALLING[k][order]
                else:
                    out += gathered[k]
            for _ in range(order):
                out *= scale

    def state_at(self, offset_ns):
        """Return [positions, (velocities, (accelerations))] at one time: the degree's fields."""
        t = np.array([offset_ns / _NS])
        return [self.evaluate(t, order)[0] for order in range((self.degree + 1) // 2)]

    def restricted(self, before_ns, keep_from_ns=None):
        """
        Return knots ``< before_ns`` with the state at ``before_ns`` as a last knot.

        Knots before the segment holding ``keep_from_ns`` are dropped (they no longer matter).
        """
        keep = self.offsets_ns < before_ns
        if keep_from_ns is not None:
            first = max(0, int(np.searchsorted(self.offsets_ns, keep_from_ns, 'right')) - 1)
            keep[:first] = False
        state = self.state_at(before_ns)
        fields = [np.vstack((field[keep], value[None]))
                  for field, value in zip(self._fields(), state)]
        offsets = np.concatenate((self.offsets_ns[keep], [before_ns]))
        return offsets, fields


def _at_rest(values, tolerance=_REST_TOLERANCE):
    return values is None or bool(np.all(np.abs(values) <= tolerance))


def _check_joints(traj, joint_names):
    """Raise TrajectoryError if ``traj`` names a joint that is not one of ``joint_names``."""
    unknown = [name for name in traj.joint_names if name not in joint_names]
    if unknown:
        raise TrajectoryError(f'unknown joints: {", ".join(unknown)} (this channel has '
                              f'{", ".join(joint_names)})')


def _arrange(traj, joint_names, held):
    """Return traj's fields in ``joint_names`` order, joints it lacks held at ``held``."""
    index = {name: j for j, name in enumerate(traj.joint_names)}
    count = traj.times_ns.size
    fields = []
    for f, field in enumerate((traj.positions, traj.velocities, traj.accelerations)):
        if field is None:
            continue
        out = np.empty((count, len(joint_names)))
        for j, name in enumerate(joint_names):
            if name in index:
                out[:, j] = field[:, index[name]]
            else:
                out[:, j] = held[j] if f == 0 else 0.0
        fields.append(out)
    return fields


def raw_command(traj: JointTrajectoryData, joint_names: Sequence[str], receipt_ns: int,
                start_positions=None, allow_partial_joints: bool = False,
                origin_ns: Optional[int] = None) -> HermiteTrajectory:
    """
    Return the raw command a fresh trajectory is, as the JTC would run it (nothing running).

    ``receipt_ns`` is when it arrived (the clock of ``header.stamp``), ``start_positions`` the
    joints' current positions in ``joint_names`` order (at rest) or None if unknown. A first
    point later than ``receipt_ns`` gets the JTC's bridge from the start state; one at or before
    it starts the trajectory, which must then start at rest. The origin is ``receipt_ns`` unless
    given.
    """
    joint_names = tuple(joint_names)
    _check_joints(traj, joint_names)
    origin_ns = receipt_ns if origin_ns is None else int(origin_ns)
    start_ns = _start_ns(traj, receipt_ns)
    first_ns = start_ns + int(traj.times_ns[0])
    partial = set(traj.joint_names) != set(joint_names)
    if partial and not allow_partial_joints:
        raise TrajectoryError(f'names {len(traj.joint_names)} of the {len(joint_names)} '
                              'joints: partial trajectories need allow_partial_joints')
    needs_state = first_ns > receipt_ns or partial
    if needs_state and start_positions is None:
        why = (f'its first point is at time_from_start {traj.times_ns[0] / _NS:.9g} s > 0'
               if first_ns > receipt_ns else 'it names only some of the joints')
        raise TrajectoryError(f'{why}, and the current state of the joints is not known yet '
                              '(no joint state received)')
    held = None if start_positions is None else np.asarray(start_positions, dtype=np.float64)
    fields = _arrange(traj, joint_names, held)
    offsets = start_ns + traj.times_ns - origin_ns
    if first_ns > receipt_ns:
        start = [held] + [np.zeros(len(joint_names))] * (len(fields) - 1)
        fields = [np.vstack((value[None], field)) for value, field in zip(start, fields)]
        offsets = np.concatenate(([receipt_ns - origin_ns], offsets))
    elif not all(_at_rest(field[0]) for field in fields[1:]):
        raise TrajectoryError('its first point is moving (non-zero velocities or '
                              'accelerations) and no shaped trajectory runs to continue')
    return HermiteTrajectory(joint_names, origin_ns, offsets, *fields)


def _start_ns(traj, receipt_ns):
    if traj.stamp_ns == 0:
        return int(receipt_ns)
    end_ns = traj.stamp_ns + int(traj.times_ns[-1])
    if end_ns < receipt_ns:
        raise TrajectoryError(f'header.stamp {traj.stamp_ns / _NS:.9f} s: the trajectory ends '
                              f'{(receipt_ns - end_ns) / _NS:.3f} s before it was received')
    return int(traj.stamp_ns)


def join(running: HermiteTrajectory, traj: JointTrajectoryData, receipt_ns: int,
         keep_from_ns: Optional[int] = None, allow_partial_joints: bool = False,
         join_tolerance: float = DEFAULT_JOIN_TOLERANCE, shaped_positions=None,
         replan_tolerance: float = DEFAULT_REPLAN_TOLERANCE,
         fade_ns: int = 0) -> HermiteTrajectory:
    """
    Return the raw command: ``running`` until the new trajectory takes over, then ``traj``.

    It takes over at ``receipt_ns`` (absolute, the clock of ``header.stamp``). A first point later
    than that gets the JTC's bridge from the running command's state there (its positions,
    velocities, accelerations: the join is as smooth as the trajectories). A first point exactly
    then is either that state (within ``join_tolerance``; it is then taken to be exactly it) or a
    **replan** from where the robot is: within ``replan_tolerance`` of ``shaped_positions``, the
    running shaped output there (MoveIt starts a replanned trajectory at the current state, which
    under shaping lags the raw command). The raw command then goes on from the running command's
    state and follows the new trajectory offset by the difference (positions, velocities,
    accelerations), the offset fading to zero over ``fade_ns`` (the shaper's duration: the time the
    lag built up over) in one Hermite segment of the trajectories' degree: the shaped output
    continues without a jump, to that degree's order, and ends at rest exactly at the new last
    point. A first point before then is refused: the running shaped trajectory already went on.
    Joints the trajectory does not name (with ``allow_partial_joints``) hold where the running
    command is, which must be at rest there. Knots before ``keep_from_ns`` (offset from
    ``running``'s origin: the shaped output's start minus the shaper's duration) are dropped.
    """
    joint_names = running.joint_names
    _check_joints(traj, joint_names)
    if traj.degree != running.degree:
        raise TrajectoryError(
            f'its points interpolate with degree {traj.degree} and those of the running '
            f'trajectory with degree {running.degree}: the joined command could not be '
            'followed exactly (send the same fields: positions, velocities, accelerations)')
    switch = int(receipt_ns) - running.origin_ns
    start_ns = _start_ns(traj, receipt_ns)
    first = start_ns + int(traj.times_ns[0]) - running.origin_ns
    if first < switch:
        raise TrajectoryError(f'its first point is {(switch - first) / _NS:.6f} s before it '
                              'was received, while a shaped trajectory runs')
    state = running.state_at(switch)
    missing = [j for j, name in enumerate(joint_names) if name not in traj.joint_names]
    if missing:
        if not allow_partial_joints:
            raise TrajectoryError(f'names {len(traj.joint_names)} of the {len(joint_names)} '
                                  'joints: partial trajectories need allow_partial_joints')
        moving = [joint_names[j] for j in missing
                  if not all(_at_rest(value[j], join_tolerance) for value in state[1:])]
        if moving:
            raise TrajectoryError(f'it leaves out {", ".join(moving)}, which are moving')
    fields = _arrange(traj, joint_names, state[0])
    offsets = start_ns + traj.times_ns - running.origin_ns
    if first == switch:
        gaps = [value - field[0] for value, field in zip(state, fields)]
        if all(np.all(np.abs(gap) <= join_tolerance) for gap in gaps):
            for field, value in zip(fields, state):
                field[0] = value
        else:
            _check_replan(joint_names, fields, state, shaped_positions, join_tolerance,
                          replan_tolerance)
            if fade_ns <= 0:
                fade_ns = int(offsets[1] - offsets[0]) if offsets.size > 1 else 1
            new = HermiteTrajectory(joint_names, running.origin_ns, offsets, *fields)
            fade = HermiteTrajectory(joint_names, running.origin_ns,
                                     [switch, switch + int(fade_ns)],
                                     *[np.vstack((gap, np.zeros_like(gap))) for gap in gaps])
            new = combine(new, fade)
            offsets, fields = new.offsets_ns, new._fields()
        fields = [field[1:] for field in fields]
        offsets = offsets[1:]
    old_offsets, old_fields = running.restricted(switch, keep_from_ns)
    fields = [np.vstack((old, new)) for old, new in zip(old_fields, fields)]
    return HermiteTrajectory(joint_names, running.origin_ns,
                             np.concatenate((old_offsets, offsets)), *fields)


def _check_replan(joint_names, fields, state, shaped_positions, join_tolerance,
                  replan_tolerance):
    """Raise TrajectoryError unless a first point at the switch is a replan's start."""
    positions = fields[0][0]
    if shaped_positions is not None:
        gap = np.abs(positions - np.asarray(shaped_positions, dtype=np.float64))
        if np.all(gap <= replan_tolerance):
            return
        j = int(np.argmax(gap))
        raise TrajectoryError(
            f'its first point is at time_from_start 0 while a shaped trajectory runs, and its '
            f'positions of {joint_names[j]} ({positions[j]:.9g}) are neither the running '
            f'shaped command ({shaped_positions[j]:.9g}, replan_tolerance '
            f'{replan_tolerance:g}) nor the raw one ({state[0][j]:.9g}, join_tolerance '
            f'{join_tolerance:g}): start it later than 0 to bridge from there')
    for name, value, field in zip(('positions', 'velocities', 'accelerations'), state, fields):
        gap = np.abs(field[0] - value)
        if np.any(gap > join_tolerance):
            j = int(np.argmax(gap))
            raise TrajectoryError(
                f'its first point is at time_from_start 0 while a shaped trajectory runs, '
                f'and its {name} of {joint_names[j]} ({field[0, j]:.9g}) are not those of '
                f'the running command ({value[j]:.9g}): start it later than 0 to bridge '
                'from there')


# --------------------------------------------------------------------------------------------
# The convolution.

def quantized_train(train):
    """Return ``(times_ns, amplitudes)`` of an impulse train, times rounded to the ns."""
    times = np.rint(np.asarray(train.times) * _NS).astype(np.int64)
    unique, index = np.unique(times, return_inverse=True)
    return unique, np.bincount(index, weights=np.asarray(train.amplitudes))


def convolve(raw: HermiteTrajectory, trains, offsets_s, order=0):
    """
    Return ``sum_i A_i q^(order)(t - t_i)`` per joint at ``offsets_s`` (s after the origin).

    ``trains``: one impulse train per joint of ``raw`` (times rounded to the ns, as shaped).
    """
    t = np.asarray(offsets_s, dtype=np.float64).ravel()
    out = np.zeros((t.size, len(raw.joint_names)))
    for j, train in enumerate(trains):
        times_ns, amplitudes = quantized_train(train)
        for time_ns, amplitude in zip(times_ns, amplitudes):
            out[:, j] += amplitude * raw.evaluate(t - time_ns / _NS, order, joint=j)
    return out


# A raw knot is left out when the segment across it reproduces it to this, relative to the
# largest position (derivatives m times the segment's width^m: in position units). One
# polynomial sampled at time stamps rounded to the ns (as Duration holds them) agrees to
# ~1e-11 there; genuine breakpoints differ by far more.
_REDUNDANT_RELATIVE = 1e-9


def without_redundant_knots(raw: HermiteTrajectory) -> HermiteTrajectory:
    """
    Return ``raw`` without the knots where one polynomial runs on through (the same spline).

    A knot is redundant when the Hermite segment between its two neighbours reproduces its
    positions (and velocities, accelerations, times the segment's width^m) to
    ``_REDUNDANT_RELATIVE`` of the largest position: both sides are then one polynomial of the
    degree (it agrees with each side's segment at both that segment's ends, as many conditions as
    coefficients), so the spline is the same and the knot is no breakpoint. Passes over alternate
    knots (never two neighbours at once) until none is left out. A sampled minimum-jerk move is one
    quintic: 100 points become 2, where each breakpoint costs (impulse times) shaped points.
    """
    offsets, fields = raw.offsets_ns, raw._fields()
    tolerance = _REDUNDANT_RELATIVE * (1.0 + np.max(np.abs(fields[0])))
    matrix = _HERMITE[raw.degree]
    changed, parity = True, 0
    while offsets.size >= 3 and (changed or parity == 1):
        changed = changed if parity else False
        width = (offsets[2:] - offsets[:-2]) / _NS
        s = (offsets[1:-1] - offsets[:-2]) / (offsets[2:] - offsets[:-2])
        data = np.stack([field[end] * (width ** m)[:, None]
                         for end in (slice(None, -2), slice(2, None))
                         for m, field in enumerate(fields)], axis=1)
        coefficients = np.einsum('kc,ncj->nkj', matrix, data)
        redundant = np.ones(s.size, dtype=bool)
        for m, field in enumerate(fields):
            # Derivative m at the knot, times width^m: its gap in position units.
            value = sum(_FALLING[k][m] * coefficients[:, k] * (s ** (k - m))[:, None]
                        for k in range(m, raw.degree + 1))
            gap = np.abs(value - field[1:-1] * (width ** m)[:, None])
            redundant &= np.all(gap <= tolerance, axis=1)
        redundant[parity::2] = False  # never two neighbours in one pass
        parity = 1 - parity
        if np.any(redundant):
            keep = np.concatenate(([True], ~redundant, [True]))
            offsets, fields = offsets[keep], [field[keep] for field in fields]
            changed = True
    if offsets.size == raw.offsets_ns.size:
        return raw
    return HermiteTrajectory(raw.joint_names, raw.origin_ns, offsets, *fields)


def _convolve_at_own(raw, times_ns, amplitudes, orders, joints, from_ns):
    """
    Return (knots, fields): ``sum_i A_i q^(order)(u - t_i)`` at the joints' own breakpoints u.

    The breakpoints are ``u = t_k + t_j`` (``raw``'s knots, the impulse times), from
    ``from_ns`` on, so ``u - t_i = t_k + (t_j - t_i)``: ``q`` is evaluated once at every knot
    plus every distinct difference of impulse times (trains of equally spaced impulses have far
    fewer than I^2: PEI-IS3 * ZVD has 505 of 2025), and the sum over impulses is a matrix
    product with ``W[d, j] = sum of A_i with t_j - t_i = d``. Integer ns throughout: the same
    time is the same float, so nothing differs from evaluating every copy.
    """
    count = times_ns.size
    differences = np.subtract.outer(times_ns, times_ns)  # [j, i] = t_j - t_i
    distinct, index = np.unique(differences, return_inverse=True)
    weights = np.zeros((distinct.size, count))
    np.add.at(weights, (index.reshape(count, count), np.arange(count)[:, None]),
              np.broadcast_to(amplitudes, (count, count)))
    knots = raw.offsets_ns
    points = (knots[:, None] + distinct[None, :]).ravel() / _NS
    pairs = np.add.outer(knots, times_ns).ravel()  # [k, j] = t_k + t_j
    own, first = np.unique(pairs, return_index=True)
    keep = slice(None) if from_ns is None else own > from_ns
    own, first = own[keep], first[keep]
    fields = []
    for value in raw._evaluate_rows(points, orders, joints):
        # (G, K, D) x (D, I) -> (G, K, I): the convolution at every t_k + t_j.
        at_pairs = np.matmul(value.reshape(len(joints), knots.size, distinct.size), weights)
        fields.append(at_pairs.reshape(len(joints), knots.size * count)[:, first].T)
    if from_ns is not None:
        start = (int(from_ns) - times_ns) / _NS
        for field_index, value in enumerate(raw.evaluate_orders(start, orders, joints)):
            fields[field_index] = np.vstack((amplitudes @ value, fields[field_index]))
        own = np.concatenate(([int(from_ns)], own))
    return own, fields


def shape_trajectory(raw: HermiteTrajectory, trains, from_ns: Optional[int] = None,
                     max_points: int = DEFAULT_MAX_POINTS) -> HermiteTrajectory:
    """
    Return the shaped trajectory: the convolution of ``raw`` with one train per joint.

    Its knots are the union of ``raw``'s knots shifted by every impulse time of every joint's
    train, from ``from_ns`` on (ns after the origin; a knot is put there), with the
    convolution's positions (and velocities, accelerations: ``raw``'s degree) at them. The JTC
    interpolates it to the continuous convolution exactly. It ends at rest at ``raw``'s last
    point, later by the longest train. More than ``max_points`` knots: TrajectoryError.
    """
    return shape_terms([(raw, trains)], from_ns, max_points)


def combine(a: HermiteTrajectory, b: HermiteTrajectory, sign: float = 1.0
            ) -> HermiteTrajectory:
    """Return ``a + sign * b`` (same joints, origin and degree) on the union of their knots."""
    if (a.joint_names, a.origin_ns, a.degree) != (b.joint_names, b.origin_ns, b.degree):
        raise ValueError('combine takes trajectories of the same joints, origin and degree')
    knots = np.union1d(a.offsets_ns, b.offsets_ns)
    t = knots / _NS
    fields = [a.evaluate(t, order) + sign * b.evaluate(t, order)
              for order in range((a.degree + 1) // 2)]
    return HermiteTrajectory(a.joint_names, a.origin_ns, knots, *fields)


def shape_terms(terms, from_ns: Optional[int] = None,
                max_points: int = DEFAULT_MAX_POINTS) -> HermiteTrajectory:
    """
    Return ``sum_k conv(raw_k, trains_k)`` for ``terms`` of ``(raw_k, trains_k)``, exactly.

    A retune while a trajectory runs: the running command keeps the trains it was shaped
    with and what the new trajectory changes (the joined command minus the running one, zero
    before the switch) gets the new trains, so the output goes on without a jump (the
    increments of the stream channels, in continuous time). Knots: the union over the terms.
    """
    terms = [(without_redundant_knots(raw), trains) for raw, trains in terms]
    first = terms[0][0]
    for raw, trains in terms:
        if len(trains) != len(raw.joint_names):
            raise ValueError(f'{len(trains)} trains for {len(raw.joint_names)} joints')
        if (raw.joint_names, raw.origin_ns, raw.degree) != \
                (first.joint_names, first.origin_ns, first.degree):
            raise ValueError('the terms must have the same joints, origin and degree')
    quantized = [[quantized_train(train) for train in trains] for _, trains in terms]
    shifts = [np.unique(np.concatenate([times for times, _ in q])) for q in quantized]
    union = np.unique(np.concatenate([np.add.outer(raw.offsets_ns, shift).ravel()
                                      for (raw, _), shift in zip(terms, shifts)]))
    if from_ns is not None:
        union = np.unique(np.concatenate(([int(from_ns)], union[union > from_ns])))
    if union.size > max_points:
        knots = '+'.join(str(raw.offsets_ns.size) for raw, _ in terms)
        times = '+'.join(str(shift.size) for shift in shifts)
        raise TrajectoryError(
            f'the shaped trajectory would have {union.size} points ({knots} knots x {times} '
            f'impulse times), more than max_points={max_points}: send fewer points (the '
            'controller interpolates between them), give the joints one shaper, or raise '
            'max_points')
    orders = range((first.degree + 1) // 2)
    fields = [np.zeros((union.size, len(first.joint_names))) for _ in orders]
    for (raw, _), per_joint in zip(terms, quantized):
        groups = {}
        for j, (times_ns, amplitudes) in enumerate(per_joint):
            groups.setdefault((times_ns.tobytes(), amplitudes.tobytes()), []).append(j)
        for joints in groups.values():
            times_ns, amplitudes = per_joint[joints[0]]
            # The joints' own convolution is a spline on their own union of breakpoints:
            # its values there, then its Hermite interpolant (exact: the same spline) at the
            # union of everything.
            own, values = _convolve_at_own(raw, times_ns, amplitudes, orders, joints,
                                           from_ns)
            if own.size != union.size:  # own is a subset of union: else the same knots
                spline = HermiteTrajectory([raw.joint_names[j] for j in joints],
                                           raw.origin_ns, own, *values)
                values = spline.evaluate_orders(union / _NS, orders)
            for field, value in zip(fields, values):
                field[:, joints] += value
    return HermiteTrajectory(first.joint_names, first.origin_ns, union, *fields)
