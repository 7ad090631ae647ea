"""
Designs that hold as run: SI, auto and the exact EI family verified, and corrected, at the rate.

Pure numpy, no ROS. The node runs the discretized train (:func:`peis_ros.core.discrete.discretize`
at its ``rate_hz``), not the continuous design: an impulse between two samples is split between
them (the EI family and SI are not products of ZV factors, so no exact discrete zeros), which
moves the sensitivity curve a little. A design whose promise is a bound (V <= vtol on the band
for SI and auto, hump peaks <= vtol between the outer notches for EI) can then break it: SI for
+-30 % at 5 Hz has worst V 5.00 % continuous and 6.09 % discretized at 50 Hz.

:func:`design_for_rate` designs, discretizes, and measures the worst V of the discrete train on
the shaper's band (Newton-refined maxima of a fine scan,
:func:`peis_ros.core.si_refine.band_worst`, and a grid of :data:`CHECK_SAMPLES` points); while it
is above vtol it redesigns for a tighter tolerance ``vtol_design -= (worst - vtol) + margin``
(the discretization error is nearly additive; at most halved) and tries again, up to
:data:`MAX_TRIES` designs. Where no design at the rate meets vtol (the tries run out, or the
tighter designs need closer impulses than the rate allows: two more tries after the first
such) it refuses and says so, with the closest discrete figure. Other shapers (ZV, MZV, ZVD^k,
PEI: products or notch-only promises) are designed and discretized as they are.

The bands: SI and auto, ``[omega_n (1 - u), omega_n (1 + u)]``; the EI family, from the lowest
to the highest notch of the design run (its humps lie there; outside, V rises anyway).
"""

import math
from typing import NamedTuple, Optional, Tuple

import numpy as np
from peis_ros.core import ei_exact
from peis_ros.core.auto import band_of, MEET_RTOL
from peis_ros.core.discrete import DiscreteShaper, discretize
from peis_ros.core.impulse_train import ImpulseTrain
from peis_ros.core.sensitivity import sensitivity_curve
from peis_ros.core.shapers import make_shaper, shaper_kind
from peis_ros.core.si_refine import band_worst

__all__ = ['RatedDesign', 'design_for_rate', 'discrete_worst', 'samples_per_period',
           'RATE_CHECKED', 'rate_checked', 'MAX_TRIES', 'CHECK_SAMPLES']

# The shapers whose promise is a bound on a band, checked and corrected at the rate.
RATE_CHECKED = ('si', 'auto', 'ei', 'ei2', 'ei3')
# Designs tried before refusing.
MAX_TRIES = 8
# Tighter designs tried after one the rate cannot realize (they need closer impulses still).
_FAILED_TRIES = 2
# Grid points of the check (besides the Newton-refined maxima).
CHECK_SAMPLES = 4001
# Extra tightening per try, relative to vtol (so a near miss does not take many tries).
_MARGIN = 1e-4
_EI_HUMPS = {'ei': 1, 'ei2': 2, 'ei3': 3}


class RatedDesign(NamedTuple):
    """
    A design checked at the rate it runs at.

    Attributes
    ----------
    train : ImpulseTrain
        The continuous design run (its ``design`` adds ``rate_hz``, ``design_vtol``,
        ``discrete_worst`` and ``discrete_band`` where checked).
    discrete : DiscreteShaper
        Its taps at the sample period.
    worst : float or None
        Worst V of the taps on ``band`` (a fraction); None for shapers not checked.
    band : tuple of float or None
        (lo, hi) in omega / omega_n of the check.
    design_vtol : float or None
        The tolerance the run design was made for (vtol, or tighter where corrected).
    tries : int
        Designs made.

    """

    train: ImpulseTrain
    discrete: DiscreteShaper
    worst: Optional[float]
    band: Optional[Tuple[float, float]]
    design_vtol: Optional[float]
    tries: int


def discrete_worst(shaper, zeta: float, omega_n: float, lo: float, hi: float) -> float:
    """Return the largest V of ``shaper`` (train or taps) on [lo, hi] omega / omega_n."""
    times = np.asarray(shaper.times, float)
    weights = np.asarray(shaper.weights if isinstance(shaper, DiscreteShaper)
                         else shaper.amplitudes, float)
    refined, _ = band_worst(zeta, weights, times * omega_n, lo, hi)
    grid = float(np.max(sensitivity_curve(shaper, zeta, omega_n,
                                          np.linspace(lo, hi, CHECK_SAMPLES))))
    return max(refined, grid)


