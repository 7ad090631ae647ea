"""Tests of the shaper design core (peis_ros.core.shapers): every check value computed here."""

import math
import re

from hypothesis import example, given, settings, strategies as st
import numpy as np
from peis_ros.core import shapers
from peis_ros.core.pei import exact, peaks as pei_peaks
from peis_ros.core.pei.cache import CACHE
from peis_ros.core.shapers import ImpulseTrain, PEIParameters
import pytest
from scipy import optimize

WN = 2.0 * math.pi * 5.0  # a 5 Hz mode, rad/s


@pytest.fixture(autouse=True)
def cold_designs():
    """Start every test with no PEI solution, peak or limit kept from an earlier test."""
    CACHE.clear()
    yield


def prv(train, zeta, ratio, omega_n=WN):
    """Residual vibration from its definition, written out independently of the package."""
    ratio = np.atleast_1d(np.asarray(ratio, dtype=float))
    w = omega_n * ratio[:, None]
    t = train.times
    terms = train.amplitudes * np.exp(zeta * w * t) * np.exp(1j * w * math.sqrt(1 - zeta ** 2) * t)
    return np.exp(-zeta * w[:, 0] * t[-1]) * np.abs(terms.sum(axis=1))


def peak_between(train, zeta, lo, hi, n=4000):
    """Global maximum of the PRV on [lo, hi] (normalized frequency): dense grid, then refined."""
    r = np.linspace(lo, hi, n)
    v = prv(train, zeta, r)
    i = int(np.argmax(v))
    a, b = r[max(i - 1, 0)], r[min(i + 1, n - 1)]
    res = optimize.minimize_scalar(lambda x: -prv(train, zeta, x)[0], bounds=(a, b),
                                   method='bounded', options={'xatol': 1e-12})
    return max(-res.fun, v[i])


def notches(humps, params):
    eps, delta = params
    scales = [1 - eps, 1 + eps]
    if humps == 2:
        scales.append(1.0)
    if humps == 3:
        scales += [1 - delta, 1 + delta]
    return sorted(1.0 / c for c in scales)


def hump_peaks(train, zeta, humps, params):
    ns = notches(humps, params)
    return [peak_between(train, zeta, lo, hi) for lo, hi in zip(ns[:-1], ns[1:])]


def tau_d(zeta, omega_n=WN):
    return math.pi / (omega_n * math.sqrt(1 - zeta ** 2))


def zv_amplitudes(zeta):
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    return 1 / (1 + k), k / (1 + k)


# --- the check values of the shared design notes ---------------------------------------------

def test_eq14_check_value():
    params = shapers.pei_parameters(0.1, 0.05, humps=1, method='fit')
    assert params.eps == pytest.approx(0.1676, abs=5e-5)
    train = shapers.pei(1, 0.05, 'fit', zeta=0.1, omega_n=WN)
    assert hump_peaks(train, 0.1, 1, params)[0] == pytest.approx(0.0496, abs=5e-5)


@pytest.mark.parametrize('vtol, eps', [(0.01, 0.2040), (0.03, 0.2882), (0.05, 0.3402)])
def test_pei2_fit_check_values(vtol, eps):
    assert shapers.pei_parameters(0.1, vtol, humps=2, method='fit').eps == \
        pytest.approx(eps, abs=5e-5)


# --- structure of the PEI shapers ------------------------------------------------------------

@pytest.mark.parametrize('method', ['fit', 'exact'])
@pytest.mark.parametrize('humps, n_impulses', [(1, 4), (2, 8), (3, 15)])
def test_pei_structure(humps, n_impulses, method):
    zeta = 0.05
    train = shapers.pei(humps, 0.03, method, zeta=zeta, omega_n=WN)
    # PEI-IS3 has 16 products; two of them meet at 2 tau_d ((1-e)+(1+e) = (1-d)+(1+d)).
    assert len(train) == n_impulses
    assert math.fsum(train.amplitudes) == pytest.approx(1.0, abs=1e-15)
    assert np.all(train.amplitudes > 0)
    assert train.duration == pytest.approx((humps + 1) * tau_d(zeta), rel=1e-13)
    assert train.times[0] == 0.0 and np.all(np.diff(train.times) > 0)
    assert len(train.factors) == (2 if humps == 1 else 3 if humps == 2 else 4)
    params = shapers.pei_parameters(zeta, 0.03, humps, method)
    assert train.design['eps'] == params.eps


@pytest.mark.parametrize('humps', [1, 2, 3])
def test_pei_notches_are_exact(humps):
    zeta = 0.08
    params = shapers.pei_parameters(zeta, 0.04, humps)
    train = shapers.pei(humps, 0.04, zeta=zeta, omega_n=WN)
    v = prv(train, zeta, notches(humps, params))
    assert np.all(v < 1e-12), v
    if humps == 2:
        assert prv(train, zeta, 1.0)[0] < 1e-12


def test_pei1_amplitudes_follow_zeta_only():
    zeta = 0.12
    a1, a2 = zv_amplitudes(zeta)
    train = shapers.pei(1, 0.05, zeta=zeta, omega_n=WN)
    eps = train.design['eps']
    np.testing.assert_allclose(train.amplitudes, [a1 * a1, a1 * a2, a1 * a2, a2 * a2],
                               rtol=1e-13)
    np.testing.assert_allclose(train.times / tau_d(zeta), [0, 1 - eps, 1 + eps, 2], rtol=1e-13,
                               atol=1e-15)


@pytest.mark.parametrize('humps', [1, 2, 3])
def test_pei_tends_to_zvd_k(humps):
    zeta = 0.1
    zvd = shapers.zvd(humps, zeta=zeta, omega_n=WN)
    for eps in (1e-3, 1e-5):
        delta = 2 * eps if humps == 3 else 0.0
        pei = shapers.pei_from_perturbations(humps, eps, delta if humps == 3 else None,
                                             zeta=zeta, omega_n=WN)
        # Collect the pei impulses onto the nearest zvd impulse time.
        idx = np.abs(pei.times[:, None] - zvd.times[None, :]).argmin(axis=1)
        collected = np.bincount(idx, weights=pei.amplitudes, minlength=len(zvd))
        np.testing.assert_allclose(collected, zvd.amplitudes, atol=1e-12)
        # Each impulse moved by at most the sum of the perturbations of its factors.
        bound = (eps + delta if humps == 3 else eps) * tau_d(zeta)
        assert np.max(np.abs(pei.times - zvd.times[idx])) <= bound * (1 + 1e-9)
    exact_zero = shapers.pei_from_perturbations(humps, 0.0, 1e-300 if humps == 3 else None,
                                                zeta=zeta, omega_n=WN)
    if humps < 3:
        np.testing.assert_allclose(exact_zero.times, zvd.times, rtol=1e-15)
        np.testing.assert_allclose(exact_zero.amplitudes, zvd.amplitudes, rtol=1e-13)


# --- the paper's fits ------------------------------------------------------------------------

def test_eq14_keeps_peak_below_vtol_over_its_region():
    worst = 0.0
    for zeta in np.linspace(0.0, 0.3, 7):
        for vtol in np.linspace(0.005, 0.15, 7):
            params = shapers.pei_parameters(zeta, vtol, 1, 'fit')
            train = shapers.pei(1, vtol, 'fit', zeta=zeta, omega_n=WN)
            worst = max(worst, hump_peaks(train, zeta, 1, params)[0] / vtol)
    assert worst <= 1.0
    assert worst > 0.99  # and it is tight: the 0.9981 gain leaves little margin


def fit_deviation(humps, zeta, vtol):
    params = shapers.pei_parameters(zeta, vtol, humps, 'fit')
    train = shapers.pei(humps, vtol, 'fit', zeta=zeta, omega_n=WN)
    peaks = hump_peaks(train, zeta, humps, params)
    return [(p - vtol) / vtol for p in peaks]


