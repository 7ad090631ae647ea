"""
Adaptive retuning, the pure part: windows after moves, and the guards of a retune (no ROS).

:class:`MoveWindows` cuts a stream of (command, measurement) sample pairs into the windows the
identifier analyses: the residual vibration once the command has come to rest after a move
(output-only identification), or the move itself plus that rest (input-output).
:class:`RetunePolicy` decides whether an identified mode retunes the shaper: never on "no
mode", only above a confidence, at most a relative change per retune (larger ones are clipped
towards the estimate), not sooner than an interval after the last one, and not for a change
below the hysteresis or within the estimate's own uncertainty. For a table schedule
(``target.schedule``): :class:`VariableTrack` holds the scheduling variable at each sample pair
and says, for a window, the value it was measured at (or why there is none: missing, stale,
moving), and :func:`table_with` puts a mode into the table at that value. The peis_identifier
node (:mod:`peis_ros.node.identifier_node`) is the thin ROS shell around them.
"""

from collections import deque
import math
from typing import Deque, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

__all__ = ['Window', 'MoveWindows', 'Decision', 'RetunePolicy', 'WINDOW_MODES', 'REASONS',
           'VARIABLE_REASONS', 'VariableAt', 'VariableTrack', 'table_with']

WINDOW_MODES = ('residual', 'input_output')
# Why a retune was not made (counted by the node, one counter each).
REASONS = ('no_mode', 'low_confidence', 'interval', 'hysteresis', 'within_uncertainty')
# Why a window gives no value of the scheduling variable (a table schedule is not updated).
VARIABLE_REASONS = ('no_variable', 'variable_moved')


class Window(NamedTuple):
    """One analysis window: the measurement (samples x axes) and the command at its samples."""

    measurement: np.ndarray
    command: np.ndarray
    move: int
    kind: str


class MoveWindows:
    """
    Cut (command, measurement) pairs into windows after moves.

    A move is any change of the command vector by more than ``rest_tolerance``; the command
    is at rest once it has not changed for ``settle_samples`` pairs. ``residual``: the window
    is the measurement from then on, closed at ``max_samples`` or when the next move starts
    (kept if it has ``min_samples``). ``input_output``: the same end, but it starts
    ``pre_samples`` before the move began and holds the command too. One window per move.

    Parameters
    ----------
    kind : str
        ``residual`` or ``input_output``.
    min_samples, max_samples, settle_samples, pre_samples : int
        Window lengths, in sample pairs.
    rest_tolerance : float
        Largest change of a command value between samples that is still rest.

    """

    def __init__(self, kind: str = 'residual', min_samples: int = 100, max_samples: int = 1000,
                 settle_samples: int = 2, pre_samples: int = 10, rest_tolerance: float = 1e-9):
        if kind not in WINDOW_MODES:
            raise ValueError(f'window kind {kind!r} is not one of {", ".join(WINDOW_MODES)}')
        if not 1 <= min_samples <= max_samples:
            raise ValueError(f'need 1 <= min_samples ({min_samples}) <= max_samples '
                             f'({max_samples})')
        self.kind = kind
        self.min_samples = int(min_samples)
        self.max_samples = int(max_samples)
        self.settle_samples = int(settle_samples)
        self.pre_samples = int(pre_samples)
        self.rest_tolerance = float(rest_tolerance)
        self.moves = 0
        self._previous: Optional[np.ndarray] = None
        self._rest = 0
        # A move has begun and its window is not out yet.
        self._active = False
        self._history: Deque = deque(maxlen=max(self.pre_samples, 1))
        self._move_samples: List = []
        self._rest_samples: List = []

    def _emit(self) -> Window:
        samples = self._rest_samples
        if self.kind == 'input_output':
            samples = self._move_samples + samples
        self._rest_samples, self._move_samples = [], []
        self._active = False
        command = np.array([pair[0] for pair in samples])
        measurement = np.array([pair[1] for pair in samples])
        return Window(measurement, command, self.moves, self.kind)

    def add(self, command, measurement) -> Optional[Window]:
        """Add one pair (command vector, measurement vector); return a finished Window."""
        command = np.asarray(command, dtype=float).ravel()
        measurement = np.asarray(measurement, dtype=float).ravel()
        pair = (command, measurement)
        finished = None
        moved = self._previous is not None and (
            command.shape != self._previous.shape
            or bool(np.any(np.abs(command - self._previous) > self.rest_tolerance)))
        self._previous = command
        if moved:
            if self._active and len(self._rest_samples) >= self.min_samples:
                finished = self._emit()
            if not self._active:
                # A new move; its lead-in is the recent history.
                self.moves += 1
                self._active = True
                self._move_samples = list(self._history) if self.pre_samples else []
            else:
                # A pause shorter than a window (between the steps of a shaped command) is
                # part of the move.
                self._move_samples += self._rest_samples
            self._rest_samples = []
            self._rest = 0
            self._move_samples.append(pair)
        elif self._active:
            self._rest += 1
            if self._rest < self.settle_samples:
                self._move_samples.append(pair)
            else:
                self._rest_samples.append(pair)
                if len(self._rest_samples) >= self.max_samples:
                    finished = self._emit()
        self._history.append(pair)
        return finished


