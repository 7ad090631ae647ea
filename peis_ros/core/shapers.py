"""
Input shaper design: ZV, MZV, ZVD^k, EI (one to three humps), SI, auto and the PEI-IS family.

Imports numpy, scipy, and threadpoolctl through :mod:`peis_ros.core.si` (SI and auto); no ROS.
Every shaper is an :class:`ImpulseTrain`: impulse times in seconds (starting at 0, strictly
increasing) and amplitudes summing to 1, for a second-order mode
``G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2)`` with natural frequency ``omega_n`` (rad/s) and
damping ratio ``zeta``.

The perturbation-based extra-insensitive shapers (PEI-IS) follow K.-H. Rew, C.-W. Ha and
K.-S. Kim, "An impulse-time perturbation approach for enhancing the robustness of
extra-insensitive input shapers", Automatica 49 (2013): products of two-impulse ZV factors whose
delays are perturbed by ``eps`` (and ``delta`` for three humps). ``method='fit'`` uses the
paper's design formulas (eq. 14, Table 1); ``method='exact'`` solves the paper's hump conditions
numerically so the constrained hump peaks equal ``vtol``.

This is the public module: ZV, MZV, ZVD^k and the EI fits are here, the exact EI designs in
:mod:`peis_ros.core.ei_exact`, SI and auto in :mod:`peis_ros.core.si` and
:mod:`peis_ros.core.auto`, the impulse train in :mod:`peis_ros.core.impulse_train`, the PEI
design in :mod:`peis_ros.core.pei` (both
re-exported), and the registry :data:`SHAPERS` of every shaper the node and the tools offer.
"""

import functools
import math
import numbers
from typing import Callable, Mapping, NamedTuple, Optional, Tuple

import numpy as np
from peis_ros.core import auto, ei_exact, negative
from peis_ros.core.checks import check_method, check_omega_n, check_vtol, check_zeta
from peis_ros.core.checks import DESIGN_METHODS
from peis_ros.core.impulse_train import ImpulseTrain, ZVFactor
# The PEI design (peis_ros.core.pei), re-exported: peis_ros.core.shapers is the public module.
from peis_ros.core.pei import hump_peaks, pei, PEI_FIT_REGION, pei_from_perturbations
from peis_ros.core.pei import pei_parameters, PEIParameters, PERTURBATION_MAX

__all__ = [
    'ImpulseTrain', 'ZVFactor', 'PEIParameters', 'SHAPER_NAMES', 'DESIGN_METHODS',
    'zv', 'zvd', 'ei', 'ei2', 'ei3', 'pei', 'pei_parameters', 'pei_from_perturbations',
    'hump_peaks', 'make_shaper', 'ShaperKind', 'SHAPERS', 'shaper_kind', 'shaper_family',
    'shaper_label', 'DESIGN_ARGUMENTS', 'HUMP_COUNTS', 'PEI_FIT_REGION', 'PERTURBATION_MAX',
    'EI_MAX_ZETA', 'EI_MAX_VTOL', 'DEFAULT_UNCERTAINTY', 'AUTO_CANDIDATES', 'choose_auto',
    'AUTO_NEGATIVE_CANDIDATES', 'mzv', 'custom', 'CUSTOM_TIME_UNITS', 'TIME_SCALED',
    'scales_with_omega_n', 'retimed',
]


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
    zeta = check_zeta(zeta)
    omega_n = check_omega_n(omega_n)
    names = {0: 'zv', 1: 'zvd', 2: 'zvdd', 3: 'zvddd'}
    factor = ZVFactor(omega_n, zeta)
    return ImpulseTrain.from_factors(
        [factor] * (int(k) + 1), name=names.get(int(k), f'zvd{int(k)}'),
        design={'zeta': zeta, 'omega_n': omega_n, 'k': int(k)})