def test_pei2_fit_within_5_3_percent_over_its_region():
    for zeta in np.linspace(0.0, 0.1, 5):
        for vtol in np.linspace(0.01, 0.05, 5):
            lower, upper = fit_deviation(2, zeta, vtol)
            assert abs(upper) <= 0.053, (zeta, vtol, upper)
            assert lower < upper


def test_pei3_fit_over_its_region():
    # The paper's Table 1 fit: the middle hump stays within 5.3 % of vtol. The upper hump of
    # the published coefficients comes out lower than vtol, by up to 26 % at the corner
    # zeta = 0, vtol = 0.01 (never above it): the fit is conservative there.
    for zeta in np.linspace(0.0, 0.1, 5):
        for vtol in np.linspace(0.01, 0.05, 5):
            lower, middle, upper = fit_deviation(3, zeta, vtol)
            assert abs(middle) <= 0.053, (zeta, vtol, middle)
            assert -0.30 <= upper <= 0.0, (zeta, vtol, upper)
            assert lower < 0.0


def test_fit_refused_outside_its_region():
    with pytest.raises(ValueError, match="method='exact'"):
        shapers.pei_parameters(0.2, 0.05, 2, 'fit')
    with pytest.raises(ValueError, match='only valid'):
        shapers.pei_parameters(0.05, 0.1, 3, 'fit')


# --- exact design ----------------------------------------------------------------------------

def constrained_peaks(humps, peaks):
    if humps == 1:
        return peaks
    if humps == 2:
        return [max(peaks)]
    return None  # three humps: the binding pair depends on the design


@pytest.mark.parametrize('humps', [1, 2, 3])
@pytest.mark.parametrize('zeta, vtol', [(0.0, 0.05), (0.1, 0.05), (0.05, 0.01), (0.1, 0.03),
                                        (0.3, 0.001), (0.2, 0.02), (0.0, 0.3), (0.1, 0.15)])
def test_exact_design_sets_humps_to_vtol(humps, zeta, vtol):
    # (0.0, 0.3) and (0.1, 0.15): far outside the fits' region, so the solvers start far off
    # (issue 17's mutation run): two humps, a Newton step leaves the bracket and the scalar
    # solver bisects; three humps, the damped Newton halves its first steps.
    params = shapers.pei_parameters(zeta, vtol, humps)
    train = shapers.pei(humps, vtol, zeta=zeta, omega_n=WN)
    peaks = hump_peaks(train, zeta, humps, params)
    assert max(peaks) == pytest.approx(vtol, rel=1e-6)
    if humps == 3:
        # Two humps sit at vtol, the third below it.
        at_vtol = [p for p in peaks if abs(p - vtol) <= 1e-6 * vtol]
        assert len(at_vtol) >= 2, peaks
    else:
        assert constrained_peaks(humps, peaks)[0] == pytest.approx(vtol, rel=1e-6)


@pytest.mark.parametrize('humps, zeta, vtol', [(2, 0.0, 0.3), (2, 0.0, 0.45), (3, 0.0, 0.2),
                                               (3, 0.4, 0.005), (3, 0.5, 0.004)])
def test_the_cold_solver_alone_sets_the_humps_to_vtol(humps, zeta, vtol):
    # A design is the cold solver's, polished by the warm Newton, which reaches the same
    # design from anywhere near it: so a cold solver gone wrong but near still passes through
    # pei_parameters (issue 17's mutation run). The cold solver is also the reference the
    # warm path is checked against (test_pei_warm): it must be exact by itself. These points
    # make it work hard: two humps, the fit's start is far off and the scalar solver bisects
    # (0.3: once, 0.45: twice); three humps, the damped Newton halves its steps (0.0, 0.2), or
    # gives up on the upper pair and designs with the lower and upper (0.4) or the lower two
    # (0.5, near the limit).
    params = exact.cold_exact(humps, zeta, vtol)
    train = shapers.pei_from_perturbations(humps, *params, zeta=zeta, omega_n=WN)
    peaks = hump_peaks(train, zeta, humps, params)
    assert max(peaks) == pytest.approx(vtol, rel=1e-6)
    if humps == 3:
        assert len([p for p in peaks if abs(p - vtol) <= 1e-6 * vtol]) >= 2, peaks
    else:
        assert constrained_peaks(humps, peaks)[0] == pytest.approx(vtol, rel=1e-6)


def test_exact_matches_paper_conditions_inside_fit_region():
    # Inside the region the paper's own conditions hold: the upper hump (two humps) and the
    # middle and upper humps (three) at vtol, the lower ones below.
    zeta, vtol = 0.06, 0.03
    p2 = shapers.pei_parameters(zeta, vtol, 2)
    low, high = hump_peaks(shapers.pei(2, vtol, zeta=zeta, omega_n=WN), zeta, 2, p2)
    assert high == pytest.approx(vtol, rel=1e-6) and low < vtol
    p3 = shapers.pei_parameters(zeta, vtol, 3)
    low, mid, high = hump_peaks(shapers.pei(3, vtol, zeta=zeta, omega_n=WN), zeta, 3, p3)
    assert mid == pytest.approx(vtol, rel=1e-6) and high == pytest.approx(vtol, rel=1e-6)
    assert low < vtol
    # and the fit is close to the exact solution there
    assert p2.eps == pytest.approx(shapers.pei_parameters(zeta, vtol, 2, 'fit').eps, rel=0.05)


@pytest.mark.parametrize('humps, vtol', [(1, 0.9), (2, 0.9), (3, 0.3)])
def test_exact_design_refuses_unreachable_vtol_naming_a_real_limit(humps, vtol):
    with pytest.raises(ValueError) as err:
        shapers.pei_parameters(0.1, vtol, humps)
    limit = exact.pei_limit(humps, 0.1)
    assert str(err.value) == (
        f'vtol={vtol:g}: {humps}-hump PEI has no solution above vtol={limit:.3g} at zeta=0.1 '
        f'(its perturbation would pass {shapers.PERTURBATION_MAX:g}); lower vtol or use fewer '
        'humps')
    # The limit is real: just below it a design exists (its humps at vtol), just above none.
    params = shapers.pei_parameters(0.1, limit * 0.99, humps)
    assert max(shapers.hump_peaks(humps, 0.1, params)) == pytest.approx(limit * 0.99, rel=1e-6)
    CACHE.clear()
    with pytest.raises(ValueError):
        shapers.pei_parameters(0.1, limit * 1.01, humps)


def test_a_design_below_the_limit_that_does_not_converge_says_so(monkeypatch):
    # Below the limit a design exists; where the solver still finds none (unforced: scattered
    # points near vtol 0.80 at zeta 0 for three humps), the refusal says it did not
    # converge, not that vtol is past the limit. Here every three-hump Newton solve fails.
    monkeypatch.setattr(exact, '_newton_pei3', lambda zeta, vtol, start, binding: None)
    assert exact.pei_limit(3, 0.1) > 0.05
    with pytest.raises(ValueError) as err:
        shapers.pei_parameters(0.1, 0.05, 3)
    assert str(err.value) == (
        'the exact 3-hump PEI design did not converge at zeta=0.1, vtol=0.05; try another '
        "vtol, or the paper's fit (method='fit', --design fit)")


