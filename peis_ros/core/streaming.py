"""
Streaming input shaping of setpoint streams: one sample in, one shaped sample out.

Pure numpy, no ROS. :class:`StreamingShaper` shapes the INCREMENTS of its input: each
increment ``du[j] = u[j] - u[j-1]`` is spread over the following samples with the weights of
the shaper active when it arrived, and the output is the running sum (``PEI-IS.md``, "Digital
implementation")::

    y[k] = y[k-1] + sum_i c_i du[k - n_i]

For a fixed shaper that is the FIR filter ``y[k] = sum_i c_i u[k - n_i]``; a change of shaper
never moves the output by itself (bumpless retuning and bypass), and every increment's
vibration is still cancelled by its own shaper.

How it is computed
------------------
The running sum is never formed. With the weights summing to 1, the increments of one shaper
segment (inputs ``b + 1 .. e``, during which one shaper was active) still to be delivered at
step ``k`` add up to ``sum_i c_i (u[e] - u[clip(k - n_i, b, e)])``, so::

    y[k] = u[k] - sum over segments of sum_i c_i (u[e] - u[clip(k - n_i, b, e)])

with ``e = k`` for the active segment: ``sum_i c_i u[clip(k - n_i, b, k)]`` for it, plus
``sum_i c_i u[clip(k - n_i, b, e)] - u[e]`` for every replaced one still pending. The inputs
live in a ring buffer of ``span + 1`` rows stored twice over, so that the rows a step needs
are one contiguous window (memory ``2 (span + 1) x axes`` floats); a step gathers one row per
tap and segment, cost O(taps x axes) independent of the span. Once the last change of the
input is one span old nothing is pending and the output is the input itself, bit for bit (no
running sum, so no round-off to accumulate). A replaced shaper's segment stays active for one
span of its own, then is dropped; the replaced segments still pending are one set of taps
(:class:`_Replaced`, rebuilt when one is added or dropped), delivered in a fixed number of numpy
calls however many there are (a schedule retuning at 20 Hz leaves a span's worth of them).
While the input holds at rest a step is a byte comparison.

Axes with shapers of their own
------------------------------
Each axis may have its own shaper (a 6-joint arm has six modes). A segment then holds every
axis's taps one after the other (the window row, the axis and the weight of each): one flat
gather, one multiply and one sum per axis (``np.add.reduceat``) for all axes, a fixed number
of numpy calls however many shapers there are; when all axes share one shaper the segment
keeps the shared path (one gather of whole rows, one dot). Six different shapers cost at most
twice one shared (bench/bench_streaming.py, docs/benchmarks_streaming.md). A
retune of some axes starts a new segment for all; for the axes whose shaper did not change
the old and the new segment carry the same weights, so their increments are delivered
exactly as before (their output is unchanged; the replaced segment ends one span later).
"""

import math
import numbers
from typing import List, Optional, Union

import numpy as np

from peis_ros.core.axis_shapers import aligned_shapers, check_discretization, per_axis_shapers
from peis_ros.core.checks import check_sample_period
from peis_ros.core.discrete import DiscreteShaper

__all__ = ['StreamingShaper', 'shape_signal']

# Rows of the offline path processed at once: keeps the per-tap temporaries in cache.
_BLOCK_ROWS = 8192


