"""
Input shaper design: ZV, ZVD^k, EI (one to three humps) and the PEI-IS family.

Pure numpy/scipy, no ROS. Every shaper is an :class:`ImpulseTrain`: impulse times in seconds
(starting at 0, strictly increasing) and amplitudes summing to 1, for a second-order mode
``G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2)`` with natural frequency ``omega_n`` (rad/s) and
damping ratio ``zeta``.

The perturbation-based extra-insensitive shapers (PEI-IS) follow K.-H. Rew, C.-W. Ha and
K.-S. Kim, "An impulse-time perturbation approach for enhancing the robustness of
extra-insensitive input shapers", Automatica 49 (2013): products of two-impulse ZV factors whose
delays are perturbed by ``eps`` (and ``delta`` for three humps). ``method='fit'`` uses the
paper's design formulas (eq. 14, Table 1); ``method='exact'`` solves the paper's hump conditions
numerically so the constrained hump peaks equal ``vtol``.
"""

import functools
import math
import numbers
import types
from typing import Callable, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy import optimize

__all__ = [
    'ImpulseTrain', 'ZVFactor', 'PEIParameters', 'SHAPER_NAMES', 'DESIGN_METHODS',
    'zv', 'zvd', 'ei', 'ei2', 'ei3', 'pei', 'pei_parameters', 'pei_from_perturbations',
    'hump_peaks', 'make_shaper', 'ShaperKind', 'SHAPERS', 'shaper_kind', 'shaper_family',
    'shaper_label', 'DESIGN_ARGUMENTS', 'HUMP_COUNTS',
]

# Times closer than this (relative to the train's duration) are one impulse.
_MERGE_RTOL = 1e-12
# Tolerated deviation of sum(amplitudes) from 1 for a user-built train.
_SUM_TOL = 1e-9


# --------------------------------------------------------------------------------------------
# Argument checks: every public constructor reports bad input with an actionable message.

def _real(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a real number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return value


def _check_zeta(zeta, upper=1.0):
    zeta = _real('zeta', zeta)
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f'zeta={zeta:g} is outside [0, 1): the damping ratio of an '
                         'underdamped mode')
    if zeta > upper:
        raise ValueError(f'zeta={zeta:g} is above {upper:g}, the largest damping this '
                         "shaper's design formulas are valid for")
    return zeta


def _check_omega_n(omega_n):
    omega_n = _real('omega_n', omega_n)
    if omega_n <= 0.0:
        raise ValueError(f'omega_n={omega_n:g} rad/s must be > 0 (natural frequency '
                         'in rad/s; 2*pi*f for f in Hz)')
    return omega_n


def _check_vtol(vtol):
    vtol = _real('vtol', vtol)
    if not 0.0 < vtol < 1.0:
        raise ValueError(f'vtol={vtol:g} is outside (0, 1): the tolerable residual vibration '
                         'as a fraction (0.05 for 5 %)')
    return vtol


def _check_humps(humps):
    if isinstance(humps, bool) or not isinstance(humps, numbers.Integral) \
            or humps not in (1, 2, 3):
        raise ValueError(f'humps={humps!r} must be 1, 2 or 3')
    return int(humps)


# PEI design methods: numerical solution of the design conditions, or the paper's fits.
DESIGN_METHODS = ('exact', 'fit')


def _check_method(method):
    if method not in DESIGN_METHODS:
        raise ValueError(f"method={method!r} must be 'exact' (numerical design) or "
                         "'fit' (the paper's formulas)")
    return method


def _zv_amplitudes(zeta):
    """Return (A1, A2) of the ZV shaper for damping ratio ``zeta``."""
    k = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
    return 1.0 / (1.0 + k), k / (1.0 + k)


# --------------------------------------------------------------------------------------------
# The impulse train.

class ZVFactor(NamedTuple):
    """
    A two-impulse ZV factor ``A1 + A2 exp(-T s)`` with zeros at the poles of one mode.

    Attributes
    ----------
    omega_n : float
        Natural frequency (rad/s) of the mode the factor cancels.
    zeta : float
        Damping ratio of that mode.

    """

    omega_n: float
    zeta: float

    @property
    def delay(self) -> float:
        """Delay T (s) of the second impulse: half the damped period of the mode."""
        return math.pi / (self.omega_n * math.sqrt(1.0 - self.zeta * self.zeta))

    @property
    def amplitudes(self) -> Tuple[float, float]:
        """Amplitudes (A1, A2) of the two impulses (A1 + A2 = 1)."""
        return _zv_amplitudes(self.zeta)

    @property
    def pole(self) -> complex:
        """Return the cancelled pole ``-zeta wn + j wn sqrt(1 - zeta^2)`` (rad/s)."""
        return complex(-self.zeta * self.omega_n,
                       self.omega_n * math.sqrt(1.0 - self.zeta * self.zeta))


def _readonly(array):
    array.setflags(write=False)
    return array


def _merge(times, amplitudes):
    """Sort impulses by time and merge those at (numerically) equal times."""
    order = np.argsort(times, kind='stable')
    times = times[order]
    amplitudes = amplitudes[order]
    tol = _MERGE_RTOL * max(float(times[-1]), 1e-300)
    keep = np.concatenate(([True], np.diff(times) > tol))
    groups = np.cumsum(keep) - 1
    merged_amplitudes = np.bincount(groups, weights=amplitudes)
    merged_times = times[keep]
    merged_times[0] = 0.0
    return merged_times, merged_amplitudes