@pytest.mark.parametrize('humps', [1, 2])
@pytest.mark.parametrize('zeta', [0.0, 0.1, 0.5])
def test_the_design_at_the_cap_itself_exists(humps, zeta):
    # vtol exactly the constrained peak of the design at PERTURBATION_MAX: the solver's check
    # "can the cap reach vtol" sees a residual of exactly 0 there, and the design exists (the
    # perturbation at the cap, its peak at vtol); it is not refused as unreachable nor as
    # "did not converge" (the check `<= 0` refused it: issue 17's mutation run).
    vtol = max(shapers.hump_peaks(humps, zeta, PEIParameters(shapers.PERTURBATION_MAX)))
    CACHE.clear()
    params = shapers.pei_parameters(zeta, vtol, humps)
    assert params.eps == pytest.approx(shapers.PERTURBATION_MAX, rel=1e-9)
    train = shapers.pei(humps, vtol, zeta=zeta, omega_n=WN)
    assert max(hump_peaks(train, zeta, humps, params)) == pytest.approx(vtol, rel=1e-6)


@pytest.mark.parametrize('zeta', [0.0, 0.05, 1.0 / 3.0, 0.7])
@pytest.mark.parametrize('below', [0.0, 1e-10])
def test_three_hump_designs_at_the_limit_exist(zeta, below):
    # At the limit delta reaches the cap, where no damped Newton step lowers the residual below
    # rounding: the design (its humps at vtol to 1e-10, none above) was refused as "did not
    # converge" (at the limit; at zeta = 1/3 also 1e-10 below it: pei's mutation triage).
    CACHE.clear()
    vtol = exact.pei_limit(3, zeta) * (1.0 - below)
    CACHE.clear()
    params = shapers.pei_parameters(zeta, vtol, 3)
    assert params.delta == pytest.approx(shapers.PERTURBATION_MAX, rel=1e-9)
    peaks = shapers.hump_peaks(3, zeta, params)
    assert vtol * (1.0 - 1e-10) <= max(peaks) <= vtol * (1.0 + 1e-12)


def test_a_refusal_past_the_three_hump_limit_finds_the_limit_once_and_skips_continuation(
        monkeypatch):
    # Past the limit no design exists: the first solve fails, the limit is found (once: the
    # refusal's message reuses it) and the slow continuation is skipped (16 more solves of
    # every binding's damped Newton).
    found, solves = [], []
    find_limit, solve_pei3 = exact._find_limit, exact._solve_pei3
    monkeypatch.setattr(exact, '_find_limit',
                        lambda humps, zeta: found.append(humps) or find_limit(humps, zeta))
    monkeypatch.setattr(exact, '_solve_pei3',
                        lambda zeta, vtol, start: solves.append(vtol) or solve_pei3(zeta, vtol,
                                                                                    start))
    with pytest.raises(ValueError, match='3-hump PEI has no solution above vtol=0.188 '):
        shapers.pei_parameters(0.1, 0.3, 3)
    assert found == [3]
    assert solves == [0.3]


@pytest.mark.parametrize('zeta, at_limit', [(0.0, (1, 2)), (0.5, (0, 1)), (0.7, (0, 1))])
def test_pei3_limit_is_real_whichever_humps_bind_there(zeta, at_limit):
    # The three-hump limit is the design with delta at PERTURBATION_MAX; which humps bind it
    # depends on zeta: the upper two at light damping, the lower two past zeta ~ 0.4 (there
    # the upper pair's design at the cap has its lower hump above them, and the pair (0, 2)
    # its middle one). 0.1 % below it a design exists, its pair at vtol, delta near the cap;
    # 0.1 % above it the refusal names it.
    limit = exact.pei_limit(3, zeta)
    vtol = limit * 0.999
    params = shapers.pei_parameters(zeta, vtol, 3)
    peaks = hump_peaks(shapers.pei(3, vtol, zeta=zeta, omega_n=WN), zeta, 3, params)
    assert [abs(peaks[j] - vtol) <= 1e-6 * vtol for j in range(3)] == [
        j in at_limit for j in range(3)], peaks
    assert 0.94 < params.delta < shapers.PERTURBATION_MAX
    CACHE.clear()
    vtol = limit * 1.001
    with pytest.raises(ValueError) as err:
        shapers.pei_parameters(zeta, vtol, 3)
    assert str(err.value) == (
        f'vtol={vtol:g}: 3-hump PEI has no solution above vtol={limit:.3g} at zeta={zeta:g} '
        f'(its perturbation would pass {shapers.PERTURBATION_MAX:g}); lower vtol or use fewer '
        'humps')


domain = {'zeta': st.floats(0.0, 0.5), 'vtol': st.floats(0.001, 0.2),
          'humps': st.sampled_from([1, 2, 3])}


# The exact design either designs or refuses with one of these (never a solver's own error).
NAMED_REFUSALS = r'has no solution above vtol=[0-9.e+-]+ at zeta=|did not converge at zeta='


@settings(max_examples=60, deadline=None)
@given(**domain)
# Raised scipy's "f(a) and f(b) must have different signs" (issue 17): on numpy 2.4 at
# zeta = 1/3 and 2/9, vtol 0.07-0.5; on Ubuntu 24.04's numpy 1.26 / scipy 1.11 also at
# zeta = 0.1, 1/6, 5/12... (bench/scan_pei_design.py found them; 0 failures since).
@example(zeta=1 / 3, vtol=0.125, humps=3)
@example(zeta=2 / 9, vtol=0.1, humps=3)
@example(zeta=1 / 3, vtol=0.1, humps=3)
@example(zeta=1 / 3, vtol=0.15, humps=3)
@example(zeta=0.1, vtol=0.2, humps=3)
@example(zeta=5 / 12, vtol=0.2, humps=3)
@example(zeta=1 / 6, vtol=0.05, humps=3)
def test_exact_design_never_exceeds_vtol(zeta, vtol, humps):
    try:
        params = shapers.pei_parameters(zeta, vtol, humps)
    except ValueError as err:
        assert re.search(NAMED_REFUSALS, str(err)), str(err)
        return
    train = shapers.pei(humps, vtol, zeta=zeta, omega_n=WN)
    peaks = hump_peaks(train, zeta, humps, params)
    assert max(peaks) <= vtol * (1 + 1e-6)
    assert max(peaks) >= vtol * (1 - 1e-6)
    assert np.all(prv(train, zeta, notches(humps, params)) < 1e-9)


# A start from which no binding's Newton solve can begin (eps > delta), so the three-hump
# design falls back to its continuation from the middle of the fit region.
FAILING_PEI3_START = (0.5, 0.4)


@pytest.mark.parametrize('zeta, vtol', [(0.0, 0.05), (0.1, 0.05), (0.3, 0.01), (0.0, 0.2),
                                        (1 / 3, 0.015), (0.4, 0.005)])
def test_pei3_continuation_designs_where_the_first_solve_fails(zeta, vtol, monkeypatch):
    # The continuation runs only when the first solve fails below the limit. Unforced that
    # happens nowhere in bench/scan_pei_design.py's grid, and only at scattered points near
    # vtol 0.80 at zeta 0 (issue 17's mutation run: the first solve's start is good almost
    # everywhere): so the first solve is made to fail, and the continuation alone must design
    # every point. (0.4, 0.005) binds the lower and upper humps, the others the upper two.
    expected = shapers.pei_parameters(zeta, vtol, 3)
    CACHE.clear()
    assert exact._solve_pei3(zeta, vtol, FAILING_PEI3_START) is None
    monkeypatch.setattr(exact, '_pei3_start', lambda zeta, vtol: FAILING_PEI3_START)
    params = shapers.pei_parameters(zeta, vtol, 3)
    train = shapers.pei(3, vtol, zeta=zeta, omega_n=WN)
    peaks = hump_peaks(train, zeta, 3, params)
    assert max(peaks) == pytest.approx(vtol, rel=1e-6)
    assert len([p for p in peaks if abs(p - vtol) <= 1e-6 * vtol]) >= 2, peaks
    assert np.all(prv(train, zeta, notches(3, params)) < 1e-9)
    assert params.eps < params.delta < shapers.PERTURBATION_MAX
    # The same design as the first solve's (the same conditions, the same binding humps).
    assert params == pytest.approx(expected, rel=1e-9)