class _Segment:
    """
    One shaper's share of the pending increments: the inputs after ``begin`` up to ``end``.

    ``begin`` is the index of the last input before the segment, or None when the history
    before the segment may be used as it is (the shaper has been active for a span); ``end``
    is None while the segment is the active one. Work arrays are preallocated so that a step
    allocates (almost) nothing.
    """

    __slots__ = ('weights', 'span', 'view_index', 'begin', 'end', 'index', 'gathered',
                 'per_axis', 'product', 'columns', 'flat_index', 'starts', 'rows', 'taps')

    def __init__(self, shapers: tuple, begin: Optional[int], n_axes: int):
        distinct = {id(shaper): shaper for shaper in shapers}
        self.taps = None  # once replaced: its taps as _Replaced takes them (_replaced_taps)
        self.begin = begin
        self.end = None
        self.span = max(shaper.span for shaper in distinct.values())
        self.per_axis = len(distinct) > 1
        if not self.per_axis:
            shaper = shapers[0]
            self.weights = shaper.weights
            # Row of input k - n_i in the window history[base - span:base + 1] (base: row
            # of k).
            self.view_index = shaper.span - shaper.delays
            self.index = np.empty(len(shaper), np.int64)
            self.gathered = np.empty((len(shaper), n_axes))
            return
        # Every axis's taps, axis after axis: the window's row of each tap (view_index), its
        # column (the axis) and weight; one flat gather for all, one sum per axis.
        self.view_index = np.concatenate([self.span - s.delays for s in shapers])
        self.columns = np.concatenate([np.full(len(s), axis, np.int64)
                                       for axis, s in enumerate(shapers)])
        self.weights = np.concatenate([s.weights for s in shapers])
        self.starts = np.cumsum([0] + [len(s) for s in shapers[:-1]])
        self.flat_index = self.view_index * n_axes + self.columns
        self.rows = np.empty(self.view_index.size, np.int64)
        self.index = np.empty(self.view_index.size, np.int64)
        self.gathered = np.empty(self.view_index.size)
        self.product = np.empty(self.view_index.size)

    def deliver(self, window: np.ndarray, low: Optional[int] = None) -> np.ndarray:
        """
        Return sum_i c_i u[k - n_i] per axis, rows clipped below at ``low`` (per-axis path).

        ``window``: the history rows ``base - span .. base`` (contiguous, span + 1 rows). Only
        the shaper in force calls it (replaced ones are delivered by :class:`_Replaced`).
        """
        if low is None:
            index = self.flat_index
        else:
            rows = np.maximum(self.view_index, low, out=self.rows)
            index = np.multiply(rows, window.shape[1], out=self.index)
            index += self.columns
        gathered = window.reshape(-1).take(index, out=self.gathered, mode='clip')
        return np.add.reduceat(np.multiply(self.weights, gathered, out=self.product),
                               self.starts)


def _replaced_taps(segment: _Segment, n_axes: int, shared: bool):
    """
    Return a replaced segment's taps as :class:`_Replaced` takes them (kept on the segment).

    ``shared`` (every pending segment's shaper is every axis's): its delays and weights, and
    a last tap of delay 0 and weight -1 (the ``- u[end]``). Else (n_axes, taps) arrays of
    delays and weights, a shared segment's taps in every row, per-axis ones zero-padded.
    """
    if segment.taps is not None and segment.taps[0] == shared:
        return segment.taps[1]
    delays = segment.span - segment.view_index
    if shared:
        taps = (np.append(delays, 0), np.append(segment.weights, -1.0))
    elif not segment.per_axis:
        taps = (np.broadcast_to(delays, (n_axes, delays.size)),
                np.broadcast_to(segment.weights, (n_axes, delays.size)))
    else:
        taps = _padded_taps(segment, n_axes)
    segment.taps = (shared, taps)
    return taps


def _padded_taps(segment: _Segment, n_axes: int):
    """Return a per-axis segment's taps as (n_axes, taps) arrays, zero-padded."""
    counts = np.diff(np.append(segment.starts, segment.weights.size))
    width = int(counts.max())
    # Padding taps weigh 0 at delay 0 (the newest input: finite), so they add nothing.
    delays = np.zeros((n_axes, width), np.int64)
    weights = np.zeros((n_axes, width))
    position = np.arange(segment.weights.size) - np.repeat(segment.starts, counts)
    delays[segment.columns, position] = segment.span - segment.view_index
    weights[segment.columns, position] = segment.weights
    return delays, weights