class ImpulseTrain:
    """
    An input shaper: impulses at ``times`` (s) with ``amplitudes`` summing to 1.

    The shaped command is ``u_shaped(t) = sum_i A_i u(t - t_i)``. Instances are immutable.

    Parameters
    ----------
    times : array_like
        Impulse times in seconds, strictly increasing, the first exactly 0.
    amplitudes : array_like
        Impulse amplitudes, one per time, summing to 1 (unity DC gain) within 1e-9.
    factors : sequence of ZVFactor, optional
        For product shapers (ZVD^k, PEI and their convolutions): the two-impulse ZV factors
        whose product this train is. The exact digital implementation needs them.
    name : str
        A short label, e.g. ``'pei3'``.
    design : mapping, optional
        Design values (``zeta``, ``omega_n``, ``vtol``, ``eps``, ``delta``...) kept for
        reporting.

    """

    __slots__ = ('_times', '_amplitudes', '_factors', '_name', '_design')

    def __init__(self, times, amplitudes, *, factors: Optional[Sequence[ZVFactor]] = None,
                 name: str = 'custom', design: Optional[Dict[str, float]] = None):
        times = np.array(times, dtype=np.float64, ndmin=1)
        amplitudes = np.array(amplitudes, dtype=np.float64, ndmin=1)
        if times.ndim != 1 or amplitudes.shape != times.shape or times.size == 0:
            raise ValueError('times and amplitudes must be non-empty 1-D arrays of equal length')
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(amplitudes))):
            raise ValueError('impulse times and amplitudes must be finite')
        if times[0] != 0.0:
            raise ValueError(f'the first impulse must be at t=0, got {times[0]!r}')
        if np.any(np.diff(times) <= 0.0):
            raise ValueError('impulse times must be strictly increasing')
        total = float(np.sum(amplitudes))
        if abs(total - 1.0) > _SUM_TOL:
            raise ValueError(f'amplitudes must sum to 1 (unity DC gain), got {total!r}')
        self._times = _readonly(times)
        self._amplitudes = _readonly(amplitudes)
        self._factors = None if factors is None else tuple(ZVFactor(*f) for f in factors)
        self._name = str(name)
        self._design = types.MappingProxyType(dict(design or {}))

    @classmethod
    def identity(cls) -> 'ImpulseTrain':
        """Return the unit impulse at 0: no shaping (the empty product of ZV factors)."""
        return cls([0.0], [1.0], factors=(), name='none')

    @classmethod
    def from_factors(cls, factors: Sequence[ZVFactor], *, name: str = 'product',
                     design: Optional[Dict[str, float]] = None) -> 'ImpulseTrain':
        """Return the product of two-impulse ZV factors, equal times collected."""
        factors = tuple(ZVFactor(*f) for f in factors)
        times = np.zeros(1)
        amplitudes = np.ones(1)
        for factor in factors:
            a1, a2 = factor.amplitudes
            times = np.concatenate((times, times + factor.delay))
            amplitudes = np.concatenate((amplitudes * a1, amplitudes * a2))
            if times.size > 256:
                # Long products (ZVD^k, large k) have many equal times: collect as we go.
                times, amplitudes = _merge(times, amplitudes)
        times, amplitudes = _merge(times, amplitudes)
        amplitudes = amplitudes / amplitudes.sum()
        return cls(times, amplitudes, factors=factors, name=name, design=design)

    @property
    def times(self) -> np.ndarray:
        """Return the impulse times in s (read-only float64 array, the first 0)."""
        return self._times

    @property
    def amplitudes(self) -> np.ndarray:
        """Impulse amplitudes, read-only float64 array summing to 1."""
        return self._amplitudes

    @property
    def duration(self) -> float:
        """Time of the last impulse (s): the delay the shaper adds to a move."""
        return float(self._times[-1])

    @property
    def factors(self) -> Optional[Tuple[ZVFactor, ...]]:
        """Return the ZV factors of a product shaper, or None for other shapers (EI family)."""
        return self._factors

    @property
    def name(self) -> str:
        """Short label of the shaper."""
        return self._name

    @property
    def design(self) -> types.MappingProxyType:
        """Read-only mapping of the design values the shaper was built from."""
        return self._design

    def __len__(self) -> int:
        """Return the number of impulses."""
        return int(self._times.size)

    def __eq__(self, other):
        """Compare impulses, factors and name."""
        if not isinstance(other, ImpulseTrain):
            return NotImplemented
        return (np.array_equal(self._times, other._times)
                and np.array_equal(self._amplitudes, other._amplitudes)
                and self._factors == other._factors and self._name == other._name)

    def __hash__(self):
        """Hash the impulses."""
        return hash((self._times.tobytes(), self._amplitudes.tobytes(), self._name))

    def __repr__(self):
        """Show name, impulse count and duration."""
        return (f'ImpulseTrain(name={self._name!r}, impulses={len(self)}, '
                f'duration={self.duration:.6g} s)')

    def convolve(self, other: 'ImpulseTrain') -> 'ImpulseTrain':
        """
        Return the product shaper of ``self`` and ``other`` (shapes both modes).

        The result's impulses are all pairwise sums of times with products of amplitudes,
        equal times collected. It is a product shaper (has ``factors``) when both are.
        """
        if not isinstance(other, ImpulseTrain):
            raise TypeError('convolve takes an ImpulseTrain')
        times = np.add.outer(self._times, other._times).ravel()
        amplitudes = np.multiply.outer(self._amplitudes, other._amplitudes).ravel()
        times, amplitudes = _merge(times, amplitudes)
        amplitudes = amplitudes / amplitudes.sum()
        factors = None
        if self._factors is not None and other._factors is not None:
            factors = self._factors + other._factors
        design = {'modes': self._design.get('modes', 1) + other._design.get('modes', 1)}
        return ImpulseTrain(times, amplitudes, factors=factors,
                            name=f'{self._name}*{other._name}', design=design)


# --------------------------------------------------------------------------------------------
# ZV and ZVD^k.