def mzv(*, zeta: float, omega_n: float) -> ImpulseTrain:
    """
    Return the MZV shaper: three impulses 3/8 of a damped period apart (Klipper's ``mzv``).

    The shaper Klipper (``klippy/extras/shaper_defs.py``), RepRapFirmware (``M593 P"mzv"``) and
    Marlin (``ftMotionShaper_MZV``) offer: impulses at ``t = [0, 3/8, 3/4] T_d``,
    ``T_d = 2 pi / (omega_n sqrt(1 - zeta^2))``, amplitudes proportional to
    ``[a, (sqrt 2 - 1) K, a K^2]`` with ``a = 1 - 1/sqrt 2`` and
    ``K = exp(-0.75 pi zeta / sqrt(1 - zeta^2))`` (the decay over one 3/8-period step), so that
    V = 0 exactly at omega_n for any damping; undamped it also has a notch at 5/3 omega_n. It
    is 3/4 of a damped period long, shorter than ZVD (one period) and more robust than ZV.

    Parameters
    ----------
    zeta : float
        Damping ratio, 0 <= zeta < 1.
    omega_n : float
        Natural frequency in rad/s.

    """
    zeta = check_zeta(zeta)
    omega_n = check_omega_n(omega_n)
    damped = math.sqrt(1.0 - zeta * zeta)
    period = 2.0 * math.pi / (omega_n * damped)
    k = math.exp(-0.75 * math.pi * zeta / damped)
    a = 1.0 - 1.0 / math.sqrt(2.0)
    weights = np.array([a, (math.sqrt(2.0) - 1.0) * k, a * k * k])
    return ImpulseTrain(np.array([0.0, 0.375, 0.75]) * period, weights / weights.sum(),
                        name='mzv', design={'zeta': zeta, 'omega_n': omega_n})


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


def ei(vtol: float = 0.05, method: str = 'exact', *, zeta: float,
       omega_n: float) -> ImpulseTrain:
    """
    Return the one-hump extra-insensitive shaper (three impulses, about one period long).

    ``method='exact'`` (default): amplitudes and times solved so that V = 0 at both notches
    and the hump peak, at omega_n, equals ``vtol`` (:mod:`peis_ros.core.ei_exact`), zeta <= 0.5.
    ``method='fit'``: the Singhose, Porter, Tuttle and Singer 1997 damped curve fit (the
    numbers Klipper uses), zeta <= 0.4, vtol <= 0.2; at zeta = 0 the exact closed form
    ``A = [(1+V)/4, (1-V)/2, (1+V)/4]``, ``t = [0, T/2, T]``. The fit's hump is only close to
    ``vtol`` (4.9 % at zeta 0.1 for 5 %, 10.3 % at zeta 0.1 for 10 %).
    """
    if check_method(method) == 'exact':
        return _ei_exact(1, vtol, zeta, omega_n)
    zeta = check_zeta(zeta, EI_MAX_ZETA[1])
    omega_n = check_omega_n(omega_n)
    vtol = check_vtol(vtol)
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
                        design={'zeta': zeta, 'omega_n': omega_n, 'vtol': vtol,
                                'method': 'fit'})


def _ei_exact(humps, vtol, zeta, omega_n):
    """Exact EI-family train: the dimensionless design scaled to omega_n (s)."""
    zeta = check_zeta(zeta, ei_exact.EI_MAX_ZETA_EXACT)
    omega_n = check_omega_n(omega_n)
    vtol = check_vtol(vtol)
    if vtol < ei_exact.EI_MIN_VTOL:
        raise ValueError(f'vtol={vtol:g} is below {ei_exact.EI_MIN_VTOL:g}, the smallest '
                         'tolerance the exact EI designs are solved for')
    solved = ei_exact.design_ei(humps, zeta, vtol)
    member = ei_exact.EI_FAMILY[humps]
    design = {'zeta': zeta, 'omega_n': omega_n, 'vtol': vtol, 'method': 'exact'}
    if humps > 1:
        design['humps'] = humps
    return ImpulseTrain(solved.times / omega_n, solved.amplitudes / solved.amplitudes.sum(),
                        name=member.name, design=design)