def test_pei3_continuation_that_fails_at_its_last_step_is_a_refusal(monkeypatch):
    # Below the limit the first solve fails, the continuation's 15 intermediate points design
    # and its last one, at (zeta, vtol) itself, fails too (as the first solve did): no design,
    # so the named refusal, not an error from the missing solution.
    zeta, vtol = 0.1, 0.03
    solve_pei3, solves = exact._solve_pei3, []

    def failing_at_the_target(z, v, start):
        solves.append((z, v))
        if math.isclose(z, zeta, rel_tol=1e-12) and math.isclose(v, vtol, rel_tol=1e-12):
            return None
        return solve_pei3(z, v, start)

    CACHE.clear()
    monkeypatch.setattr(exact, '_solve_pei3', failing_at_the_target)
    assert exact._pei3_exact(zeta, vtol) is None
    assert len(solves) == 18  # the first solve, the continuation's start and its 16 steps
    with pytest.raises(ValueError, match='3-hump PEI design did not converge at zeta=0.1'):
        shapers.pei_parameters(zeta, vtol, 3)


# Damping ratios people type (thirds, sixths, ninths, tenths): floating-point ties likeliest.
GRID_ZETAS = sorted({k / d for d in (3, 6, 9, 10) for k in range(d)
                     if k / d <= 0.9})


@pytest.mark.parametrize('zeta', GRID_ZETAS, ids=lambda z: f'zeta={z:.4g}')
def test_pei3_design_grid_designs_or_names_its_limit(zeta):
    # A coarse slice of bench/scan_pei_design.py (which scans all humps densely). Three humps
    # is where the raw solver error escaped; every vtol either designs or names the limit.
    for vtol in (0.01, 0.05, 0.1, 0.125, 0.15, 0.3):
        try:
            params = shapers.pei_parameters(zeta, vtol, 3)
        except ValueError as err:
            assert re.search(NAMED_REFUSALS, str(err)), (zeta, vtol, str(err))
            continue
        assert max(shapers.hump_peaks(3, zeta, params)) <= vtol * (1 + 1e-6)


@pytest.mark.parametrize('zeta', [0.0, 0.1, 1 / 3, 0.6])
@pytest.mark.parametrize('eps', [1e-6, 1e-4])
def test_prv_is_accurate_next_to_a_notch(zeta, eps):
    # The root cause of issue 17's solver error: a factor's |.|^2 computed as
    # e^2 + A2^2 + 2 e A2 cos b loses all but ~4 digits next to its notch, so the slope's sign
    # was rounding noise. Compare with the complex magnitude (absolute error ~1e-16 on a value
    # ~eps) and the vector path with the scalar one.
    prv_core = pei_peaks.ProductPRV(zeta, (1 - eps, 1 + eps))
    a1, a2 = zv_amplitudes(zeta)
    s = math.sqrt(1 - zeta ** 2)
    wr = np.linspace(1 / (1 + eps), 1 / (1 - eps), 9)[1:-1]
    expected = np.ones_like(wr)
    for c in (1 - eps, 1 + eps):
        b = math.pi * c * wr
        expected *= np.abs(a1 * np.exp(-zeta * b / s) + a2 * np.exp(1j * b))
    scalar = np.array([prv_core.value(x) for x in wr])
    np.testing.assert_allclose(scalar, expected, rtol=1e-8)
    grid_values, grid_slopes = prv_core._grid(wr)
    np.testing.assert_allclose(grid_values, expected, rtol=1e-8)
    scalar_slopes = np.array([prv_core.dlog(x) for x in wr])
    np.testing.assert_allclose(grid_slopes, scalar_slopes, rtol=1e-6,
                               atol=1e-9 * np.max(np.abs(scalar_slopes)))


@settings(max_examples=40, deadline=None)
@given(zeta=st.floats(0.0, 0.3), vtol=st.floats(0.001, 0.15))
def test_eq14_property(zeta, vtol):
    params = shapers.pei_parameters(zeta, vtol, 1, 'fit')
    train = shapers.pei(1, vtol, 'fit', zeta=zeta, omega_n=WN)
    assert hump_peaks(train, zeta, 1, params)[0] <= vtol


# --- ZV, ZVD^k -------------------------------------------------------------------------------

# k = 9: ten factors, 1024 impulses before collecting, so collected as they are multiplied.
@pytest.mark.parametrize('k', [0, 1, 2, 3, 5, 9])
def test_zvd_k_is_binomial_and_cancels(k):
    zeta = 0.07
    a1, a2 = zv_amplitudes(zeta)
    train = shapers.zvd(k, zeta=zeta, omega_n=WN)
    n = k + 1
    expected = [math.comb(n, i) * a1 ** (n - i) * a2 ** i for i in range(n + 1)]
    np.testing.assert_allclose(train.amplitudes, expected, rtol=1e-13)
    np.testing.assert_allclose(train.times, np.arange(n + 1) * tau_d(zeta), rtol=1e-13)
    assert prv(train, zeta, 1.0)[0] < 1e-13
    assert train.factors == (shapers.ZVFactor(WN, zeta),) * n


def test_zv_name_and_constructor():
    assert shapers.zv(zeta=0.0, omega_n=1.0) == shapers.zvd(0, zeta=0.0, omega_n=1.0)
    assert shapers.zv(zeta=0.0, omega_n=1.0).name == 'zv'


# --- EI family -------------------------------------------------------------------------------

@pytest.mark.parametrize('method', ['exact', 'fit'])
@pytest.mark.parametrize('vtol', [0.02, 0.05, 0.1])
def test_ei_undamped_closed_form(vtol, method):
    train = shapers.ei(vtol, method, zeta=0.0, omega_n=WN)
    np.testing.assert_allclose(train.amplitudes, [(1 + vtol) / 4, (1 - vtol) / 2, (1 + vtol) / 4],
                               rtol=1e-12)
    np.testing.assert_allclose(train.times, [0.0, math.pi / WN, 2.0 * math.pi / WN], rtol=1e-12)
    assert prv(train, 0.0, 1.0)[0] == pytest.approx(vtol, rel=1e-12)
    assert peak_between(train, 0.0, 0.9, 1.1) == pytest.approx(vtol, rel=1e-9)


@pytest.mark.parametrize('zeta', [0.05, 0.1, 0.2, 0.3, 0.4])
@pytest.mark.parametrize('vtol', [0.05, 0.1])
def test_ei_damped_fit_peaks_near_vtol(zeta, vtol):
    train = shapers.ei(vtol, 'fit', zeta=zeta, omega_n=WN)
    assert train.duration == pytest.approx(2 * tau_d(zeta), rel=1e-12)
    # The damped fit puts the hump near the design frequency at about vtol (within 10 %),
    # with a notch on either side.
    assert peak_between(train, zeta, 0.9, 1.1) == pytest.approx(vtol, rel=0.1)
    assert prv(train, zeta, np.linspace(0.5, 0.95, 2000)).min() < 0.2 * vtol
    assert prv(train, zeta, np.linspace(1.05, 1.6, 2000)).min() < 0.2 * vtol


def local_maxima(train, zeta, lo, hi, ceiling):
    r = np.linspace(lo, hi, 20001)
    v = prv(train, zeta, r)
    i = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] > v[2:])) + 1
    return v[i][v[i] < ceiling]