class _Replaced:
    """
    Every replaced segment still pending, as one set of taps: one pass for all of them.

    The taps of each replaced segment side by side, one row per axis (a shared segment's
    taps in every row; per-axis ones padded with zero weights): a delay ``n``, a weight ``c``
    and the segment's inputs ``[low, high]`` (absolute indices ``begin .. end``). At step
    ``k`` they deliver ``sum c u[clip(k - n, low, high)] - sum over segments u[end]`` per
    axis: a fixed number of numpy calls per step however many segments are pending (a
    schedule at 20 Hz leaves a span's worth of them; a pass each cost several microseconds
    apiece). Rebuilt (concatenated) when a segment is added or finishes.
    """

    __slots__ = ('span', 'expiry', 'shared', 'delays', 'low', 'high', 'columns', 'weights',
                 'ends', 'inputs', 'gathered')

    def __init__(self, segments: List[_Segment], n_axes: int):
        self.span = max(segment.span for segment in segments)
        # The first step at which a segment has delivered everything (it is dropped then).
        self.expiry = min(segment.end + segment.span for segment in segments)
        unbounded = np.iinfo(np.int64).min
        lows = np.array([unbounded if s.begin is None else s.begin for s in segments], np.int64)
        ends = np.array([segment.end for segment in segments], np.int64)
        # Every axis shares each segment's shaper (a schedule's updates): one row of taps, a
        # gather of whole input rows and one dot; each segment's - u[end] is one more tap
        # (weight -1 on the input clipped to [end, end]).
        self.shared = not any(segment.per_axis for segment in segments)
        taps = [_replaced_taps(segment, n_axes, self.shared) for segment in segments]
        if self.shared:
            widths = [delays.size for delays, _ in taps]
            self.delays = np.concatenate([delays for delays, _ in taps])
            self.weights = np.concatenate([weights for _, weights in taps])
            self.low = np.repeat(lows, widths)
            self.low[np.cumsum(widths) - 1] = ends
            self.high = np.repeat(ends, widths)
            self.inputs = np.empty(self.delays.size, np.int64)
            self.gathered = np.empty((self.delays.size, n_axes))
            return
        widths = [delays.shape[1] for delays, _ in taps]
        self.delays = np.concatenate([delays for delays, _ in taps], axis=1)
        self.weights = np.concatenate([weights for _, weights in taps], axis=1)
        self.low = np.repeat(lows, widths)
        self.high = np.repeat(ends, widths)
        self.columns = np.arange(n_axes, dtype=np.int64)[:, None]
        self.ends = ends
        self.inputs = np.empty(self.delays.shape, np.int64)
        self.gathered = np.empty(self.delays.shape)

    def deliver(self, k: int, history: np.ndarray, base: int) -> np.ndarray:
        """Return what the replaced segments deliver at step ``k`` (row ``base`` holds u[k])."""
        span = self.span
        window = history[base - span:base + 1]  # row r holds input k - span + r
        inputs = np.subtract(k, self.delays, out=self.inputs)
        np.minimum(inputs, self.high, out=inputs)
        np.maximum(inputs, self.low, out=inputs)
        inputs -= k - span
        if self.shared:
            return self.weights.dot(window.take(inputs, axis=0, out=self.gathered))
        inputs *= window.shape[1]
        inputs += self.columns
        gathered = window.reshape(-1).take(inputs, out=self.gathered)
        gathered *= self.weights
        delivered = gathered.sum(axis=1)
        delivered -= window.take(self.ends - (k - span), axis=0).sum(axis=0)
        return delivered