def _multi_hump_ei(humps, time_rows, amplitude_rows, vtol, method, zeta, omega_n):
    if check_method(method) == 'exact':
        return _ei_exact(humps, vtol, zeta, omega_n)
    vtol = check_vtol(vtol)
    if vtol != 0.05:
        raise ValueError(f'vtol={vtol:g}: the published {humps}-hump EI fit is for 5 % only; '
                         "use the exact design for other tolerances (method='exact': the "
                         "node's design parameter exact, the tools' --design exact)")
    zeta = check_zeta(zeta, EI_MAX_ZETA[humps])
    omega_n = check_omega_n(omega_n)
    period = 2.0 * math.pi / omega_n
    times = [0.0] + [_poly(row, zeta) * period for row in time_rows]
    amplitudes = np.array([_poly(row, zeta) for row in amplitude_rows])
    return ImpulseTrain(times, amplitudes / amplitudes.sum(), name=f'ei{humps}',
                        design={'zeta': zeta, 'omega_n': omega_n, 'vtol': 0.05,
                                'humps': humps, 'method': 'fit'})


def ei2(vtol: float = 0.05, method: str = 'exact', *, zeta: float,
        omega_n: float) -> ImpulseTrain:
    """
    Return the two-hump EI shaper: four impulses over about 1.5 undamped periods.

    ``method='exact'`` (default): V = 0 at omega_n and at both outer notches, both hump peaks
    equal to ``vtol``, zeta <= 0.5. ``method='fit'``: the Singhose 1997 damped fit at
    V = 5 % (Klipper's numbers), zeta <= 0.3; its humps reach 4.6 % to 5.4 %.
    """
    return _multi_hump_ei(2, _EI2_TIMES, _EI2_AMPLITUDES, vtol, method, zeta, omega_n)


def ei3(vtol: float = 0.05, method: str = 'exact', *, zeta: float,
        omega_n: float) -> ImpulseTrain:
    """
    Return the three-hump EI shaper: five impulses over about 2 undamped periods.

    ``method='exact'`` (default): V = 0 at four notches, the three hump peaks (the middle one
    at omega_n) equal to ``vtol``, zeta <= 0.5. ``method='fit'``: the Singhose 1997 damped fit
    at V = 5 % (Klipper's numbers), zeta <= 0.2; its humps reach up to 5.5 %.
    """
    return _multi_hump_ei(3, _EI3_TIMES, _EI3_AMPLITUDES, vtol, method, zeta, omega_n)


# --------------------------------------------------------------------------------------------
# A custom impulse sequence (RepRapFirmware's M593 P"custom" H... T...).

CUSTOM_TIME_UNITS = ('s', 'periods')