def zv(*, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the zero-vibration shaper (Singer and Seering 1990): two impulses, tau_d long.

    Parameters
    ----------
    zeta : float
        Damping ratio, 0 <= zeta < 1.
    omega_n : float
        Natural frequency in rad/s.

    """
    return zvd(0, zeta=zeta, omega_n=omega_n)


def zvd(k: int = 1, *, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the ZVD^k shaper: the ZV shaper raised to the power k + 1.

    k = 0, 1, 2, 3 give ZV, ZVD, ZVDD, ZVDDD: k + 2 impulses over (k + 1) tau_d seconds,
    tau_d = pi / (omega_n sqrt(1 - zeta^2)).
    """
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 0:
        raise ValueError(f'k={k!r} must be an integer >= 0 (0 ZV, 1 ZVD, 2 ZVDD, ...)')
    zeta = _check_zeta(zeta)
    omega_n = _check_omega_n(omega_n)
    names = {0: 'zv', 1: 'zvd', 2: 'zvdd', 3: 'zvddd'}
    factor = ZVFactor(omega_n, zeta)
    return ImpulseTrain.from_factors(
        [factor] * (int(k) + 1), name=names.get(int(k), f'zvd{int(k)}'),
        design={'zeta': zeta, 'omega_n': omega_n, 'k': int(k)})


# --------------------------------------------------------------------------------------------
# Extra-insensitive shapers (Singhose et al. 1994, 1997): damped curve fits.

# One-hump EI, T = one damped period. Rows: (c0, c1, c2) for c0 + c1 z + c2 z^2, with every
# coefficient itself (constant, per-unit-V) -> value = a + b V.
_EI1_A1 = ((0.24968, 0.24961), (0.80008, 1.23328), (0.49599, 3.17316))
_EI1_A3 = ((0.25149, 0.21474), (-0.83249, 1.41498), (0.85181, -4.90094))
# t2 / T: powers z^0..z^3, each coefficient (V, V^2) except the constant 0.4999.
_EI1_T2 = ((0.4999, 0.0, 0.0), (0.0, 0.46159, 8.57843), (0.0, 4.26169, -108.644),
           (0.0, 1.75601, 336.989))

# Two- and three-hump EI at V = 5 %: rows c0..c3 of c0 + c1 z + c2 z^2 + c3 z^3. Times are in
# undamped periods 2 pi / wn; t1 = 0 is implicit.
_EI2_TIMES = ((0.49890, 0.16270, -0.54262, 6.16180),
              (0.99748, 0.18382, -1.58270, 8.17120),
              (1.49920, -0.09297, -0.28338, 1.85710))
_EI2_AMPLITUDES = ((0.16054, 0.76699, 2.26560, -1.22750),
                   (0.33911, 0.45081, -2.58080, 1.73650),
                   (0.34089, -0.61533, -0.68765, 0.42261),
                   (0.15997, -0.60246, 1.00280, -0.93145))
_EI3_TIMES = ((0.49974, 0.23834, 0.44559, 12.4720),
              (0.99849, 0.29808, -2.36460, 23.3990),
              (1.49870, 0.10306, -2.01390, 17.0320),
              (1.99960, -0.28231, 0.61536, 5.40450))
_EI3_AMPLITUDES = ((0.11275, 0.76632, 3.29160, -1.44380),
                   (0.23698, 0.61164, -2.57850, 4.85220),
                   (0.30008, -0.19062, -2.14560, 0.13744),
                   (0.23775, -0.73297, 0.46885, -2.08650),
                   (0.11244, -0.45439, 0.96382, -1.46000))

# Largest damping the EI fits are used at (as Klipper does).
EI_MAX_ZETA = {1: 0.4, 2: 0.3, 3: 0.2}
# One-hump EI: the fit was made for tolerances up to 20 %.
EI_MAX_VTOL = 0.2


def _poly(coefficients, x):
    return sum(c * x ** i for i, c in enumerate(coefficients))


def ei(vtol: float = 0.05, *, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the one-hump extra-insensitive shaper (three impulses, one damped period long).

    Singhose, Porter, Tuttle and Singer 1997 damped curve fit; at zeta = 0 it is the exact
    closed form ``A = [(1+V)/4, (1-V)/2, (1+V)/4]``, ``t = [0, T/2, T]``. The residual
    vibration peaks at about ``vtol`` at the nominal frequency.
    """
    zeta = _check_zeta(zeta, EI_MAX_ZETA[1])
    omega_n = _check_omega_n(omega_n)
    vtol = _check_vtol(vtol)
    if vtol > EI_MAX_VTOL:
        raise ValueError(f'vtol={vtol:g} is above {EI_MAX_VTOL:g}, the largest tolerance '
                         'the EI design fit covers')
    period = 2.0 * math.pi / (omega_n * math.sqrt(1.0 - zeta * zeta))
    if zeta == 0.0:
        # The closed form is exact undamped; the fit is only close to it (V(1) = 0.0488 at 5 %).
        a1 = a3 = (1.0 + vtol) / 4.0
        t2 = 0.5
    else:
        a1 = _poly([a + b * vtol for a, b in _EI1_A1], zeta)
        a3 = _poly([a + b * vtol for a, b in _EI1_A3], zeta)
        t2 = _poly([c + v1 * vtol + v2 * vtol * vtol for c, v1, v2 in _EI1_T2], zeta)
    if not 0.0 < t2 < 1.0:
        raise ValueError(f'the EI fit breaks down at zeta={zeta:g}, vtol={vtol:g} (its middle '
                         'impulse leaves the shaper); lower vtol or zeta')
    return ImpulseTrain([0.0, t2 * period, period], [a1, 1.0 - a1 - a3, a3], name='ei',
                        design={'zeta': zeta, 'omega_n': omega_n, 'vtol': vtol})


def _multi_hump_ei(humps, time_rows, amplitude_rows, zeta, omega_n):
    zeta = _check_zeta(zeta, EI_MAX_ZETA[humps])
    omega_n = _check_omega_n(omega_n)
    period = 2.0 * math.pi / omega_n
    times = [0.0] + [_poly(row, zeta) * period for row in time_rows]
    amplitudes = np.array([_poly(row, zeta) for row in amplitude_rows])
    return ImpulseTrain(times, amplitudes / amplitudes.sum(), name=f'ei{humps}',
                        design={'zeta': zeta, 'omega_n': omega_n, 'vtol': 0.05})


def ei2(*, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the two-hump EI shaper at V = 5 % (Singhose 1997 damped fit), zeta <= 0.3.

    Four impulses over 1.5 undamped periods.
    """
    return _multi_hump_ei(2, _EI2_TIMES, _EI2_AMPLITUDES, zeta, omega_n)


def ei3(*, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the three-hump EI shaper at V = 5 % (Singhose 1997 damped fit), zeta <= 0.2.

    Five impulses over 2 undamped periods.
    """
    return _multi_hump_ei(3, _EI3_TIMES, _EI3_AMPLITUDES, zeta, omega_n)


# --------------------------------------------------------------------------------------------
# PEI-IS: design of the perturbations.

class PEIParameters(NamedTuple):
    """
    Impulse-time perturbations of a PEI shaper.

    Attributes
    ----------
    eps : float
        Perturbation of the inner factors F1, F2 (delays tau_d (1 -+ eps)).
    delta : float or None
        Perturbation of the outer factors F3, F4 of the three-hump shaper, else None.

    """

    eps: float
    delta: Optional[float] = None


# Table 1 of the paper: e = p . phi(z, V), phi = [1, z, V, z^2, zV, V^2, z^3, z^2V, zV^2, V^3].
_PEI2_P = (0.1138, 0.2118, 6.759, 0.05636, 8.133, -110.6, 1.785, 17.35, -51.90, 840.6)
_PEI3_P = (0.1108, -0.02680, 4.543, 2.720, 16.78, -71.60, -8.383, -70.97, -217.3, 518.1)
_PEI3_Q = (0.1793, 1.362, 10.44, -11.13, -39.53, -192.0, 44.26, 334.1, 647.2, 1566.0)
# Regions (zeta range, vtol range) the paper's formulas were made for.
PEI_FIT_REGION = {1: ((0.0, 0.3), (0.0, 0.15)), 2: ((0.0, 0.1), (0.01, 0.05)),
                  3: ((0.0, 0.1), (0.01, 0.05))}
# Eq. 14's safety factor: keeps the true peak at or below vtol over its region.
_EQ14_GAIN = 0.9981


def _phi(zeta, vtol):
    z, v = zeta, vtol
    return (1.0, z, v, z * z, z * v, v * v, z ** 3, z * z * v, z * v * v, v ** 3)


def _dot(p, phi):
    return sum(a * b for a, b in zip(p, phi))


def _fit(humps, zeta, vtol):
    if humps == 1:
        _, a2 = _zv_amplitudes(zeta)
        sigma = math.pi * a2 / math.sqrt(1.0 - zeta * zeta)
        return PEIParameters(_EQ14_GAIN * math.sqrt(vtol) / sigma)
    phi = _phi(zeta, vtol)
    if humps == 2:
        return PEIParameters(_dot(_PEI2_P, phi))
    return PEIParameters(_dot(_PEI3_P, phi), _dot(_PEI3_Q, phi))


class _ProductPRV:
    """
    Residual vibration of a product of ZV factors in normalized frequency wr = w / wn.

    Each factor with delay c tau_d contributes |A1 exp(-a) + A2 exp(j b)|, a = zeta wr c pi / s,
    b = wr c pi (s = sqrt(1 - zeta^2)); the PRV is their product. A factor depends on wr only
    through c wr, which gives the derivatives with respect to the delay scales c for free.

    A factor's squared magnitude is computed as ``(e - A2)^2 + 4 e A2 cos^2(b / 2)``
    (``e = A1 exp(-a)``), a sum of two non-negative terms. The textbook form
    ``e^2 + A2^2 + 2 e A2 cos b`` subtracts numbers of order 1 to get a value of order
    ``eps^2`` near the factor's notch: with perturbations of 1e-6 its slope was rounding noise
    (off by ~100 in d log V / d wr), and numpy's vector math and the scalar math disagreed on
    its sign, so a hump's maximum looked bracketed on the grid and not to the root finder
    (scipy's "f(a) and f(b) must have different signs", numpy/scipy dependent).
    """

    # Grid points per hump interval for locating local maxima before refining them.
    GRID = 32

    def __init__(self, zeta, scales):
        self.a1, self.a2 = _zv_amplitudes(zeta)
        s = math.sqrt(1.0 - zeta * zeta)
        self.scales = tuple(scales)
        # Per factor: decay rate and phase rate per unit of wr.
        self.rates = [(zeta * math.pi * c / s, math.pi * c) for c in scales]
        self.ra = np.array([r[0] for r in self.rates])[:, None]
        self.rb = np.array([r[1] for r in self.rates])[:, None]

    def value(self, wr):
        """Return V at one normalized frequency (scalar math: the solvers call it often)."""
        prod = 1.0
        a1, a2 = self.a1, self.a2
        for ra, rb in self.rates:
            e = a1 * math.exp(-ra * wr)
            ch = math.cos(0.5 * rb * wr)
            prod *= (e - a2) * (e - a2) + 4.0 * e * a2 * ch * ch
        return math.sqrt(prod)

    def factor_dlogs(self, wr):
        """Return d log V_k / d wr of every factor k at one normalized frequency."""
        a1, a2 = self.a1, self.a2
        out = []
        for ra, rb in self.rates:
            e = a1 * math.exp(-ra * wr)
            h = 0.5 * rb * wr
            ch, sh = math.cos(h), math.sin(h)
            sq = (e - a2) * (e - a2) + 4.0 * e * a2 * ch * ch
            dsq = -2.0 * ra * e * (e - a2) - 4.0 * a2 * e * ch * (ra * ch + rb * sh)
            out.append(0.5 * dsq / max(sq, 1e-300))
        return out

    def dlog(self, wr):
        """Return d log V / d wr at one normalized frequency."""
        return sum(self.factor_dlogs(wr))

    def scale_gradient(self, wr):
        """Return d log V / d c_k at fixed wr for every factor's delay scale c_k."""
        return [wr / c * d for c, d in zip(self.scales, self.factor_dlogs(wr))]

    def _grid(self, wr):
        """Return V and d log V / d wr on an array of normalized frequencies (as above)."""
        a2 = self.a2
        e = self.a1 * np.exp(-self.ra * wr)
        h = 0.5 * self.rb * wr
        ch, sh = np.cos(h), np.sin(h)
        sq = (e - a2) * (e - a2) + 4.0 * e * a2 * ch * ch
        dsq = -2.0 * self.ra * e * (e - a2) - 4.0 * a2 * e * ch * (self.ra * ch + self.rb * sh)
        return np.sqrt(np.prod(sq, axis=0)), np.sum(0.5 * dsq / np.maximum(sq, 1e-300), axis=0)

    def _refine(self, lo, hi):
        """
        Return the maximum of V on the grid cell [lo, hi] where the grid slope changes sign.

        The bracket is checked with the function the root finder evaluates (scalar math):
        next to a maximum the slope is a near-zero difference of large per-factor slopes, and
        the grid's vector math can round it to the other sign. Where the scalar slope does not
        change sign, V is monotonic on the cell (to rounding) and its maximum is an end.
        """
        slope_lo, slope_hi = self.dlog(lo), self.dlog(hi)
        if slope_lo > 0.0 > slope_hi:
            return optimize.brentq(self.dlog, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
        return lo if self.value(lo) >= self.value(hi) else hi

    def peaks(self, notches):
        """
        Global peak (value, wr) of V on each interval between neighbouring ``notches``.

        A hump can hold more than one local maximum (wide outer humps do), so every local
        maximum found on a grid is refined (root of d log V / d wr) and the largest is kept.
        """
        n = self.GRID
        lo = np.asarray(notches[:-1])[:, None]
        hi = np.asarray(notches[1:])[:, None]
        w = lo + (hi - lo) * (np.arange(1, n) / n)
        values, slopes = self._grid(w.ravel())
        values = values.reshape(w.shape)
        slopes = slopes.reshape(w.shape)
        result = []
        for wi, vi, gi in zip(w, values, slopes):
            i = int(np.argmax(vi))
            best = (float(vi[i]), float(wi[i]))
            rising = (gi[:-1] > 0.0) & (gi[1:] <= 0.0)
            # Only maxima that could be the largest are worth refining.
            candidates = rising & (np.maximum(vi[:-1], vi[1:]) >= 0.5 * best[0])
            for i in np.flatnonzero(candidates):
                peak = self._refine(float(wi[i]), float(wi[i + 1]))
                value = self.value(peak)
                if value >= best[0]:
                    best = (value, peak)
            result.append(best)
        return result


def _factor_scales(humps, params):
    """Delay scales c_k (delay = c_k tau_d) of the ZV factors of a PEI shaper."""
    eps, delta = params
    if humps == 1:
        return (1.0 - eps, 1.0 + eps)
    if humps == 2:
        return (1.0, 1.0 - eps, 1.0 + eps)
    return (1.0 - eps, 1.0 + eps, 1.0 - delta, 1.0 + delta)


# d c_k / d (eps, delta) for the scales above.
_SCALE_JACOBIAN = {1: ((-1.0, 1.0),), 2: ((0.0, -1.0, 1.0),),
                   3: ((-1.0, 1.0, 0.0, 0.0), (0.0, 0.0, -1.0, 1.0))}


def _all_humps(humps, zeta, params):
    """Every hump between the outermost notches, low to high frequency: (prv, [(peak, wr)])."""
    scales = _factor_scales(humps, params)
    prv = _ProductPRV(zeta, scales)
    return prv, prv.peaks(sorted({1.0 / c for c in scales}))


def hump_peaks(humps: int, zeta: float, params: PEIParameters) -> Tuple[float, ...]:
    """
    Return the peak residual vibration of every hump of a PEI shaper, low to high frequency.

    One hump: [1/(1+eps), 1/(1-eps)]. Two: [1/(1+eps), 1] and [1, 1/(1-eps)]. Three:
    [1/(1+delta), 1/(1+eps)], [1/(1+eps), 1/(1-eps)] and [1/(1-eps), 1/(1-delta)].
    """
    _, humps_found = _all_humps(_check_humps(humps), _check_zeta(zeta), PEIParameters(*params))
    return tuple(peak for peak, _ in humps_found)


# Upper limit on the perturbations: a factor's delay tau_d (1 - p) must stay well above 0 (the
# factor cancels wn / (1 - p), 20 wn at this limit).
PERTURBATION_MAX = 0.95


# Pairs of humps (0 lower, 1 middle, 2 upper) a three-hump design can set to vtol, in the
# order tried: the paper's conditions first.
_PEI3_BINDINGS = ((1, 2), (0, 2), (0, 1))


def _conditions(humps, zeta, params, binding=(1, 2)):
    """
    Return the design conditions: log peaks, their gradients and the log peak of every hump.

    The log peaks are those the design sets to log vtol, the gradients in (eps[, delta]).

    The paper fixes the upper hump (two humps), the middle and upper humps (three). The lower
    hump is the lower one in the paper's region but not everywhere: with heavy damping it
    rises above its neighbour, and past zeta ~ 0.4 the upper hump cannot reach vtol at all
    before the lower one passes it. Two humps: the larger of both is fixed. Three humps:
    ``binding`` names the pair of humps (from ``_PEI3_BINDINGS``) set to vtol.
    """
    prv, found = _all_humps(humps, zeta, params)
    if humps == 1:
        chosen = [found[0]]
    elif humps == 2:
        chosen = [max(found)]
    else:
        chosen = [found[binding[0]], found[binding[1]]]
    logs, grads = [], []
    for peak, wr in chosen:
        dc = prv.scale_gradient(wr)
        logs.append(math.log(peak))
        grads.append([sum(j * d for j, d in zip(row, dc)) for row in _SCALE_JACOBIAN[humps]])
    return logs, grads, [math.log(peak) for peak, _ in found]


def _solve_scalar(humps, zeta, vtol, start):
    """
    Find eps in (0, PERTURBATION_MAX) with the constrained peak == vtol, or None.

    Safeguarded Newton with the analytic derivative; the peak grows monotonically with eps.
    """
    target = math.log(vtol)

    def residual(eps):
        logs, grads, _ = _conditions(humps, zeta, PEIParameters(eps))
        return logs[0] - target, grads[0][0]

    lo, hi = 0.0, PERTURBATION_MAX
    f_hi, _ = residual(hi)
    if f_hi < 0.0:
        return None
    eps = min(max(start, 1e-6), hi * 0.999)
    for _ in range(100):
        f, df = residual(eps)
        if abs(f) < 1e-12:
            return eps
        if f > 0.0:
            hi = eps
        else:
            lo = eps
        step = eps - f / df if df > 0.0 else None
        eps = step if step is not None and lo < step < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-15:
            return eps
    return eps


def _newton_pei3(zeta, vtol, start, binding):
    """Damped Newton on the two log-peak conditions in (eps, delta); None if it fails."""
    target = math.log(vtol)

    def residual(x):
        logs, grads, all_logs = _conditions(3, zeta, PEIParameters(x[0], x[1]), binding)
        return np.array(logs) - target, np.array(grads), all_logs

    x = np.array(start, dtype=float)
    if not 0.0 < x[0] < x[1] < PERTURBATION_MAX:
        return None
    f, jac, all_logs = residual(x)
    for _ in range(60):
        if np.max(np.abs(f)) < 1e-12:
            break
        try:
            step = np.linalg.solve(jac, -f)
        except np.linalg.LinAlgError:
            return None
        t = 1.0
        while True:
            xn = x + t * step
            if 0.0 < xn[0] < xn[1] < PERTURBATION_MAX:
                fn, jn, ln = residual(xn)
                if np.max(np.abs(fn)) < np.max(np.abs(f)):
                    break
            t *= 0.5
            if t < 1e-6:
                return None
        x, f, jac, all_logs = xn, fn, jn, ln
    if np.max(np.abs(f)) > 1e-9 or max(all_logs) > target + 1e-9:
        return None
    return x


def _solve_pei3(zeta, vtol, start):
    """Solve for the first pair of binding humps whose design keeps every hump <= vtol."""
    for binding in _PEI3_BINDINGS:
        x = _newton_pei3(zeta, vtol, start, binding)
        if x is not None:
            return x
    return None


def _pei3_start(zeta, vtol):
    """Start for the three-hump solver: the fit, clamped into its region and rescaled."""
    (_, zmax), (vmin, vmax) = PEI_FIT_REGION[3]
    z, v = min(zeta, zmax), min(max(vtol, vmin), vmax)
    eps, delta = _fit(3, z, v)
    # Outside the region both perturbations grow roughly like sqrt(vtol) / A2 (Theorem 1).
    scale = math.sqrt(vtol / v) * _zv_amplitudes(z)[1] / _zv_amplitudes(zeta)[1]
    delta = min(delta * scale, 0.9 * PERTURBATION_MAX)
    return min(eps * scale, 0.6 * delta), delta


def _pei3_exact(zeta, vtol):
    x = _solve_pei3(zeta, vtol, _pei3_start(zeta, vtol))
    if x is None:
        limit = _pei_limit(3, zeta)
        if limit is None or vtol > limit:
            # Beyond the limit no design exists: skip the slow continuation.
            return None
        # Continuation from the middle of the fit region towards (zeta, vtol).
        z0, v0 = 0.05, 0.03
        x = _solve_pei3(z0, v0, _fit(3, z0, v0))
        for t in np.linspace(0.0, 1.0, 17)[1:]:
            if x is None:
                return None
            z = z0 + t * (zeta - z0)
            v = math.exp(math.log(v0) + t * (math.log(vtol) - math.log(v0)))
            x = _solve_pei3(z, v, x)
    return None if x is None else PEIParameters(float(x[0]), float(x[1]))


def _solve_exact(humps, zeta, vtol):
    if humps == 3:
        return _pei3_exact(zeta, vtol)
    start = _fit(humps, min(zeta, 0.1 if humps == 2 else 0.3), vtol).eps
    eps = _solve_scalar(humps, zeta, vtol, start)
    return None if eps is None else PEIParameters(eps)


@functools.lru_cache(maxsize=512)
def _pei_limit(humps, zeta):
    """
    Largest vtol an exact design reaches at ``zeta``, or None if none is found.

    The hump peaks grow with the perturbations, so the limit is the design whose outer
    perturbation is PERTURBATION_MAX: for three humps, the eps at delta = PERTURBATION_MAX
    that makes the binding humps equal.
    """
    if humps < 3:
        logs, _, _ = _conditions(humps, zeta, PEIParameters(PERTURBATION_MAX))
        return math.exp(logs[0])
    limits = []
    for binding in _PEI3_BINDINGS:
        def imbalance(eps):
            logs, _, _ = _conditions(3, zeta, PEIParameters(eps, PERTURBATION_MAX), binding)
            return logs[0] - logs[1]

        lo, hi = 1e-6, PERTURBATION_MAX * (1.0 - 1e-6)
        if (imbalance(lo) < 0.0) != (imbalance(hi) < 0.0):
            eps = optimize.brentq(imbalance, lo, hi, xtol=1e-9)
            _, _, all_logs = _conditions(3, zeta, PEIParameters(eps, PERTURBATION_MAX))
            third = all_logs[3 - sum(binding)]
            if third <= max(all_logs[i] for i in binding) + 1e-9:
                limits.append(math.exp(max(all_logs)))
    return max(limits, default=None)


def _in_region(humps, zeta, vtol):
    (zlo, zhi), (vlo, vhi) = PEI_FIT_REGION[humps]
    return zlo <= zeta <= zhi and vlo <= vtol <= vhi


def pei_parameters(zeta: float, vtol: float = 0.05, humps: int = 1,
                   method: str = 'exact') -> PEIParameters:
    """
    Design the impulse-time perturbations of a PEI shaper.

    Parameters
    ----------
    zeta : float
        Damping ratio of the mode, 0 <= zeta < 1.
    vtol : float
        Tolerable residual vibration (fraction, 0 < vtol < 1): the height of the humps.
    humps : {1, 2, 3}
        Number of humps of the sensitivity curve (PEI-IS1, PEI-IS2, PEI-IS3).
    method : {'exact', 'fit'}
        ``'fit'``: the paper's formulas (eq. 14 for one hump, Table 1 for two and three),
        only on the regions they were made for (``PEI_FIT_REGION``). ``'exact'``: the
        constrained hump peaks solved to equal ``vtol`` (relative error < 1e-6); works wherever
        such a design exists with perturbations below ``PERTURBATION_MAX``.

    Returns
    -------
    PEIParameters
        ``eps`` (and ``delta`` for three humps).

    Raises
    ------
    ValueError
        For arguments out of range, a fit asked for outside its region, or a tolerance above
        the largest one an exact design reaches (the message names that limit).

    """
    zeta = _check_zeta(zeta)
    vtol = _check_vtol(vtol)
    humps = _check_humps(humps)
    method = _check_method(method)
    if method == 'fit':
        if not _in_region(humps, zeta, vtol):
            (zlo, zhi), (vlo, vhi) = PEI_FIT_REGION[humps]
            raise ValueError(
                f"the paper's {humps}-hump PEI fit is only valid for zeta in [{zlo:g}, "
                f'{zhi:g}] and vtol in [{vlo:g}, {vhi:g}] (got zeta={zeta:g}, vtol={vtol:g}); '
                "use the exact design (method='exact': the node's design parameter exact, "
                "the tools' --design exact)")
        return _fit(humps, zeta, vtol)
    params = _solve_exact(humps, zeta, vtol)
    if params is None:
        limit = _pei_limit(humps, zeta)
        if limit is None or limit >= vtol:
            raise ValueError(f'the exact {humps}-hump PEI design did not converge at '
                             f'zeta={zeta:g}, vtol={vtol:g}; try another vtol, or the '
                             "paper's fit (method='fit', --design fit)")
        raise ValueError(
            f'vtol={vtol:g}: {humps}-hump PEI has no solution above vtol={limit:.3g} at '
            f'zeta={zeta:g} (its perturbation would pass {PERTURBATION_MAX:g}); lower vtol '
            'or use fewer humps')
    return params


def pei(humps: int = 1, vtol: float = 0.05, method: str = 'exact', *,
        zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return a perturbation-based extra-insensitive shaper (PEI-IS1, -IS2 or -IS3).

    PEI-IS1 is ``F1 F2`` (4 impulses, 2 tau_d), PEI-IS2 ``F0 F1 F2`` (8 impulses, 3 tau_d),
    PEI-IS3 ``F1 F2 F3 F4`` (16 impulses, 4 tau_d), with ``F0`` the ZV factor of the mode and
    ``F1, F2`` (``F3, F4``) ZV factors whose delays are ``tau_d (1 -+ eps)`` (``delta``).
    See :func:`pei_parameters` for ``vtol`` and ``method``.
    """
    omega_n = _check_omega_n(omega_n)
    params = pei_parameters(zeta, vtol, humps, method)
    return _pei_train(int(humps), params, float(zeta), omega_n, {'vtol': float(vtol)})


def _pei_train(humps, params, zeta, omega_n, extra):
    factors = [ZVFactor(omega_n / c, zeta) for c in _factor_scales(humps, params)]
    design = dict(extra, zeta=zeta, omega_n=omega_n, humps=humps, eps=params.eps)
    if params.delta is not None:
        design['delta'] = params.delta
    return ImpulseTrain.from_factors(factors, name=f'pei{humps}', design=design)


def pei_from_perturbations(humps: int, eps: float, delta: Optional[float] = None, *,
                           zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the PEI shaper with given perturbations (no design: e.g. to plot several eps).

    ``eps`` (and ``delta`` for three humps, ``0 <= eps < delta < 1``) perturb the factor
    delays to ``tau_d (1 -+ eps)``; ``eps = 0`` gives ZVD (one hump) or ZVDD (two humps).
    """
    humps = _check_humps(humps)
    zeta = _check_zeta(zeta)
    omega_n = _check_omega_n(omega_n)
    eps = _real('eps', eps)
    if humps == 3:
        delta = _real('delta', delta if delta is not None else float('nan'))
        if not 0.0 <= eps < delta < 1.0:
            raise ValueError(f'eps={eps:g}, delta={delta:g}: need 0 <= eps < delta < 1')
    else:
        if not 0.0 <= eps < 1.0:
            raise ValueError(f'eps={eps:g} must be in [0, 1)')
        delta = None
    return _pei_train(humps, PEIParameters(eps, delta), zeta, omega_n, {})


# --------------------------------------------------------------------------------------------
# The registry: one row per shaper, read by make_shaper, the node's parameters, the CLI, the
# demo and the docs. A new shaper is a design function (above) and a row (below).

# Keyword arguments a design function may take; a row's ``uses`` names those it takes.
DESIGN_ARGUMENTS = ('zeta', 'omega_n', 'vtol', 'humps', 'method')
# Hump counts a shaper with a ``humps`` argument can be designed for.
HUMP_COUNTS = (1, 2, 3)

FitRegion = Tuple[Tuple[float, float], Tuple[float, float]]


class ShaperKind(NamedTuple):
    """
    One registered shaper: its name, how it is designed, which design values it reads.

    Attributes
    ----------
    name : str
        The value of the ``shaper`` parameter (``--shaper`` of the CLIs).
    label : str
        Display name; ``{humps}`` is replaced by the hump count (``'PEI-IS{humps}'``).
    design : callable
        The design function, called with the keyword arguments named by ``uses``; returns
        an :class:`ImpulseTrain` or raises ValueError saying why it cannot.
    uses : tuple of str
        The design arguments (of ``DESIGN_ARGUMENTS``) the shaper reads; the others are ignored.
    humps : int or None
        Humps of its sensitivity curve (0: no shaping); None when set by the ``humps`` argument.
    family : str
        Shapers of one family differ by their hump count (``'zvd'``: ZVD, ZVDD, ZVDDD); the
        comparisons set one shaper of each family side by side.
    summary : str
        One line for parameter descriptions, ``--help`` and the docs.
    fit_region : mapping or None
        For shapers made of curve fits: hump count -> ((zeta min, max), (vtol min, max)), the
        region the fits were made for; None for closed-form designs.

    """

    name: str
    label: str
    design: Callable[..., ImpulseTrain]
    uses: Tuple[str, ...]
    humps: Optional[int]
    family: str
    summary: str
    fit_region: Optional[Mapping[int, FitRegion]] = None

    def hump_count(self, humps: int = 1) -> int:
        """Return the humps of the shaper designed with the ``humps`` argument."""
        return int(humps) if self.humps is None else self.humps

    def label_for(self, humps: int = 1) -> str:
        """Return the display name of the shaper designed with the ``humps`` argument."""
        return self.label.format(humps=self.hump_count(humps))

    def train_name(self, humps: int = 1) -> str:
        """Return the ``ImpulseTrain.name`` of its designs (``'pei2'``, ``'zvd'``...)."""
        return self.name if self.humps is not None else f'{self.name}{int(humps)}'


def _identity(**_) -> ImpulseTrain:
    return ImpulseTrain.identity()


SHAPERS = (
    ShaperKind('pei', 'PEI-IS{humps}', pei, ('zeta', 'omega_n', 'vtol', 'humps', 'method'),
               None, 'pei', 'PEI-IS, robust: humps of height vtol, designed exact or fit',
               PEI_FIT_REGION),
    ShaperKind('zv', 'ZV', zv, ('zeta', 'omega_n'), 1, 'zv', 'zero vibration, shortest'),
    ShaperKind('zvd', 'ZVD', functools.partial(zvd, 1), ('zeta', 'omega_n'), 1, 'zvd',
               'zero vibration and derivative'),
    ShaperKind('zvdd', 'ZVDD', functools.partial(zvd, 2), ('zeta', 'omega_n'), 2, 'zvd',
               'ZV cubed'),
    ShaperKind('zvddd', 'ZVDDD', functools.partial(zvd, 3), ('zeta', 'omega_n'), 3, 'zvd',
               'ZV to the fourth'),
    ShaperKind('ei', 'EI', ei, ('zeta', 'omega_n', 'vtol'), 1, 'ei',
               'extra insensitive, one hump of height vtol',
               {1: ((0.0, EI_MAX_ZETA[1]), (0.0, EI_MAX_VTOL))}),
    ShaperKind('ei2', '2H-EI', ei2, ('zeta', 'omega_n'), 2, 'ei',
               'two-hump EI, humps of 5 %', {2: ((0.0, EI_MAX_ZETA[2]), (0.05, 0.05))}),
    ShaperKind('ei3', '3H-EI', ei3, ('zeta', 'omega_n'), 3, 'ei',
               'three-hump EI, humps of 5 %', {3: ((0.0, EI_MAX_ZETA[3]), (0.05, 0.05))}),
    ShaperKind('none', 'no shaping', _identity, (), 0, 'none', 'the identity: no shaping'),
)

SHAPER_NAMES = tuple(kind.name for kind in SHAPERS)
_KINDS = {kind.name: kind for kind in SHAPERS}


def shaper_kind(shaper: str) -> ShaperKind:
    """Return the registry row of ``shaper``; raise ValueError naming the choices."""
    kind = _KINDS.get(shaper) if isinstance(shaper, str) else None
    if kind is None:
        raise ValueError(f'shaper={shaper!r} is not one of: {", ".join(SHAPER_NAMES)}')
    return kind


def shaper_family(family: str, humps: int) -> Optional[ShaperKind]:
    """Return the shaper of ``family`` with ``humps`` humps (a ``humps``-argument one fits any)."""
    for kind in SHAPERS:
        if kind.family == family and kind.humps in (None, humps):
            return kind
    return None


def shaper_label(train_name: str) -> str:
    """Return the display name of a train by its name: 'PEI-IS2', 'ZVDD', '2H-EI'..."""
    for kind in SHAPERS:
        counts = HUMP_COUNTS if kind.humps is None else (kind.humps,)
        for humps in counts:
            if kind.train_name(humps) == train_name:
                return kind.label_for(humps)
    return train_name


def make_shaper(shaper: str, *, zeta: float, omega_n: float, vtol: float = 0.05,
                humps: int = 1, method: str = 'exact') -> ImpulseTrain:
    """
    Build a shaper by name (a row of ``SHAPERS``); arguments it does not use are ignored.

    ``'none'`` is the identity (no shaping); ``humps`` and ``method`` are for ``'pei'``,
    ``vtol`` for ``'pei'`` and ``'ei'`` (``'ei2'`` and ``'ei3'`` are fixed at 5 %).
    """
    kind = shaper_kind(shaper)
    given = {'zeta': zeta, 'omega_n': omega_n, 'vtol': vtol, 'humps': humps, 'method': method}
    return kind.design(**{name: given[name] for name in kind.uses})