@pytest.mark.parametrize('humps, zetas', [(2, [0.0, 0.1, 0.2, 0.3]), (3, [0.0, 0.1, 0.2])])
def test_multi_hump_ei_structure(humps, zetas):
    for zeta in zetas:
        train = (shapers.ei2 if humps == 2 else shapers.ei3)(0.05, 'fit', zeta=zeta,
                                                             omega_n=WN)
        assert len(train) == humps + 2
        assert math.fsum(train.amplitudes) == pytest.approx(1.0, abs=1e-15)
        # Duration (humps + 1) / 2 undamped periods, as the fits' last time says.
        assert train.duration == pytest.approx((humps + 1) / 2 * 2 * math.pi / WN, rel=0.05)
        # `humps` humps between 0.4 and 1.8, each at 4-5.6 % (the fits are not exact).
        peaks = local_maxima(train, zeta, 0.4, 1.8, 0.2)
        assert len(peaks) == humps, peaks
        assert np.all((peaks > 0.04) & (peaks < 0.056)), peaks


def test_ei_family_refuses_damping_outside_fit():
    with pytest.raises(ValueError, match='0.4'):
        shapers.ei(0.05, 'fit', zeta=0.45, omega_n=WN)
    with pytest.raises(ValueError, match='0.3'):
        shapers.ei2(0.05, 'fit', zeta=0.31, omega_n=WN)
    with pytest.raises(ValueError, match='0.2'):
        shapers.ei3(0.05, 'fit', zeta=0.25, omega_n=WN)
    # The exact designs go to zeta 0.5 and no further.
    with pytest.raises(ValueError, match='0.5'):
        shapers.ei3(0.01, zeta=0.55, omega_n=WN)


# --- ImpulseTrain ----------------------------------------------------------------------------

def test_multi_mode_convolution_cancels_both_modes():
    w1, w2, z1, z2 = 2 * math.pi * 2.0, 2 * math.pi * 7.3, 0.02, 0.1
    a = shapers.pei(2, 0.05, zeta=z1, omega_n=w1)
    b = shapers.zvd(1, zeta=z2, omega_n=w2)
    both = a.convolve(b)
    assert len(both) == len(a) * len(b)
    assert both.duration == pytest.approx(a.duration + b.duration)
    assert math.fsum(both.amplitudes) == pytest.approx(1.0, abs=1e-15)
    assert prv(both, z1, 1.0, w1)[0] < 1e-12
    assert prv(both, z2, 1.0, w2)[0] < 1e-12
    # The product's residual vibration is the product of both factors' at every frequency
    # (a convolution's transform factorizes): robust around both modes. (V(a*b) <= V(a) alone
    # would hold for any positive b.)
    for z, w in ((z1, w1), (z2, w2)):
        r = np.linspace(0.5, 1.5, 41)
        np.testing.assert_allclose(prv(both, z, r, w), prv(a, z, r, w) * prv(b, z, r, w),
                                   rtol=1e-9, atol=1e-15)
    assert both.factors == a.factors + b.factors
    assert a.convolve(shapers.ei(zeta=0.1, omega_n=w2)).factors is None


def test_convolve_equal_times_are_collected():
    zv = shapers.zv(zeta=0.1, omega_n=WN)
    zvd = shapers.zvd(1, zeta=0.1, omega_n=WN)
    squared = zv.convolve(zv)
    assert len(squared) == 3
    np.testing.assert_allclose(squared.times, zvd.times, rtol=1e-15)
    np.testing.assert_allclose(squared.amplitudes, zvd.amplitudes, rtol=1e-14)
    assert squared.factors == zvd.factors


def test_impulse_train_is_immutable_and_validated():
    train = shapers.zvd(1, zeta=0.1, omega_n=WN)
    with pytest.raises(ValueError):
        train.times[0] = 1.0
    with pytest.raises(AttributeError):
        train.extra = 1
    with pytest.raises(TypeError):
        train.design['zeta'] = 0.3
    for times, amplitudes, match in [([0.1, 0.2], [0.5, 0.5], 't=0'),
                                     ([0.0, 0.0], [0.5, 0.5], 'increasing'),
                                     ([0.0, 1.0], [0.5, 0.6], 'sum to 1'),
                                     ([0.0, np.nan], [0.5, 0.5], 'finite'),
                                     ([0.0, 1.0], [1.0], 'equal length')]:
        with pytest.raises(ValueError, match=match):
            ImpulseTrain(times, amplitudes)
    identity = ImpulseTrain.identity()
    assert len(identity) == 1 and identity.duration == 0.0 and identity.factors == ()


@pytest.mark.parametrize('times, amplitudes, message', [
    ([0.0, 1.0], [1.0], 'times and amplitudes must be non-empty 1-D arrays of equal length'),
    ([[0.0, 1.0]], [[0.5, 0.5]],
     'times and amplitudes must be non-empty 1-D arrays of equal length'),
    ([], [], 'times and amplitudes must be non-empty 1-D arrays of equal length'),
    ([0.0, np.inf], [0.5, 0.5], 'impulse times and amplitudes must be finite'),
    ([0.0, 1.0], [np.nan, 1.0], 'impulse times and amplitudes must be finite'),
    ([0.1], [1.0], 'the first impulse must be at t=0, got 0.1'),
    ([0.25, 1.0], [0.5, 0.5], 'the first impulse must be at t=0, got 0.25'),
    ([0.0, 2.0, 1.0], [0.25, 0.25, 0.5], 'impulse times must be strictly increasing'),
    ([0.0, 1.0], [0.5, 0.6], 'amplitudes must sum to 1 (unity DC gain), got 1.1'),
])
def test_impulse_train_refusals_say_exactly_why(times, amplitudes, message):
    with pytest.raises(ValueError) as error:
        ImpulseTrain(times, amplitudes)
    assert str(error.value) == message


def test_distinct_impulse_trains_hash_apart():
    # Trains that differ in times, amplitudes or name alone should not share a hash, or every
    # dict or set of trains (the design caches) degenerates into a linear scan. A collision of
    # the tuple hash among these four has a chance of about 1e-18.
    trains = [ImpulseTrain([0.0, 1.0], [0.5, 0.5]),
              ImpulseTrain([0.0, 2.0], [0.5, 0.5]),
              ImpulseTrain([0.0, 1.0], [0.25, 0.75]),
              ImpulseTrain([0.0, 1.0], [0.5, 0.5], name='zv')]
    assert len({hash(train) for train in trains}) == len(trains)


def test_impulse_train_stores_float64_vectors_and_names():
    # Integers and scalars are accepted and stored as float64 vectors: an integer train equals
    # (and, as equal objects must, hashes like) the same train written in floats.
    ints = ImpulseTrain([0, 2], [1, 0])
    floats = ImpulseTrain([0.0, 2.0], [1.0, 0.0])
    assert ints.times.dtype == np.float64 and ints.amplitudes.dtype == np.float64
    assert ints == floats and hash(ints) == hash(floats)
    for scalar in (ImpulseTrain(0.0, 1.0), ImpulseTrain(0, 1), ImpulseTrain([0.0], 1.0)):
        assert len(scalar) == 1 and scalar.times.shape == (1,) and scalar.amplitudes.shape == (1,)
        assert scalar == ImpulseTrain([0.0], [1.0])
    assert ImpulseTrain([0.0], [1.0]).name == 'custom'
    assert ImpulseTrain.identity().name == 'none'
    assert ImpulseTrain.identity() == shapers.make_shaper('none', zeta=0.1, omega_n=WN)
    factor = shapers.ZVFactor(WN, 0.1)
    assert ImpulseTrain.from_factors([factor]).name == 'product'
    assert ImpulseTrain.from_factors([factor], name='zv') == shapers.zv(zeta=0.1, omega_n=WN)