def custom(amplitudes, times, time_unit: str = 's', *, omega_n: float) -> ImpulseTrain:
    """
    Return the user's impulse sequence as a shaper, validated.

    Parameters
    ----------
    amplitudes : sequence of float
        Impulse amplitudes, finite, summing to 1 within 1e-9 (unity DC gain).
    times : sequence of float
        Impulse times, finite, the first 0, strictly increasing; as many as ``amplitudes``.
    time_unit : {'s', 'periods'}
        ``'s'``: seconds; ``'periods'``: undamped periods ``2 pi / omega_n`` of the mode (so
        the sequence follows ``omega_n`` when it is retuned).
    omega_n : float
        Natural frequency in rad/s (read for ``time_unit='periods'`` only).

    Raises
    ------
    ValueError
        Naming what is wrong: lengths, a non-finite value, the first time, an order, the sum.

    """
    if time_unit not in CUSTOM_TIME_UNITS:
        raise ValueError(f'custom time_unit={time_unit!r} must be one of '
                         f'{", ".join(CUSTOM_TIME_UNITS)}')
    values = {}
    for name, given in (('amplitudes', amplitudes), ('times', times)):
        try:
            array = np.array(given, dtype=np.float64, ndmin=1)
        except (TypeError, ValueError):
            raise ValueError(f'custom {name} must be a list of numbers, got {given!r}') \
                from None
        if array.ndim != 1 or array.size == 0:
            raise ValueError(f'custom {name} must be a non-empty list of numbers')
        if not np.all(np.isfinite(array)):
            raise ValueError(f'custom {name} must be finite, got {array.tolist()!r}')
        values[name] = array
    a, t = values['amplitudes'], values['times']
    if a.size != t.size:
        raise ValueError(f'custom amplitudes and times must have equal lengths, got {a.size} '
                         f'amplitudes and {t.size} times')
    if t[0] != 0.0:
        raise ValueError(f'custom times must start at 0, got {float(t[0])!r}')
    if np.any(np.diff(t) <= 0.0):
        raise ValueError(f'custom times must be strictly increasing, got {t.tolist()!r}')
    total = math.fsum(a)
    if abs(total - 1.0) > 1e-9:
        raise ValueError(f'custom amplitudes must sum to 1 within 1e-9 (unity DC gain), got '
                         f'{total!r}')
    design = {'time_unit': time_unit}
    if time_unit == 'periods':
        omega_n = check_omega_n(omega_n)
        t = t * (2.0 * math.pi / omega_n)
        design['omega_n'] = omega_n
    return ImpulseTrain(t, a, name='custom', design=design)


# --------------------------------------------------------------------------------------------
# The registry: one row per shaper, read by make_shaper, the node's parameters, the CLI, the
# demo and the docs. A new shaper is a design function (above) and a row (below).

# Keyword arguments a design function may take; a row's ``uses`` names those it takes.
DESIGN_ARGUMENTS = ('zeta', 'omega_n', 'vtol', 'humps', 'method', 'uncertainty',
                    'negative_amplitude', 'custom_amplitudes', 'custom_times', 'custom_time_unit',
                    'allow_negative')