class StreamingShaper:
    """
    Shape a stream of setpoints sample by sample, for one or many axes.

    Parameters
    ----------
    shaper : ImpulseTrain or DiscreteShaper, or a list of them
        The shaper, or one per axis. An ImpulseTrain is discretized with ``discretization``;
        a DiscreteShaper must have been made for ``sample_period``. Several modes on one
        axis: :func:`peis_ros.core.discrete.combine`.
    sample_period : float
        Sample period Ts (s) of the stream.
    n_axes : int
        Number of axes shaped together (>= 1).
    initial : float or array_like, optional
        Start at rest at this value (a scalar is used for every axis). By default the shaper
        starts at rest at the first sample it is given.
    discretization : {'exact', 'linear', 'round'}
        How ImpulseTrains are placed on the sample grid (see :func:`discretize`).
    align_delays : bool
        Delay each axis by the difference between the largest group delay of the axes'
        shapers and its own (:func:`aligned_shapers`), so that a coordinated move keeps its
        path; kept on every ``set_shaper`` (bumpless, as any change of shaper). Default False.

    Notes
    -----
    ``step`` costs O(taps x axes) per active shaper, independent of the span; after
    ``set_shaper`` the old shaper stays active for one span of its own. Memory is
    ``2 (span + 1) x n_axes`` floats for the longest shaper set since the last rest (a
    ``set_shaper`` or ``reset`` at rest resizes it). Bad arguments raise ValueError and leave
    the state untouched.

    Examples
    --------
    >>> import math
    >>> from peis_ros.core.shapers import pei
    >>> shaper = StreamingShaper(pei(1, zeta=0.05, omega_n=2 * math.pi * 5), 0.01, n_axes=2)
    >>> y = shaper.step([0.0, 0.0])      # starts at rest at the first sample
    >>> y = shaper.step([1.0, -1.0])     # a step on both axes begins to pass through

    """

    def __init__(self, shaper, sample_period: float, n_axes: int = 1,
                 initial=None, discretization: str = 'exact', align_delays: bool = False):
        sample_period = check_sample_period(sample_period)
        method = check_discretization(discretization)
        if isinstance(n_axes, bool) or not isinstance(n_axes, numbers.Integral) or n_axes < 1:
            raise ValueError(f'n_axes={n_axes!r} must be an integer >= 1')
        if not isinstance(align_delays, bool):
            raise ValueError(f'align_delays={align_delays!r} must be True or False')
        self._sample_period = sample_period
        self._method = method
        self._n_axes = int(n_axes)
        self._align = align_delays
        self._set_shapers(self._axis_shapers(shaper))
        value = None if initial is None else self._value(initial, 'initial')
        self._shape = (self._n_axes,)
        self._scalar = np.empty(1)
        # Few axes: the last input as Python floats too (list == compares values, so -0.0
        # equals 0.0, in a fraction of a numpy call).
        self._few = self._n_axes <= 32
        if value is None:
            self._wait_for_first_sample()
        else:
            self._rest(value)

    # ----------------------------------------------------------------------------------------
    # Properties.

    def _axis_shapers(self, shaper) -> tuple:
        shapers = per_axis_shapers(shaper, self._n_axes, self._sample_period, self._method)
        return aligned_shapers(shapers) if self._align else shapers

    @property
    def align_delays(self) -> bool:
        """Return whether each axis is delayed to the channel's largest group delay."""
        return self._align

    @property
    def shaper(self) -> Optional[DiscreteShaper]:
        """Return the active discrete shaper of every axis; None when the axes' differ."""
        return self._shaper

    @property
    def shapers(self) -> tuple:
        """Return the active discrete shaper of each axis."""
        return self._shapers

    def _set_shapers(self, shapers: tuple) -> None:
        self._shapers = shapers
        self._shaper = shapers[0] if all(s is shapers[0] for s in shapers) else None
        self._span = max(s.span for s in set(shapers))

    @property
    def n_axes(self) -> int:
        """Return the number of axes."""
        return self._n_axes

    @property
    def sample_period(self) -> float:
        """Return the sample period Ts (s)."""
        return self._sample_period

    @property
    def discretization(self) -> str:
        """Return how ImpulseTrains given to this shaper are discretized."""
        return self._method

    @property
    def output(self) -> np.ndarray:
        """Return a copy of the last shaped sample (NaN before the first without ``initial``)."""
        return self._output.copy()

    @property
    def started(self) -> bool:
        """Return whether the shaper has a state (``initial``, a ``reset`` or a sample)."""
        return self._started

    @property
    def settled(self) -> bool:
        """Return True when nothing is pending: the output equals the last input, and stays."""
        return self._step_index > self._due

    # ----------------------------------------------------------------------------------------
    # Commands.

    def step(self, u) -> Union[np.ndarray, float]:
        """
        Shape one sample.

        Parameters
        ----------
        u : float or array_like
            The new input: a float (one axis only) or an array of ``n_axes`` values.

        Returns
        -------
        float or ndarray
            The shaped sample: a float for a float input, else a new array of ``n_axes``.

        Raises
        ------
        ValueError
            For a wrong shape or a non-finite value; the state is left untouched.

        """
        if not isinstance(u, np.ndarray) and (
                isinstance(u, float) or (isinstance(u, numbers.Real) and not isinstance(u, bool))):
            if self._n_axes != 1:
                raise ValueError(f'step takes an array of {self._n_axes} values, got a scalar')
            scalar = self._scalar
            try:
                scalar[0] = u
            except OverflowError:
                raise ValueError('input must be finite, got an integer beyond the float '
                                 'range') from None
            return float(self._advance(scalar)[0])
        try:
            array = np.asarray(u, dtype=np.float64)
        except OverflowError:
            raise ValueError('input must be finite, got an integer beyond the float '
                             'range') from None
        except (TypeError, ValueError):
            raise ValueError(f'step takes an array of {self._n_axes} numbers, got {u!r}') \
                from None
        if array.shape != self._shape:
            raise ValueError(f'step takes an array of shape ({self._n_axes},), got shape '
                             f'{array.shape}')
        return self._advance(array).copy()

    def set_shaper(self, shaper) -> None:
        """
        Switch to another shaper, bumplessly.

        Increments already received finish with the old weights, new ones use the new: the
        output does not move at the switch. ``DiscreteShaper.identity`` (or
        ``ImpulseTrain.identity()``) is bypass. Setting the active shaper again does nothing.
        With one shaper per axis, each axis goes on bumplessly from its own previous shaper
        and the axes whose shaper is unchanged go on exactly as before.

        Parameters
        ----------
        shaper : ImpulseTrain or DiscreteShaper, or a list of them
            The new shaper, or one per axis; an ImpulseTrain is discretized with this
            object's method, a DiscreteShaper must match ``sample_period``.

        """
        new = self._axis_shapers(shaper)
        if new == self._shapers:
            return
        if self.settled:
            # Nothing pending: start afresh at rest at the last input (ring sized for new).
            self._set_shapers(new)
            if self._started:
                self._rest(self._last_input(), keep_index=True)
            else:
                self._wait_for_first_sample()
            return
        self._set_shapers(new)
        self._grow(max([self._span, self._current.span] + [s.span for s in self._old]))
        last = self._step_index - 1
        self._current.end = last
        self._old.append(self._current)
        self._replaced = _Replaced(self._old, self._n_axes)
        self._current = _Segment(new, last, self._n_axes)

    def reset(self, value) -> None:
        """Forget everything and rest at ``value`` (a scalar, or an array of ``n_axes``)."""
        self._rest(self._value(value, 'value'))

    # ----------------------------------------------------------------------------------------
    # Internals.

    def _value(self, value, name: str) -> np.ndarray:
        """Check a rest value: a scalar for every axis or an array of n_axes."""
        try:
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f'{name} must be a number or an array of {self._n_axes} numbers, '
                             f'got {value!r}') from None
        if array.ndim == 0:
            array = np.full(self._n_axes, float(array))
        if array.shape != (self._n_axes,):
            raise ValueError(f'{name} must be a scalar or have shape ({self._n_axes},), got '
                             f'shape {array.shape}')
        if not np.all(np.isfinite(array)):
            raise ValueError(f'{name} must be finite, got {value!r}')
        return array

    def _last_input(self) -> np.ndarray:
        return np.frombuffer(self._input_bytes, dtype=np.float64).copy()

    def _rest(self, value: np.ndarray, keep_index: bool = False) -> None:
        """Rest at ``value``: every remembered input equals it, nothing pending."""
        rows = self._span + 1
        # The ring is stored twice over (rows j and j + rows hold the same input) so that the
        # inputs a step needs are one contiguous window: a gather with fixed indices.
        self._rows = rows
        self._history = np.empty((2 * rows, self._n_axes))
        self._history[:] = value
        if not keep_index:
            self._step_index = 0  # index k of the next input
        self._due = self._step_index - 1  # nothing pending once input _due is processed
        self._last_change = self._step_index - rows  # the ring is full of the current input
        self._current = _Segment(self._shapers, None, self._n_axes)
        self._old: List[_Segment] = []
        self._replaced: Optional[_Replaced] = None
        self._input_bytes = value.tobytes()
        self._input_values = value.tolist() if self._few else None
        self._output = value.copy()
        self._started = True

    def _wait_for_first_sample(self) -> None:
        """No state yet: the first sample will be the rest value."""
        self._rest(np.zeros(self._n_axes))
        self._started = False
        self._input_bytes = b''  # differs from every sample: the first one is 'changed'
        self._input_values = None
        self._output = np.full(self._n_axes, np.nan)

    def _grow(self, span: int) -> None:
        """Make the ring hold ``span + 1`` inputs, keeping the recent ones."""
        rows = span + 1
        old_rows = self._rows
        if rows <= old_rows:
            return
        history = np.empty((2 * rows, self._n_axes))
        # Older inputs than the old ring held are never read: the segments that would read
        # them start after them. Fill them with the last input to keep the ring's invariant
        # (inputs since the last change equal the last input).
        history[:] = self._last_input()
        index = np.arange(self._step_index - old_rows, self._step_index)
        recent = self._history[index % old_rows]
        history[index % rows] = recent
        history[index % rows + rows] = recent
        self._history = history
        self._rows = rows

    def _advance(self, u: np.ndarray) -> np.ndarray:
        """Process input ``u`` (shape checked); return the internal output array."""
        u_bytes = u.tobytes()
        changed = u_bytes != self._input_bytes
        if changed:
            # Other bytes, maybe equal values: -0.0 after 0.0 is no move.
            if self._few:
                values = u.tolist()
                changed = values != self._input_values
                finite = not changed or all(map(math.isfinite, values))
            else:
                # (Equal values with other bytes need a zero: compare only then.)
                changed = not (self._started and not u.all()
                               and np.array_equal(u, self._last_input()))
                finite = not changed or np.isfinite(u).all()
            if not finite:
                raise ValueError(f'input must be finite, got {u!r}')
        if changed:
            if not self._started:
                self._rest(u.copy())
                self._step_index = 1
                return self._output
        k = self._step_index
        self._step_index = k + 1
        due = self._due
        rows = self._rows
        history = self._history
        if changed:
            self._last_change = k
            self._input_bytes = u_bytes
            if self._few:
                self._input_values = values
            if k + self._current.span > due:
                self._due = due = k + self._current.span
        elif k > due:
            # At rest and the input holds: the output is the input. Keep writing it until
            # the whole ring holds it, so that the next move finds a clean history.
            if k - self._last_change < rows:
                row = k % rows
                history[row] = u
                history[row + rows] = u
            return self._output
        row = k % rows
        history[row] = u
        history[row + rows] = u
        if k >= due:
            # Every increment has been delivered: the output is the input, bit for bit.
            self._old.clear()
            self._replaced = None
            self._output = output = u.copy()
            return output
        base = row + rows
        current = self._current
        span = current.span
        begin = current.begin
        if begin is not None and k - begin >= span:
            current.begin = begin = None
        if current.per_axis:
            output = current.deliver(history[base - span:base + 1],
                                     None if begin is None else span - (k - begin))
        elif begin is None:
            index = current.view_index
        else:
            # The active shaper started at begin + 1: older increments are not its own.
            index = np.maximum(current.view_index, span - (k - begin), out=current.index)
        if not current.per_axis:
            gathered = history[base - span:base + 1].take(index, axis=0, out=current.gathered,
                                                          mode='clip')
            output = current.weights.dot(gathered)
        if self._old:
            self._old_segments(k, history, base, output)
        self._output = output
        return output

    def _old_segments(self, k: int, history: np.ndarray, base: int, output: np.ndarray):
        """Add what replaced shapers still deliver; drop the finished ones."""
        replaced = self._replaced
        if k >= replaced.expiry:
            self._old[:] = [segment for segment in self._old if k < segment.end + segment.span]
            if not self._old:
                self._replaced = None
                return
            self._replaced = replaced = _Replaced(self._old, self._n_axes)
        output += replaced.deliver(k, history, base)