def test_impulse_train_equality_needs_equal_impulses_factors_and_name():
    train = ImpulseTrain([0.0, 1.0], [0.5, 0.5])
    assert train == ImpulseTrain([0.0, 1.0], [0.5, 0.5])
    assert train != ImpulseTrain([0.0, 2.0], [0.5, 0.5])
    assert train != ImpulseTrain([0.0, 1.0], [0.25, 0.75])
    assert train != ImpulseTrain([0.0, 1.0], [0.5, 0.5], name='other')
    assert train != ImpulseTrain([0.0, 1.0], [0.5, 0.5], factors=[(math.pi, 0.0)])
    assert ImpulseTrain([0.0, 1.0], [0.5, 0.5], factors=[(math.pi, 0.0)]) == \
        ImpulseTrain([0.0, 1.0], [0.5, 0.5], factors=[shapers.ZVFactor(math.pi, 0.0)])
    assert train != 'train' and train.__eq__('train') is NotImplemented


def test_convolve_collects_times_within_1e_12_of_the_duration():
    # Impulses of a product closer than 1e-12 of the product's duration are one impulse; any
    # farther apart stay two (ZV-like trains with delays x and y: impulses at 0, x, y, x + y).
    def product(x, y):
        return ImpulseTrain([0.0, x], [0.5, 0.5]).convolve(ImpulseTrain([0.0, y], [0.5, 0.5]))

    for x in (0.01, 1.0, 1000.0):
        merged = product(x, x * (1.0 + 1.5e-12))  # 0.75e-12 of the duration 2x apart
        assert len(merged) == 3
        assert merged.times[1] == x and merged.amplitudes[1] == 0.5
        np.testing.assert_array_equal(merged.amplitudes, [0.25, 0.5, 0.25])
        assert len(product(x, x * (1.0 + 3e-12))) == 4  # 1.5e-12 of the duration apart
    # The tolerance is relative for short trains too: 1e-13 s apart in a 0.02 s train is
    # 5e-12 of it, two impulses.
    assert len(product(0.01, 0.01 + 1e-13)) == 4


def test_convolve_normalizes_names_and_counts_modes():
    # Hand-made trains may sum to 1 within 1e-9; their product is renormalized to sum to 1
    # (not off by the two errors compounded, which the constructor would refuse).
    loose = ImpulseTrain([0.0, 1.0], [0.5, 0.5 + 0.9e-9])
    product = loose.convolve(loose)
    assert math.fsum(product.amplitudes) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(product.amplitudes, np.array([0.25, 0.5, 0.25]), rtol=2e-9)
    a = shapers.zv(zeta=0.1, omega_n=WN)
    b = shapers.zvd(1, zeta=0.05, omega_n=2.0 * WN)
    c = shapers.zv(zeta=0.0, omega_n=3.0 * WN)
    assert a.convolve(b).name == 'zv*zvd' and dict(a.convolve(b).design) == {'modes': 2}
    assert a.convolve(b).convolve(c).design['modes'] == 3
    assert c.convolve(a.convolve(b)).design['modes'] == 3
    assert a.convolve(b).convolve(a.convolve(c)).design['modes'] == 4
    assert a.convolve(b).convolve(c).name == 'zv*zvd*zv'
    with pytest.raises(TypeError) as error:
        a.convolve([0.0, 1.0])
    assert str(error.value) == 'convolve takes an ImpulseTrain'


@pytest.mark.parametrize('call, message', [
    (lambda: shapers.pei(1, zeta=math.nan, omega_n=WN), 'zeta must be finite, got nan'),
    (lambda: shapers.pei(1, zeta='0.1', omega_n=WN), "zeta must be a real number, got '0.1'"),
    (lambda: shapers.pei(1, zeta=1.0, omega_n=WN),
     'zeta=1 is outside [0, 1): the damping ratio of an underdamped mode'),
    (lambda: shapers.ei(0.05, 'fit', zeta=0.45, omega_n=WN),
     "zeta=0.45 is above 0.4, the largest damping this shaper's design formulas are valid for"),
    (lambda: shapers.ei3(0.01, zeta=0.55, omega_n=WN),
     "zeta=0.55 is above 0.5, the largest damping this shaper's design formulas are valid for"),
    (lambda: shapers.zvd(1, zeta=0.1, omega_n=math.inf), 'omega_n must be finite, got inf'),
    (lambda: shapers.zvd(1, zeta=0.1, omega_n=0.0),
     'omega_n=0 rad/s must be > 0 (natural frequency in rad/s; 2*pi*f for f in Hz)'),
    (lambda: shapers.pei(1, math.nan, zeta=0.1, omega_n=WN), 'vtol must be finite, got nan'),
    (lambda: shapers.pei(1, 0.0, zeta=0.1, omega_n=WN),
     'vtol=0 is outside (0, 1): the tolerable residual vibration as a fraction (0.05 for 5 %)'),
    (lambda: shapers.pei(1, 0.05, 'newton', zeta=0.1, omega_n=WN),
     "method='newton' must be 'exact' (numerical design) or 'fit' (the published formulas)"),
    (lambda: shapers.pei(4, zeta=0.1, omega_n=WN), 'humps=4 must be 1, 2 or 3'),
])
def test_argument_refusals_say_exactly_why(call, message):
    with pytest.raises(ValueError) as error:
        call()
    assert str(error.value) == message


# --- argument checks -------------------------------------------------------------------------

@pytest.mark.parametrize('kwargs, match', [
    ({'zeta': 1.0}, r'zeta=1 is outside \[0, 1\)'),
    ({'zeta': -0.1}, 'outside'),
    ({'zeta': float('nan')}, 'finite'),
    ({'omega_n': 0.0}, 'omega_n=0 rad/s must be > 0'),
    ({'omega_n': float('inf')}, 'finite'),
    ({'omega_n': '10'}, 'real number'),
    ({'vtol': 0.0}, r'vtol=0 is outside \(0, 1\)'),
    ({'vtol': 1.0}, 'outside'),
    ({'humps': 4}, 'humps=4 must be 1, 2 or 3'),
    ({'humps': True}, 'humps'),
    ({'method': 'newton'}, "method='newton' must be 'exact'"),
])
def test_bad_arguments_raise_actionable_errors(kwargs, match):
    args = {'zeta': 0.1, 'omega_n': WN, 'vtol': 0.05, 'humps': 2, 'method': 'exact'}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        shapers.pei(args['humps'], args['vtol'], args['method'], zeta=args['zeta'],
                    omega_n=args['omega_n'])


def test_make_shaper_covers_every_name():
    for name in shapers.SHAPER_NAMES:
        train = shapers.make_shaper(name, zeta=0.05, omega_n=WN, vtol=0.05, humps=2,
                                    custom_amplitudes=[0.5, 0.5], custom_times=[0.0, 0.1],
                                    allow_negative=True)
        assert math.fsum(train.amplitudes) == pytest.approx(1.0, abs=1e-15)
    assert shapers.make_shaper('zvdd', zeta=0.05, omega_n=WN) == \
        shapers.zvd(2, zeta=0.05, omega_n=WN)
    assert len(shapers.make_shaper('none', zeta=0.05, omega_n=WN)) == 1
    with pytest.raises(ValueError, match='is not one of'):
        shapers.make_shaper('zvx', zeta=0.05, omega_n=WN)
    with pytest.raises(ValueError, match='k=-1'):
        shapers.zvd(-1, zeta=0.05, omega_n=WN)


@pytest.mark.parametrize('humps, eps, delta, message', [
    (1, 'x', None, "eps must be a real number, got 'x'"),
    (1, 1.0, None, 'eps=1 must be in [0, 1)'),
    (2, -0.1, None, 'eps=-0.1 must be in [0, 1)'),
    (3, 0.1, None, 'delta must be finite, got nan'),
    (3, 0.1, True, 'delta must be a real number, got True'),
    (3, 0.1, 0.1, 'eps=0.1, delta=0.1: need 0 <= eps < delta < 1'),
    (3, 0.1, 1.0, 'eps=0.1, delta=1: need 0 <= eps < delta < 1'),
    (3, 0.1, 1.5, 'eps=0.1, delta=1.5: need 0 <= eps < delta < 1'),
])
def test_pei_from_perturbations_refusals_say_exactly_why(humps, eps, delta, message):
    with pytest.raises(ValueError) as error:
        shapers.pei_from_perturbations(humps, eps, delta, zeta=0.1, omega_n=WN)
    assert str(error.value) == message