# Hump counts a shaper with a ``humps`` argument can be designed for.
HUMP_COUNTS = (1, 2, 3)
# Default fractional frequency uncertainty of 'si' and 'auto' (+-20 %).
DEFAULT_UNCERTAINTY = 0.2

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
        Humps of its sensitivity curve (0: no shaping); None when set by the ``humps`` argument
        or by the design itself (``by_design``).
    family : str
        Shapers of one family differ by their hump count (``'zvd'``: ZVD, ZVDD, ZVDDD); the
        comparisons set one shaper of each family side by side.
    summary : str
        One line for parameter descriptions, ``--help`` and the docs.
    fit_region : mapping or None
        For shapers made of curve fits: hump count -> ((zeta min, max), (vtol min, max)), the
        region the fits were made for (``method='fit'``); None for closed-form designs.
    by_design : bool
        True when the design picks its own impulse count and hump count (``'si'``, ``'auto'``,
        ``'custom'``): :meth:`hump_count` then reads them off the designed train.
    negative : bool
        True for shapers with negative impulses (UM-ZV, UM-ZVD, SNA): :func:`make_shaper`
        designs them only with ``allow_negative=True``.

    """

    name: str
    label: str
    design: Callable[..., ImpulseTrain]
    uses: Tuple[str, ...]
    humps: Optional[int]
    family: str
    summary: str
    fit_region: Optional[Mapping[int, FitRegion]] = None
    by_design: bool = False
    negative: bool = False

    def hump_count(self, humps: int = 1, train: Optional[ImpulseTrain] = None) -> int:
        """
        Return the humps of the shaper designed with the ``humps`` argument.

        A ``by_design`` shaper takes those of its designed ``train`` when given: the humps of
        the registered shaper it is (auto's choice), else those of the EI shaper with as many
        impulses (an n-impulse SI compares best with the (n - 2)-hump shapers).
        """
        if self.by_design and train is not None:
            for kind in SHAPERS:
                counts = HUMP_COUNTS if kind.humps is None else (kind.humps,)
                for count in counts:
                    if not kind.by_design and kind.train_name(count) == train.name:
                        return kind.hump_count(int(train.design.get('humps', count)))
            return min(HUMP_COUNTS[-1], max(HUMP_COUNTS[0], len(train) - 2))
        return int(humps) if self.humps is None else self.humps

    def label_for(self, humps: int = 1) -> str:
        """Return the display name of the shaper designed with the ``humps`` argument."""
        return self.label.format(humps=self.hump_count(humps))

    def train_name(self, humps: int = 1) -> str:
        """Return the ``ImpulseTrain.name`` of its designs (``'pei2'``, ``'zvd'``...)."""
        if self.humps is not None or self.by_design:
            return self.name
        return f'{self.name}{int(humps)}'


def _identity(**_) -> ImpulseTrain:
    return ImpulseTrain.identity()


def _si(*, zeta, omega_n, vtol, uncertainty):
    return auto.si_shaper(zeta, omega_n, vtol, uncertainty)


def _auto(*, zeta, omega_n, vtol, uncertainty, allow_negative):
    """Return the shortest shaper meeting the band; its ``design['auto_report']`` says why."""
    return choose_auto(zeta, omega_n, vtol, uncertainty, allow_negative=allow_negative).train


def _sna(*, zeta, omega_n, negative_amplitude):
    return negative.sna(negative_amplitude, zeta=zeta, omega_n=omega_n)


def _custom(*, omega_n, custom_amplitudes, custom_times, custom_time_unit):
    return custom(custom_amplitudes, custom_times, custom_time_unit, omega_n=omega_n)


def choose_auto(zeta: float, omega_n: float, vtol: float, uncertainty: float,
                include_si: bool = True, allow_negative: bool = False) -> auto.AutoChoice:
    """
    Return ``shaper: auto``'s choice among this registry (:func:`auto.choose_shaper`).

    The negative shapers (UM-ZV, UM-ZVD, SNA at its default P) are candidates only with
    ``allow_negative``.
    """
    candidates = AUTO_NEGATIVE_CANDIDATES if allow_negative is True else AUTO_CANDIDATES
    return auto.choose_shaper(zeta, omega_n, vtol, uncertainty, candidates, include_si)


SHAPERS = (
    ShaperKind(name='pei', label='PEI-IS{humps}', design=pei,
               uses=('zeta', 'omega_n', 'vtol', 'humps', 'method'), humps=None, family='pei',
               summary='PEI-IS, robust: humps of height vtol, designed exact or fit',
               fit_region=PEI_FIT_REGION),
    ShaperKind(name='zv', label='ZV', design=zv, uses=('zeta', 'omega_n'), humps=1,
               family='zv', summary='zero vibration, shortest'),
    ShaperKind(name='mzv', label='MZV', design=mzv, uses=('zeta', 'omega_n'), humps=1,
               family='mzv', summary='three impulses 3/8 period apart (Klipper, RRF and '
                                     "Marlin's mzv): shorter than ZVD"),
    ShaperKind(name='zvd', label='ZVD', design=functools.partial(zvd, 1),
               uses=('zeta', 'omega_n'), humps=1, family='zvd',
               summary='zero vibration and derivative'),
    ShaperKind(name='zvdd', label='ZVDD', design=functools.partial(zvd, 2),
               uses=('zeta', 'omega_n'), humps=2, family='zvd', summary='ZV cubed'),
    ShaperKind(name='zvddd', label='ZVDDD', design=functools.partial(zvd, 3),
               uses=('zeta', 'omega_n'), humps=3, family='zvd', summary='ZV to the fourth'),
    ShaperKind(name='ei', label='EI', design=ei, uses=('zeta', 'omega_n', 'vtol', 'method'),
               humps=1, family='ei',
               summary='extra insensitive, one hump of height vtol, designed exact or fit',
               fit_region={1: ((0.0, EI_MAX_ZETA[1]), (0.0, EI_MAX_VTOL))}),
    ShaperKind(name='ei2', label='2H-EI', design=ei2,
               uses=('zeta', 'omega_n', 'vtol', 'method'), humps=2, family='ei',
               summary='two-hump EI, humps of height vtol (exact; the fit at 5 %)',
               fit_region={2: ((0.0, EI_MAX_ZETA[2]), (0.05, 0.05))}),
    ShaperKind(name='ei3', label='3H-EI', design=ei3,
               uses=('zeta', 'omega_n', 'vtol', 'method'), humps=3, family='ei',
               summary='three-hump EI, humps of height vtol (exact; the fit at 5 %)',
               fit_region={3: ((0.0, EI_MAX_ZETA[3]), (0.05, 0.05))}),
    ShaperKind(name='um_zv', label='UM-ZV', design=negative.um_zv, uses=('zeta', 'omega_n'),
               humps=1, family='um', negative=True,
               summary='unity magnitude ZV: impulses 1, -1, 1, a third of a period '
                       '(negative: allow_negative)'),
    ShaperKind(name='um_zvd', label='UM-ZVD', design=negative.um_zvd,
               uses=('zeta', 'omega_n'), humps=1, family='um', negative=True,
               summary='unity magnitude ZVD: impulses 1, -1, 1, -1, 1, 0.73 period '
                       '(negative: allow_negative)'),
    ShaperKind(name='sna', label='SNA', design=_sna,
               uses=('zeta', 'omega_n', 'negative_amplitude'), humps=1, family='sna',
               negative=True,
               summary='specified negative amplitude ZV: impulses A1, -P, A3 '
                       '(negative: allow_negative)'),
    ShaperKind(name='custom', label='custom', design=_custom,
               uses=('omega_n', 'custom_amplitudes', 'custom_times', 'custom_time_unit'),
               humps=None, family='custom', by_design=True,
               summary='the given impulse amplitudes and times (s or periods of omega_n)'),
    ShaperKind(name='si', label='SI', design=_si,
               uses=('zeta', 'omega_n', 'vtol', 'uncertainty'), humps=None, family='si',
               summary='specified insensitivity: V <= vtol on omega_n (1 -+ uncertainty)',
               by_design=True),
    ShaperKind(name='auto', label='auto', design=_auto,
               uses=('zeta', 'omega_n', 'vtol', 'uncertainty', 'allow_negative'), humps=None,
               family='auto',
               summary='the shortest shaper (or SI) with V <= vtol on omega_n '
                       '(1 -+ uncertainty)',
               by_design=True),
    ShaperKind(name='none', label='no shaping', design=_identity, uses=(), humps=0,
               family='none', summary='the identity: no shaping'),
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
                humps: int = 2, method: str = 'exact',
                uncertainty: float = DEFAULT_UNCERTAINTY,
                negative_amplitude: float = negative.DEFAULT_NEGATIVE_AMPLITUDE,
                custom_amplitudes=(), custom_times=(), custom_time_unit: str = 's',
                allow_negative: bool = False) -> ImpulseTrain:
    """
    Build a shaper by name (a row of ``SHAPERS``); arguments it does not use are ignored.

    ``'none'`` is the identity (no shaping); ``humps`` is for ``'pei'`` (default 2, as the
    node's ``humps`` parameter), ``vtol`` and ``method`` for ``'pei'`` and the EI family
    (``'ei'``, ``'ei2'``, ``'ei3'``: exact designs by default, the published fits with
    ``method='fit'``, 5 % only for ``'ei2'``/``'ei3'``). ``'si'`` and ``'auto'`` use
    ``uncertainty`` (fraction u: the band omega_n (1 -+ u)): the specified-insensitivity shaper
    of that band, and the shortest shaper of the registry with V <= vtol on it
    (:mod:`peis_ros.core.auto`; the train's ``design['auto_report']`` says why).
    ``'sna'`` uses ``negative_amplitude`` (P, its middle impulse -P); ``'custom'`` the
    ``custom_amplitudes`` and ``custom_times`` (:func:`custom`, ``custom_time_unit`` 's' or
    'periods' of omega_n).

    Shapers with negative impulses (``'um_zv'``, ``'um_zvd'``, ``'sna'``, a custom sequence
    with a negative amplitude) are designed only with ``allow_negative=True``: their shaped
    command swings past the raw one and their gain above the mode exceeds 1. ``'auto'``
    considers them only then.
    """
    kind = shaper_kind(shaper)
    if not isinstance(allow_negative, bool):
        raise ValueError(f'allow_negative={allow_negative!r} must be True or False')
    if kind.negative and not allow_negative:
        raise ValueError(_negative_refusal(f'shaper={kind.name} ({kind.label})'))
    given = {'zeta': zeta, 'omega_n': omega_n, 'vtol': vtol, 'humps': humps, 'method': method,
             'uncertainty': uncertainty, 'negative_amplitude': negative_amplitude,
             'custom_amplitudes': custom_amplitudes, 'custom_times': custom_times,
             'custom_time_unit': custom_time_unit, 'allow_negative': allow_negative}
    train = kind.design(**{name: given[name] for name in kind.uses})
    if not allow_negative and float(np.min(train.amplitudes)) < 0.0:
        raise ValueError(_negative_refusal(f'this {kind.name} sequence'))
    return train


# The shapers whose design reads omega_n only as the time scale: with every other value kept,
# the train of omega_n' is the train of omega_n with its times scaled by omega_n / omega_n' and
# its amplitudes kept (their impulse times are multiples of the mode's period: ZV factors,
# normalized PEI/EI times). Not SI and auto (searches whose result the tests check, and that
# the node designs to a rate) nor custom in seconds (its times are not the mode's).
TIME_SCALED = ('pei', 'zv', 'mzv', 'zvd', 'zvdd', 'zvddd', 'ei', 'ei2', 'ei3', 'um_zv', 'um_zvd',
               'sna', 'none')


def scales_with_omega_n(shaper: str, custom_time_unit: str = 's') -> bool:
    """Return whether a change of omega_n alone only scales ``shaper``'s times (retimed)."""
    kind = shaper_kind(shaper)
    return kind.name in TIME_SCALED or (kind.name == 'custom' and custom_time_unit == 'periods')


def retimed(train: ImpulseTrain, omega_n: float, new_omega_n: float) -> ImpulseTrain:
    """
    Return ``train`` (designed for ``omega_n``, rad/s) as designed for ``new_omega_n``.

    Its times scale by ``omega_n / new_omega_n``, its amplitudes stay, its ZV factors' modes
    and its ``design['omega_n']`` scale by ``new_omega_n / omega_n``. Exact (to rounding) only
    for the shapers :func:`scales_with_omega_n` names; the caller checks that.
    """
    omega_n, new_omega_n = check_omega_n(omega_n), check_omega_n(new_omega_n)
    ratio = new_omega_n / omega_n
    factors = None if train.factors is None else \
        [ZVFactor(factor.omega_n * ratio, factor.zeta) for factor in train.factors]
    design = dict(train.design)
    if 'omega_n' in design:
        design['omega_n'] = new_omega_n
    return ImpulseTrain(train.times * (omega_n / new_omega_n), train.amplitudes,
                        factors=factors, name=train.name, design=design)


def _negative_refusal(what: str) -> str:
    return (f'{what} has negative impulses: its shaped command overshoots the raw one and '
            'its gain above the mode exceeds 1 (it can exceed actuator limits and excite '
            "higher modes); allow it explicitly with allow_negative=True (the node's "
            "allow_negative: true, the tools' --allow-negative)")


# auto's candidates: this registry's rows, designed by make_shaper (auto imports no registry).
AUTO_CANDIDATES = auto.candidates(SHAPERS, make_shaper, HUMP_COUNTS)
# With allow_negative: the negative shapers too.
AUTO_NEGATIVE_CANDIDATES = auto.candidates(SHAPERS, make_shaper, HUMP_COUNTS,
                                           allow_negative=True)