def shape_signal(shaper, signal, sample_period: float, initial=None,
                 discretization: str = 'exact') -> np.ndarray:
    """
    Shape a whole signal offline: the same numbers as :class:`StreamingShaper` (to 1e-12).

    Parameters
    ----------
    shaper : ImpulseTrain or DiscreteShaper, or a list of them
        The shaper (an ImpulseTrain is discretized with ``discretization``), or one per
        column of ``signal``. Several modes: :func:`peis_ros.core.discrete.combine`, or
        :meth:`peis_ros.config.plan.ShapingPlan.axis_shapers` for the node's description.
    signal : array_like
        Samples, shape ``(N,)`` or ``(N, n_axes)``.
    sample_period : float
        Sample period Ts (s).
    initial : float or array_like, optional
        The value the signal was at rest at before its first sample; default ``signal[0]``.
    discretization : {'exact', 'linear', 'round'}
        See :func:`discretize`.

    Returns
    -------
    ndarray
        The shaped signal, the same shape as ``signal``.

    Raises
    ------
    ValueError
        For a ``signal`` or ``initial`` that is not finite numbers of the right shape
        (integers beyond the float range included), a bad sample period, discretization or
        shaper; the message names the argument.

    Notes
    -----
    Product shapers are applied factor by factor in cascade (a few taps per factor instead
    of their full product), each in the difference form ``x - sum_i c_i (x - x[k - n_i])`` so
    that a signal at rest comes out exactly at rest.

    """
    sample_period = check_sample_period(sample_period)
    method = check_discretization(discretization)
    try:
        x = np.array(signal, dtype=np.float64)
    except OverflowError:
        raise ValueError('signal must be finite, got an integer beyond the float range') \
            from None
    except (TypeError, ValueError):
        raise ValueError('signal must be an array of numbers') from None
    if x.ndim not in (1, 2) or x.shape[0] == 0:
        raise ValueError(f'signal must have shape (N,) or (N, n_axes) with N >= 1, got shape '
                         f'{x.shape}')
    if not np.all(np.isfinite(x)):
        raise ValueError('signal must be finite')
    flat = x.ndim == 1
    x = x.reshape(x.shape[0], -1)
    if initial is None:
        rest = x[0].copy()
    else:
        refusal = f'initial must be a finite scalar or have shape ({x.shape[1]},)'
        try:
            rest = np.array(initial, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f'{refusal}, got {initial!r}') from None
        if rest.ndim == 0:
            rest = np.full(x.shape[1], float(rest))
        if rest.shape != (x.shape[1],) or not np.all(np.isfinite(rest)):
            raise ValueError(refusal)
    shapers = per_axis_shapers(shaper, x.shape[1], sample_period, method)
    columns = {}
    for axis, one in enumerate(shapers):
        columns.setdefault(id(one), (one, []))[1].append(axis)
    out = np.empty_like(x)
    for one, axes in columns.values():
        part = x[:, axes] if len(columns) > 1 else x
        for delays, weights in one.stages:
            part = _fir_stage(part, rest[axes], delays, weights)
        out[:, axes] = part
    return out.reshape(-1) if flat else out


def _fir_stage(x: np.ndarray, rest: np.ndarray, delays: np.ndarray,
               weights: np.ndarray) -> np.ndarray:
    """``y[k] = x[k] - sum_i c_i (x[k] - x[k - n_i])``, with ``x = rest`` before the start."""
    span = int(delays[-1])
    padded = np.concatenate((np.broadcast_to(rest, (span, x.shape[1])), x))
    out = np.empty_like(x)
    taps = [(int(n), float(c)) for n, c in zip(delays, weights) if n != 0]
    for start in range(0, x.shape[0], _BLOCK_ROWS):
        stop = min(start + _BLOCK_ROWS, x.shape[0])
        block = x[start:stop]
        pending = np.zeros_like(block)
        scratch = np.empty_like(block)
        for delay, weight in taps:
            np.subtract(block, padded[span + start - delay:span + stop - delay], out=scratch)
            scratch *= weight
            pending += scratch
        np.subtract(block, pending, out=out[start:stop])
    return out