def test_pei_from_perturbations_design_values():
    one = shapers.pei_from_perturbations(1, 0.1, zeta=0.1, omega_n=WN)
    assert dict(one.design) == {'zeta': 0.1, 'omega_n': WN, 'humps': 1, 'eps': 0.1}
    three = shapers.pei_from_perturbations(3, 0.0, 0.2, zeta=0.1, omega_n=WN)
    assert dict(three.design) == {'zeta': 0.1, 'omega_n': WN, 'humps': 3, 'eps': 0.0,
                                  'delta': 0.2}
    assert shapers.pei_from_perturbations(3, 0.1, 0.999, zeta=0.1, omega_n=WN).design['delta'] \
        == 0.999


def test_pei_defaults_design_values_and_fit_refusal():
    kwargs = {'zeta': 0.1, 'omega_n': WN}
    assert shapers.pei_parameters(0.1) == shapers.pei_parameters(0.1, 0.05, 1, 'exact')
    assert shapers.pei(**kwargs) == shapers.pei(1, 0.05, 'exact', **kwargs)
    train = shapers.pei(2, 0.04, **kwargs)
    params = shapers.pei_parameters(0.1, 0.04, 2)
    assert dict(train.design) == {'vtol': 0.04, 'zeta': 0.1, 'omega_n': WN, 'humps': 2,
                                  'eps': params.eps}
    (zlo, zhi), (vlo, vhi) = shapers.PEI_FIT_REGION[2]
    with pytest.raises(ValueError) as error:
        shapers.pei_parameters(0.45, 0.05, 2, 'fit')
    assert str(error.value) == (
        f"the paper's 2-hump PEI fit is only valid for zeta in [{zlo:g}, {zhi:g}] and vtol in "
        f'[{vlo:g}, {vhi:g}] (got zeta=0.45, vtol=0.05); use the exact design '
        "(method='exact': the node's design parameter exact, the tools' --design exact)")


def test_registry_defaults_names_and_refusals():
    kwargs = {'zeta': 0.1, 'omega_n': WN}
    # make_shaper's defaults: vtol 5 %, two humps (the node's), the exact design; zvd's: k = 1.
    assert shapers.make_shaper('pei', **kwargs) == shapers.pei(2, 0.05, 'exact', **kwargs)
    one_hump = shapers.pei(1, 0.05, 'exact', **kwargs)
    assert shapers.make_shaper('pei', humps=1, **kwargs) == one_hump
    assert shapers.make_shaper('ei', **kwargs) == shapers.ei(0.05, **kwargs)
    assert shapers.zvd(**kwargs) == shapers.zvd(1, **kwargs)
    assert [shapers.zvd(k, **kwargs).name for k in range(6)] == \
        ['zv', 'zvd', 'zvdd', 'zvddd', 'zvd4', 'zvd5']
    assert dict(shapers.zvd(2, **kwargs).design) == {'zeta': 0.1, 'omega_n': WN, 'k': 2}
    fit = shapers.ei(0.1, 'fit', **kwargs)
    assert fit.name == 'ei'
    assert dict(fit.design) == {'zeta': 0.1, 'omega_n': WN, 'vtol': 0.1, 'method': 'fit'}
    assert shapers.ei2(**kwargs) == shapers.ei2(0.05, 'exact', **kwargs)
    assert shapers.ei3(**kwargs) == shapers.ei3(0.05, 'exact', **kwargs)
    for k in (True, 1.5, -1):
        with pytest.raises(ValueError) as error:
            shapers.zvd(k, **kwargs)
        assert str(error.value) == f'k={k!r} must be an integer >= 0 (0 ZV, 1 ZVD, 2 ZVDD, ...)'
    with pytest.raises(ValueError) as error:
        shapers.ei(0.25, 'fit', **kwargs)
    assert str(error.value) == \
        'vtol=0.25 is above 0.2, the largest tolerance the EI design fit covers'
    for bad in ('zvx', ['pei'], None):
        with pytest.raises(ValueError) as error:
            shapers.shaper_kind(bad)
        assert str(error.value) == (f'shaper={bad!r} is not one of: pei, zv, mzv, zvd, zvdd, '
                                    'zvddd, ei, ei2, ei3, um_zv, um_zvd, sna, custom, si, '
                                    'auto, none')


def test_ei_family_names_design_values_and_refusals():
    kwargs = {'zeta': 0.1, 'omega_n': WN}
    expected = {'zeta': 0.1, 'omega_n': WN, 'vtol': 0.05}
    for train, name, extra in [
            (shapers.ei(**kwargs), 'ei', {'method': 'exact'}),
            (shapers.ei2(**kwargs), 'ei2', {'method': 'exact', 'humps': 2}),
            (shapers.ei3(**kwargs), 'ei3', {'method': 'exact', 'humps': 3}),
            (shapers.ei2(0.05, 'fit', **kwargs), 'ei2', {'method': 'fit', 'humps': 2}),
            (shapers.ei3(0.05, 'fit', **kwargs), 'ei3', {'method': 'fit', 'humps': 3})]:
        assert train.name == name and dict(train.design) == {**expected, **extra}, name
        assert math.fsum(train.amplitudes) == pytest.approx(1.0, abs=1e-15)
    with pytest.raises(ValueError) as error:
        shapers.ei2(0.0001, **kwargs)
    assert str(error.value) == ('vtol=0.0001 is below 0.001, the smallest tolerance the exact '
                                'EI designs are solved for')
    with pytest.raises(ValueError) as error:
        shapers.ei3(0.1, 'fit', **kwargs)
    assert str(error.value) == ('vtol=0.1: the published 3-hump EI fit is for 5 % only; use the '
                                "exact design for other tolerances (method='exact': the node's "
                                "design parameter exact, the tools' --design exact)")


def test_registry_hump_counts_labels_and_train_names():
    kind = shapers.shaper_kind
    assert [kind('pei').hump_count(h) for h in (1, 2, 3)] == [1, 2, 3]
    assert kind('pei').hump_count() == 1 and kind('si').hump_count(2) == 2
    assert [kind(name).hump_count(3) for name in ('zv', 'zvdd', 'ei2', 'none')] == [1, 2, 2, 0]
    assert kind('pei').label_for() == 'PEI-IS1' and kind('pei').label_for(3) == 'PEI-IS3'
    assert kind('zvddd').label_for(1) == 'ZVDDD' and kind('ei3').label_for(1) == '3H-EI'
    assert kind('pei').train_name() == 'pei1' and kind('pei').train_name(2) == 'pei2'
    assert [kind(name).train_name(2) for name in ('zv', 'ei2', 'si', 'auto', 'none')] == \
        ['zv', 'ei2', 'si', 'auto', 'none']
    assert [shapers.shaper_label(name) for name in
            ('pei2', 'pei3', 'zv', 'zvdd', 'ei', 'ei2', 'si', 'auto', 'none', 'pei2*zv')] == \
        ['PEI-IS2', 'PEI-IS3', 'ZV', 'ZVDD', 'EI', '2H-EI', 'SI', 'auto', 'no shaping', 'pei2*zv']
    assert shapers.shaper_family('zvd', 2) is kind('zvdd')
    assert shapers.shaper_family('ei', 3) is kind('ei3')
    assert shapers.shaper_family('pei', 3) is kind('pei')
    assert shapers.shaper_family('zvd', 4) is None and shapers.shaper_family('xx', 1) is None