class Decision(NamedTuple):
    """What :meth:`RetunePolicy.decide` answered: retune (to omega_n, zeta) or why not."""

    retune: bool
    reason: str
    omega_n: float
    zeta: float
    clipped: bool
    message: str


class RetunePolicy:
    """
    The guards between an identified mode and a retune of the shaper.

    Parameters
    ----------
    min_confidence : float
        Least :attr:`~peis_ros.identification.modes.IdentifiedMode.confidence` (0..1) that
        may retune.
    max_relative_change : float
        Largest relative change of omega_n in one retune; a larger one is clipped to it (the
        next windows finish the way).
    min_interval_s : float
        Least time between two retunes, s.
    hysteresis : float
        Relative change of omega_n below which no retune is made.
    retune_zeta : bool
        Also set zeta (to the estimate, clipped to 0..0.99) when omega_n is retuned, or alone
        when it moved by more than ``zeta_hysteresis`` (absolute).
    zeta_hysteresis : float
        Absolute zeta change below which zeta alone does not retune.

    """

    def __init__(self, min_confidence: float = 0.9, max_relative_change: float = 0.3,
                 min_interval_s: float = 1.0, hysteresis: float = 0.02,
                 retune_zeta: bool = True, zeta_hysteresis: float = 0.02):
        self.min_confidence = float(min_confidence)
        self.max_relative_change = float(max_relative_change)
        self.min_interval_s = float(min_interval_s)
        self.hysteresis = float(hysteresis)
        self.retune_zeta = bool(retune_zeta)
        self.zeta_hysteresis = float(zeta_hysteresis)
        self.last_retune_s: Optional[float] = None

    def decide(self, mode, omega_n: float, zeta: float, now_s: float) -> Decision:
        """Return the decision for ``mode`` (an IdentifiedMode or None) against the current."""
        def skip(reason, message):
            return Decision(False, reason, omega_n, zeta, False, message)

        if mode is None:
            return skip('no_mode', 'no mode in the window')
        described = (f'estimate {mode.frequency_hz:.5g} Hz +- {mode.frequency_se_hz:.2g}, '
                     f'zeta {mode.zeta:.4g}, confidence {mode.confidence:.3f}')
        if not mode.confidence >= self.min_confidence:
            return skip('low_confidence', f'{described}: confidence below '
                                          f'{self.min_confidence:g}')
        if self.last_retune_s is not None and now_s - self.last_retune_s < self.min_interval_s:
            return skip('interval', f'{described}: {now_s - self.last_retune_s:.3g} s since '
                                    f'the last retune, min_interval_s {self.min_interval_s:g}')
        target = float(mode.omega_n)
        change = target / omega_n - 1.0
        new_zeta = float(min(max(mode.zeta, 0.0), 0.99)) if self.retune_zeta else zeta
        zeta_moves = self.retune_zeta and abs(new_zeta - zeta) > self.zeta_hysteresis
        uncertain = abs(target - omega_n) <= 2.0 * mode.frequency_se_hz * 2.0 * math.pi
        if abs(change) < self.hysteresis or uncertain:
            if not zeta_moves:
                reason = 'hysteresis' if abs(change) < self.hysteresis else 'within_uncertainty'
                return skip(reason, f'{described}: omega_n {omega_n:.5g} rad/s is off by '
                                    f'{100 * change:+.2f} % (hysteresis '
                                    f'{100 * self.hysteresis:g} %, 2 standard errors '
                                    f'{100 * 4 * math.pi * mode.frequency_se_hz / omega_n:.2g} %)')
            return Decision(True, 'zeta', omega_n, new_zeta, False,
                            f'{described}: zeta {zeta:.4g} -> {new_zeta:.4g}')
        clipped = abs(change) > self.max_relative_change
        if clipped:
            target = omega_n * (1.0 + math.copysign(self.max_relative_change, change))
        return Decision(True, 'retune', target, new_zeta, clipped,
                        f'{described}: omega_n {omega_n:.5g} -> {target:.5g} rad/s '
                        f'({100 * (target / omega_n - 1):+.2f} %'
                        f'{", clipped by max_relative_change" if clipped else ""}), zeta '
                        f'{zeta:.4g} -> {new_zeta:.4g}')

    def applied(self, now_s: float) -> None:
        """Note that a retune was accepted at ``now_s``."""
        self.last_retune_s = float(now_s)