def _band(shaper, zeta, vtol, uncertainty):
    if shaper in _EI_HUMPS:
        notches = ei_exact.design_ei(_EI_HUMPS[shaper], zeta, vtol).notches
        return float(min(notches)), float(max(notches))
    return band_of(uncertainty)


def design_for_rate(shaper: str, sample_period: float, discretization: str = 'exact',
                    **design) -> RatedDesign:
    """
    Design ``shaper`` (the keyword arguments of :func:`make_shaper`) to hold at the rate.

    For SI, auto and the exact EI family the taps at ``sample_period`` (s) are checked on the
    band, and the design tightened until their worst V <= vtol (within 1e-6 relative, as auto
    counts a design as meeting). The EI fits (``method='fit'``) are the published numbers and
    are only discretized (their humps are not at vtol continuous either).

    Raises
    ------
    ValueError
        The design's own reason, or, where no design meets vtol at the rate, a message naming
        the rate, the band and the closest discrete worst V.

    """
    kind = shaper_kind(shaper)
    if not rate_checked(kind.name, design.get('method', 'exact')):
        train = make_shaper(kind.name, **design)
        return RatedDesign(train, discretize(train, sample_period, discretization), None, None,
                           None, 1)
    vtol = float(design.get('vtol', 0.05))
    zeta = float(design['zeta'])
    omega_n = float(design['omega_n'])
    uncertainty = design.get('uncertainty', 0.2)
    target = vtol * (1.0 + MEET_RTOL)
    design_vtol = vtol
    closest = None
    failure = ''
    failed = 0
    for tries in range(1, MAX_TRIES + 1):
        try:
            train = make_shaper(kind.name, **dict(design, vtol=design_vtol))
            discrete = discretize(train, sample_period, discretization)
        except ValueError as error:
            if tries == 1:
                raise
            # A tighter design can need closer impulses than the rate allows; another one
            # tighter still may not: go on, and say why if none works.
            failure = f'; the design for vtol {100 * design_vtol:.4g} %: {error}'
            failed += 1
            if failed > _FAILED_TRIES:
                break
            design_vtol *= 0.75
            continue
        failed = 0
        band = _band(kind.name, zeta, design_vtol, uncertainty)
        worst = discrete_worst(discrete, zeta, omega_n, *band)
        if closest is None or worst < closest[0]:
            closest = (worst, band)
        if worst <= target:
            values = dict(train.design, rate_hz=1.0 / sample_period, design_vtol=design_vtol,
                          discrete_worst=worst, discrete_band=band)
            if 'auto_report' in values:
                values['auto_report'] += (
                    f'; at {1.0 / sample_period:.4g} Hz: worst V {100.0 * worst:.4g} % on '
                    f'[{band[0]:.4g}, {band[1]:.4g}]'
                    + (f' (designed for {100.0 * design_vtol:.4g} %)' if tries > 1 else ''))
            rated = ImpulseTrain(train.times, train.amplitudes, factors=train.factors,
                                 name=train.name, design=values)
            return RatedDesign(rated, discretize(rated, sample_period, discretization), worst,
                               band, design_vtol, tries)
        # Additive error: step by the excess; at most halve the tolerance per try.
        design_vtol = max(design_vtol - (worst - vtol) - _MARGIN * vtol, 0.5 * design_vtol)
    raise ValueError(_refusal(kind.name, sample_period, vtol, closest,
                              f'{tries} designs down to vtol {100 * design_vtol:.4g} % '
                              f'did not get there{failure}'))


def rate_checked(shaper: str, method: str = 'exact') -> bool:
    """Return whether :func:`design_for_rate` checks ``shaper`` (designed by ``method``)."""
    kind = shaper_kind(shaper)
    return kind.name in RATE_CHECKED and not (kind.name in _EI_HUMPS and method == 'fit')


def _refusal(name, sample_period, vtol, closest, why):
    near = '' if closest is None else (
        f'; closest: worst V {100.0 * closest[0]:.4g} % on [{closest[1][0]:.4g}, '
        f'{closest[1][1]:.4g}] omega_n')
    return (f'no {name} design keeps V <= {100.0 * vtol:g} % as run at '
            f'{1.0 / sample_period:.4g} Hz ({why}){near}; raise rate_hz or vtol'
            + ('' if name in _EI_HUMPS else ', or lower uncertainty'))


def samples_per_period(omega_n: float, sample_period: float) -> float:
    """Return the samples of ``sample_period`` (s) in one undamped period 2 pi / omega_n."""
    return 2.0 * math.pi / omega_n / sample_period