def test_by_design_shapers_count_the_humps_of_their_train():
    kwargs = {'zeta': 0.1, 'omega_n': WN}
    auto, si = shapers.shaper_kind('auto'), shapers.shaper_kind('si')
    # A train of a registered shaper (auto's choice): that shaper's humps.
    assert auto.hump_count(1, shapers.pei(2, **kwargs)) == 2
    assert auto.hump_count(1, shapers.pei(3, **kwargs)) == 3
    assert auto.hump_count(1, shapers.zvd(2, **kwargs)) == 2
    assert si.hump_count(3, shapers.zv(**kwargs)) == 1
    assert si.hump_count(1, shapers.ei3(**kwargs)) == 3
    # Any other train (an SI design): the EI shaper with as many impulses, 1 to 3 humps.
    for impulses, humps in ((1, 1), (2, 1), (3, 1), (4, 2), (5, 3), (8, 3)):
        times = np.arange(impulses, dtype=float)
        train = ImpulseTrain(times, np.full(impulses, 1.0 / impulses), name='si')
        assert si.hump_count(1, train) == humps, impulses
    # A shaper with its own humps ignores the train.
    assert shapers.shaper_kind('pei').hump_count(3, shapers.zv(**kwargs)) == 3


def test_hump_peaks_agrees_with_dense_grid():
    zeta = 0.1
    for humps in (1, 2, 3):
        params = shapers.pei_parameters(zeta, 0.05, humps)
        train = shapers.pei(humps, 0.05, zeta=zeta, omega_n=WN)
        np.testing.assert_allclose(shapers.hump_peaks(humps, zeta, params),
                                   hump_peaks(train, zeta, humps, params), rtol=1e-9)
    assert shapers.hump_peaks(1, 0.0, PEIParameters(0.2))[0] > 0.05


@pytest.mark.parametrize('humps, zeta, params', [
    (1, 0.1, (0.94, None)), (1, 0.1, (0.95 - 1e-9, None)), (1, 0.9, (0.93, None)),
    (2, 0.9, (0.949, None)), (3, 0.2, (0.236, 0.949)), (3, 0.0, (0.298, 0.949))])
def test_hump_peaks_of_wide_humps_match_an_independent_search(humps, zeta, params):
    # Near the cap a hump is many lobes wide (one hump at eps 0.95: wr 0.51 to 20), and 31
    # grid points (0.6 apart) missed its maximum: before the first point (eps 0.95, zeta 0.1:
    # 0.7232 at wr 0.996, the first point at 1.12; the search said 0.6725, 7 % low) or a lobe
    # between two rising points (three humps: 3 % low). The one-hump limit came out low and,
    # at heavy damping, designs near it peaked up to 12 % above vtol (issue 17, found by the
    # mutation triage).
    params = PEIParameters(*params)
    train = shapers.pei_from_perturbations(humps, *params, zeta=zeta, omega_n=WN)
    np.testing.assert_allclose(shapers.hump_peaks(humps, zeta, params),
                               hump_peaks(train, zeta, humps, params), rtol=1e-9)


@pytest.mark.parametrize('humps, zeta', [(1, 0.1), (1, 0.75), (1, 0.9), (2, 0.9), (3, 0.2)])
def test_designs_near_the_cap_never_exceed_vtol(humps, zeta):
    # The designs from half the limit to 0.1 % below it: every hump at or below vtol, the
    # constrained one at it, by the independent search (the wide humps of the test above).
    limit = exact.pei_limit(humps, zeta)
    for fraction in (0.5, 0.9, 0.99, 0.999):
        vtol = fraction * limit
        params = shapers.pei_parameters(zeta, vtol, humps)
        train = shapers.pei(humps, vtol, zeta=zeta, omega_n=WN)
        peaks = hump_peaks(train, zeta, humps, params)
        assert max(peaks) <= vtol * (1 + 1e-6), (fraction, params, max(peaks) / vtol)
        assert max(peaks) >= vtol * (1 - 1e-6), (fraction, params, max(peaks) / vtol)
    CACHE.clear()
    with pytest.raises(ValueError, match=f'no solution above vtol={limit:.3g} '):
        shapers.pei_parameters(zeta, 1.001 * limit, humps)


def test_ei_fit_breakdown_is_reported():
    # At the corner of its domain the EI fit's middle impulse leaves the shaper: say so.
    with pytest.raises(ValueError) as error:
        shapers.ei(0.2, 'fit', zeta=0.4, omega_n=WN)
    assert str(error.value) == ('the EI fit breaks down at zeta=0.4, vtol=0.2 (its middle '
                                'impulse leaves the shaper); lower vtol or zeta')


# --------------------------------------------------------------------------------------------
# A change of omega_n alone: the trains that only scale (retimed).

_RETIME_VALUES = {'vtol': 0.05, 'humps': 2, 'allow_negative': True,
                  'custom_amplitudes': (0.3, 0.4, 0.3), 'custom_times': (0.0, 0.25, 0.5),
                  'custom_time_unit': 'periods'}


def _assert_trains_equal(train, expected, tolerance=1e-12):
    assert train.name == expected.name
    np.testing.assert_allclose(train.times, expected.times, rtol=0, atol=tolerance)
    np.testing.assert_allclose(train.amplitudes, expected.amplitudes, rtol=0, atol=tolerance)
    assert (train.factors is None) == (expected.factors is None)
    if expected.factors is not None:
        np.testing.assert_allclose(np.array(train.factors).reshape(-1, 2),
                                   np.array(expected.factors).reshape(-1, 2), rtol=1e-12, atol=0)
    assert set(train.design) == set(expected.design)
    for key, value in expected.design.items():
        assert train.design[key] == pytest.approx(value, rel=1e-12, abs=0), key


@pytest.mark.parametrize('method', ['exact', 'fit'])
@pytest.mark.parametrize('shaper', shapers.TIME_SCALED + ('custom',))
@pytest.mark.parametrize('zeta', [0.0, 0.05, 0.2])
def test_retimed_equals_the_design_at_the_new_omega_n(shaper, zeta, method):
    if method == 'fit' and shaper in ('pei', 'ei') and zeta > 0.1:
        zeta = 0.1  # (the fits' region)
    old = shapers.make_shaper(shaper, zeta=zeta, omega_n=12.0, method=method, **_RETIME_VALUES)
    for new_omega_n in (3.1, 12.0, 47.9):
        expected = shapers.make_shaper(shaper, zeta=zeta, omega_n=new_omega_n, method=method,
                                       **_RETIME_VALUES)
        assert shapers.scales_with_omega_n(shaper, 'periods')
        _assert_trains_equal(shapers.retimed(old, 12.0, new_omega_n), expected)


def test_the_searched_and_second_timed_shapers_do_not_scale():
    for shaper in ('si', 'auto'):
        assert not shapers.scales_with_omega_n(shaper)
    assert not shapers.scales_with_omega_n('custom', 's')
    assert shapers.scales_with_omega_n('custom', 'periods')
    # Seconds do not follow omega_n: a retimed custom train would be wrong.
    values = dict(_RETIME_VALUES, custom_time_unit='s')
    old = shapers.make_shaper('custom', zeta=0.0, omega_n=2.0, **values)
    new = shapers.make_shaper('custom', zeta=0.0, omega_n=4.0, **values)
    assert np.array_equal(old.times, new.times)
    assert not np.allclose(shapers.retimed(old, 2.0, 4.0).times, new.times)
    with pytest.raises(ValueError, match='unknown|not one of'):
        shapers.scales_with_omega_n('zvx')


def test_retimed_refuses_a_bad_omega_n():
    train = shapers.make_shaper('zvd', zeta=0.1, omega_n=5.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='omega_n'):
            shapers.retimed(train, 5.0, bad)