class VariableAt(NamedTuple):
    """The scheduling variable a window was measured at, or why there is none."""

    value: Optional[float]  # the mean over the window; None: see reason
    reason: str  # '' or one of VARIABLE_REASONS
    message: str


class VariableTrack:
    """
    The scheduling variable beside the identifier's sample pairs.

    :meth:`received` takes each message's value with the time it came (s, a monotonic clock);
    :meth:`sample` records, at each sample pair, the newest value, or None when there is none
    yet or it is older than ``timeout_s`` (0: never too old). :meth:`at` answers for the last
    ``samples`` pairs (a window just out): their mean value, unless one had no value
    (``no_variable``) or they spread by more than ``tolerance`` (``variable_moved``: the mode
    was not measured at one value).
    """

    def __init__(self, history: int, timeout_s: float, tolerance: float):
        self._values: Deque[Optional[float]] = deque(maxlen=max(int(history), 1))
        self.timeout_s = float(timeout_s)
        self.tolerance = float(tolerance)
        self.latest: Optional[float] = None
        self._received_s = -math.inf

    def keep(self, history: int) -> None:
        """Keep the variable of the last ``history`` pairs from now on (the newest kept)."""
        self._values = deque(self._values, maxlen=max(int(history), 1))

    def received(self, value: float, now_s: float) -> None:
        """Note the variable's value ``value`` (finite), received at ``now_s``."""
        self.latest = float(value)
        self._received_s = float(now_s)

    def sample(self, now_s: float) -> None:
        """Record the variable at one sample pair (None if missing or stale)."""
        fresh = self.latest is not None and (
            self.timeout_s <= 0.0 or now_s - self._received_s <= self.timeout_s)
        self._values.append(self.latest if fresh else None)

    def at(self, samples: int) -> VariableAt:
        """Return the variable of the last ``samples`` pairs (see the class)."""
        recent = list(self._values)[-max(int(samples), 1):]
        if samples > self._values.maxlen:
            return VariableAt(None, 'no_variable',
                              f'the window has {samples} samples, the variable is kept for the '
                              f'last {self._values.maxlen}')
        if len(recent) < samples or any(value is None for value in recent):
            missing = sum(value is None for value in recent) + samples - len(recent)
            return VariableAt(None, 'no_variable',
                              f'no value of the variable (none yet, or older than '
                              f'{self.timeout_s:g} s) at {missing} of the {samples} samples of '
                              'the window')
        low, high = min(recent), max(recent)
        if high - low > self.tolerance:
            return VariableAt(None, 'variable_moved',
                              f'the variable moved from {low:g} to {high:g} during the window '
                              f'(more than target.variable_tolerance {self.tolerance:g})')
        return VariableAt(float(np.mean(recent)), '', '')


def table_with(x: Sequence[float], omega_n: Sequence[float], zeta: Sequence[float], at: float,
               new_omega_n: float, new_zeta: Optional[float],
               tolerance: float) -> Tuple[List[float], List[float], List[float], Optional[int]]:
    """
    Return a table (x, omega_n, zeta) with the mode (new_omega_n, new_zeta) put in at ``at``.

    A breakpoint within ``tolerance`` of ``at`` (the nearest) takes the new values (its x is
    kept); otherwise ``at`` is a new breakpoint, in order. ``zeta`` empty (zeta not scheduled)
    stays empty; ``new_zeta`` None keeps a replaced breakpoint's zeta and gives a new one the
    table's zeta interpolated there. Returns the three lists and the index replaced (None: a
    breakpoint was added).
    """
    x, omega_n, zeta = [float(v) for v in x], [float(v) for v in omega_n], \
        [float(v) for v in zeta]
    scheduled = len(zeta) == len(x) and len(x) > 0
    nearest = min(range(len(x)), key=lambda i: abs(x[i] - at)) if x else None
    if nearest is not None and abs(x[nearest] - at) <= tolerance:
        omega_n[nearest] = float(new_omega_n)
        if scheduled and new_zeta is not None:
            zeta[nearest] = float(new_zeta)
        return x, omega_n, zeta, nearest
    index = sum(1 for value in x if value < at)
    if scheduled and new_zeta is None:
        new_zeta = float(np.interp(at, x, zeta))
    x.insert(index, float(at))
    omega_n.insert(index, float(new_omega_n))
    if scheduled:
        zeta.insert(index, float(new_zeta))
    return x, omega_n, zeta, None
