"""Exact EI family, SI shapers and the auto choice (pure core, no ROS)."""

import math

import numpy as np
from peis_ros.core import auto
from peis_ros.core import ei_exact
from peis_ros.core import sensitivity
from peis_ros.core import shapers
from peis_ros.core import si
from peis_ros.core import si_refine
import pytest

WN = 2.0 * math.pi * 3.0


def local_maxima(train, zeta, lo, hi, samples=40001):
    r = np.linspace(lo, hi, samples)
    v = sensitivity.sensitivity_curve(train, zeta, WN, r)
    i = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] >= v[2:])) + 1
    return r[i], v[i]


def refined_peak(train, zeta, r0, half_width):
    return sensitivity.worst_vibration(train, zeta, WN, r0 - half_width, r0 + half_width)[0]


MAKERS = {1: shapers.ei, 2: shapers.ei2, 3: shapers.ei3}
GRID = [(h, z, v) for h in (1, 2, 3) for z in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
        for v in (0.001, 0.01, 0.05, 0.2)]


@pytest.mark.parametrize('humps, zeta, vtol', GRID)
def test_exact_ei_family_humps_equal_vtol_or_limit_error(humps, zeta, vtol):
    try:
        train = MAKERS[humps](vtol, zeta=zeta, omega_n=WN)
    except ValueError as error:
        # Where no design exists: the error names the largest vtol reached, and it is real
        # (a design exists just below it; none at this vtol).
        message = str(error)
        assert 'no solution above vtol=' in message, message
        limit = float(message.split('above vtol=')[1].split()[0])
        assert limit < vtol
        below = MAKERS[humps](limit * 0.98, zeta=zeta, omega_n=WN)
        assert len(below) == humps + 2
        return
    assert len(train) == humps + 2
    assert np.all(train.amplitudes > 0) and np.all(np.diff(train.times) > 0)
    assert math.fsum(train.amplitudes) == pytest.approx(1.0, abs=1e-12)
    # Every hump between the outer notches peaks at vtol (to 1e-6), and there are `humps`.
    r, v = local_maxima(train, zeta, 0.2, 3.0)
    humps_found = [(ri, vi) for ri, vi in zip(r, v) if vi > 0.5 * vtol and ri < 2.5]
    inner = sorted(humps_found)[:humps]
    assert len(inner) >= humps
    for ri, _ in inner:
        assert refined_peak(train, zeta, ri, 1e-4) == pytest.approx(vtol, rel=1e-6)
    # The design's notches: V = 0 there (to solver precision).
    samples = np.linspace(0.2, 2.5, 40001)
    values = sensitivity.sensitivity_curve(train, zeta, WN, samples)
    minima = np.flatnonzero((values[1:-1] < values[:-2]) & (values[1:-1] <= values[2:])) + 1
    lows = sorted(values[minima])[:humps + 1]
    assert max(lows) < 2e-3 * vtol + 1e-6
    if humps == 2:
        assert sensitivity.residual_vibration(train, zeta, WN) < 1e-9
    else:
        assert sensitivity.residual_vibration(train, zeta, WN) == pytest.approx(vtol, rel=1e-9)


def test_exact_ei_is_continuous_at_zero_damping():
    # The fit jumps from the closed form at zeta = 0 to the fit at zeta > 0; exact does not.
    a = shapers.ei(0.05, zeta=0.0, omega_n=WN)
    b = shapers.ei(0.05, zeta=1e-6, omega_n=WN)
    np.testing.assert_allclose(a.amplitudes, b.amplitudes, atol=1e-5)
    np.testing.assert_allclose(a.times, b.times, atol=1e-6)
    fit = shapers.ei(0.05, 'fit', zeta=1e-6, omega_n=WN)
    assert abs(fit.amplitudes[0] - a.amplitudes[0]) > 1e-4


def test_exact_undamped_multi_hump_closed_forms():
    # Undamped 2- and 3-hump EI have closed forms (Singhose et al. 1997); the solver agrees.
    v = 0.05
    x = (v * v * (math.sqrt(1 - v * v) + 1)) ** (1 / 3)
    a1 = (3 * x * x + 2 * x + 3 * v * v) / (16 * x)
    two = shapers.ei2(v, zeta=0.0, omega_n=WN)
    np.testing.assert_allclose(two.amplitudes, [a1, 0.5 - a1, 0.5 - a1, a1], atol=1e-12)
    b1 = (1 + 3 * v + 2 * math.sqrt(2 * v * (v + 1))) / 16
    b2 = (1 - v) / 4
    three = shapers.ei3(v, zeta=0.0, omega_n=WN)
    np.testing.assert_allclose(three.amplitudes, [b1, b2, 1 - 2 * (b1 + b2), b2, b1],
                               atol=1e-12)
    np.testing.assert_allclose(three.times * WN, math.pi * np.arange(5), atol=1e-12)


def test_exact_ei_limit_is_the_largest_reachable_vtol():
    limit = ei_exact.ei_limit(3, 0.3)
    assert limit is not None and 0.001 < limit < 0.2
    shapers.ei3(limit * 0.99, zeta=0.3, omega_n=WN)
    with pytest.raises(ValueError, match=f'no solution above vtol={limit:.4g} at zeta=0.3'):
        shapers.ei3(min(limit * 1.2, 0.9), zeta=0.3, omega_n=WN)


# --- fits: unchanged, Klipper's numbers ----------------------------------------------------

def klipper_ei(f, dr, v_tol=0.05):
    """Klipper's get_ei_shaper (klippy/extras/shaper_defs.py), written out from its formulas."""
    df = math.sqrt(1.0 - dr ** 2)
    t_d = 1.0 / (f * df)
    a1 = (0.24968 + 0.24961 * v_tol) + ((0.80008 + 1.23328 * v_tol)
                                        + (0.49599 + 3.17316 * v_tol) * dr) * dr
    a3 = (0.25149 + 0.21474 * v_tol) + ((-0.83249 + 1.41498 * v_tol)
                                        + (0.85181 - 4.90094 * v_tol) * dr) * dr
    t2 = 0.4999 + (((0.46159 + 8.57843 * v_tol) * v_tol)
                   + (((4.26169 - 108.644 * v_tol) * v_tol)
                      + ((1.75601 + 336.989 * v_tol) * v_tol) * dr) * dr) * dr
    return [a1, 1.0 - a1 - a3, a3], [0.0, t2 * t_d, t_d]


KLIPPER_2HUMP = ([[0.49890, 0.16270, -0.54262, 6.16180], [0.99748, 0.18382, -1.58270, 8.17120],
                  [1.49920, -0.09297, -0.28338, 1.85710]],
                 [[0.16054, 0.76699, 2.26560, -1.22750], [0.33911, 0.45081, -2.58080, 1.73650],
                  [0.34089, -0.61533, -0.68765, 0.42261],
                  [0.15997, -0.60246, 1.00280, -0.93145]])
KLIPPER_3HUMP = ([[0.49974, 0.23834, 0.44559, 12.4720], [0.99849, 0.29808, -2.36460, 23.3990],
                  [1.49870, 0.10306, -2.01390, 17.0320], [1.99960, -0.28231, 0.61536, 5.40450]],
                 [[0.11275, 0.76632, 3.29160, -1.44380], [0.23698, 0.61164, -2.57850, 4.85220],
                  [0.30008, -0.19062, -2.14560, 0.13744],
                  [0.23775, -0.73297, 0.46885, -2.08650],
                  [0.11244, -0.45439, 0.96382, -1.46000]])


def klipper_expansion(f, dr, table):
    """Klipper's _get_shaper_from_expansion_coeffs (Horner in the damping ratio)."""
    times, amps = table

    def horner(c):
        return ((c[3] * dr + c[2]) * dr + c[1]) * dr + c[0]
    return [horner(c) for c in amps], [0.0] + [horner(c) / f for c in times]


@pytest.mark.parametrize('zeta', [0.01, 0.05, 0.1, 0.2])
def test_fits_match_klipper(zeta):
    f = WN / (2 * math.pi)
    a, t = klipper_ei(f, zeta)
    train = shapers.ei(0.05, 'fit', zeta=zeta, omega_n=WN)
    np.testing.assert_allclose(train.amplitudes, a, rtol=1e-14)
    np.testing.assert_allclose(train.times, t, rtol=1e-14)
    for maker, table in ((shapers.ei2, KLIPPER_2HUMP), (shapers.ei3, KLIPPER_3HUMP)):
        a, t = klipper_expansion(f, zeta, table)
        train = maker(0.05, 'fit', zeta=zeta, omega_n=WN)
        # Klipper normalizes the amplitudes by their sum when it applies them.
        np.testing.assert_allclose(train.amplitudes, np.array(a) / sum(a), rtol=1e-13)
        np.testing.assert_allclose(train.times, t, rtol=1e-13)


def test_fits_unchanged_to_the_last_bits():
    # Values the fit code printed before the exact designs existed (repr of float64).
    cases = [
        (shapers.ei, [0.35488138, 0.45299809, 0.19212052999999996],
         [0.0, 0.3187083849191307, 0.6314838833996552]),
        (shapers.ei2, [0.25853547627368606, 0.35993569523786983, 0.2727638204274605,
                       0.10876500806098358],
         [0.0, 0.32415304858116684, 0.6334746382447364, 0.9355199851633265]),
        (shapers.ei3, [0.22085441202023556, 0.2772114661230075, 0.25969968931170173,
                       0.16705516037295398, 0.07517927217210128],
         [0.0, 0.339607359658265, 0.645943493823128, 0.9461842470896431, 1.2459098419928227]),
    ]
    for maker, amplitudes, times in cases:
        train = maker(0.05, 'fit', zeta=0.1, omega_n=10.0)
        # To the last bits: numpy 1.26 (Ubuntu 24.04) rounds one amplitude 1 ulp apart.
        np.testing.assert_array_max_ulp(train.amplitudes, np.array(amplitudes), maxulp=2)
        np.testing.assert_array_max_ulp(train.times, np.array(times), maxulp=2)
    with pytest.raises(ValueError, match='5 % only'):
        shapers.ei2(0.04, 'fit', zeta=0.1, omega_n=10.0)


# --- SI -------------------------------------------------------------------------------------

def registry_trains(zeta, vtol):
    out = []
    for candidate in shapers.AUTO_CANDIDATES:
        try:
            out.append((candidate.label, candidate.build(zeta, WN, vtol)))
        except ValueError:
            pass
    return out


@pytest.mark.parametrize('zeta, vtol, u', [
    (0.0, 0.05, 0.1), (0.05, 0.05, 0.3), (0.1, 0.05, 0.45), (0.0, 0.05, 0.6),
    # This design raised 'did not verify between its samples' (SLSQP ended off the band and the
    # grid design exceeded vtol between its LP samples).
    (0.07, 0.04, 0.2),
])
def test_si_meets_its_band_and_is_no_longer_than_any_registry_shaper(zeta, vtol, u):
    train = auto.si_shaper(zeta, WN, vtol, u)
    assert np.all(train.amplitudes > 0)
    r = np.linspace(1 - u, 1 + u, 20001)
    assert np.max(sensitivity.sensitivity_curve(train, zeta, WN, r)) <= vtol * (1 + 1e-6)
    for label, other in registry_trains(zeta, vtol):
        worst, _ = sensitivity.worst_vibration(other, zeta, WN, 1 - u, 1 + u)
        if worst <= vtol * (1 + 1e-6):
            assert train.duration <= other.duration * (1 + 1e-9), label


@pytest.mark.parametrize('zeta', auto.TABLE_ZETAS)
def test_si_over_the_docs_table_grid_meets_its_band_and_beats_the_registry(zeta):
    # Every row of the README's auto table: SI alone (no registry starts) meets the band on a
    # fine grid and is no longer than any registry shaper that meets it. The two rows that
    # regressed (+-20 % at zeta 0: 1.207 periods, +-55 % at zeta 0.1: 2.512, longer than
    # +-60 %) stay near their optimum: within 2 % of 1.002 and below the +-60 % design.
    vtol, period = 0.05, 2 * math.pi / WN
    durations = {}
    for u in auto.TABLE_UNCERTAINTIES:
        train = auto.si_shaper(zeta, WN, vtol, u)
        r = np.linspace(1 - u, 1 + u, 20001)
        assert np.all(train.amplitudes > 0)
        assert np.max(sensitivity.sensitivity_curve(train, zeta, WN, r)) <= vtol * (1 + 1e-6)
        for label, other in registry_trains(zeta, vtol):
            if np.max(sensitivity.sensitivity_curve(other, zeta, WN, r)) <= vtol * (1 + 1e-6):
                assert train.duration <= other.duration * (1 + 1e-9), (u, label)
        durations[u] = train.duration / period
    if zeta == 0.0:
        assert durations[0.2] <= 1.002 * 1.02
    assert durations[0.55] <= durations[0.6]


@pytest.mark.parametrize('zeta, u', [(0.0, 0.1), (0.06, 0.378), (0.0, 0.5)])
def test_si_refinement_is_exact_and_a_pure_function(zeta, u):
    # The refined design touches vtol at its active band maxima to solver precision, and the
    # same arguments give the same train bit for bit.
    vtol = 0.05
    first = si.design_si(zeta, vtol, 1 - u, 1 + u)
    again = si.design_si(zeta, vtol, 1 - u, 1 + u)
    assert np.array_equal(first.times, again.times)
    assert np.array_equal(first.amplitudes, again.amplitudes)
    points, values, _ = si_refine.band_maxima(zeta, first.amplitudes, first.times, 1 - u, 1 + u)
    assert np.max(values) <= vtol * (1 + 1e-9)
    touching = values[values > 0.99 * vtol]
    assert touching.size >= 2
    np.testing.assert_allclose(touching, vtol, rtol=1e-9)


def test_si_refine_derivatives_match_finite_differences():
    rng = np.random.default_rng(3)
    n, zeta = 4, 0.13
    z0 = np.concatenate((rng.uniform(0.1, 0.3, n - 1), np.sort(rng.uniform(0.5, 8.0, n - 1)),
                         [0.93]))

    def at(z):
        a = np.concatenate((z[:n - 1], [1.0 - z[:n - 1].sum()]))
        t = np.concatenate(([0.0], z[n - 1:2 * n - 2]))
        c, g, h = si_refine._derivatives(zeta, a, t, np.array([z[-1]]))
        return c[0], g[0], h[0], a, t

    c, g, h, a, t = at(z0)
    assert c == pytest.approx(math.log(si_refine._vibration(zeta, a, t, [z0[-1]])[0]),
                              abs=1e-13)
    step = 1e-6
    eye = np.eye(z0.size)
    g_num = [(at(z0 + step * e)[0] - at(z0 - step * e)[0]) / (2 * step) for e in eye]
    h_num = [(at(z0 + step * e)[1] - at(z0 - step * e)[1]) / (2 * step) for e in eye]
    np.testing.assert_allclose(g, g_num, atol=1e-7)
    np.testing.assert_allclose(h, h_num, atol=1e-6)


def test_si_limits_are_clear_errors():
    with pytest.raises(ValueError, match='uncertainty'):
        auto.si_shaper(0.0, WN, 0.05, 0.95)
    with pytest.raises(ValueError, match='no SI shaper'):
        auto.si_shaper(0.0, WN, 0.001, 0.7)


@pytest.mark.parametrize('vtol', [2.5159412472721337e-05, 1.8869559354541003e-05])
def test_si_at_a_tiny_vtol_designs_within_the_lp_iteration_cap(vtol, monkeypatch):
    # Tolerances a rate check tightened to (si at 100 Hz, omega_n 22.5 rad/s, vtol 0.16 %):
    # one LP of the search took HiGHS 4.8 million simplex iterations (92 s of CPU), and an LP
    # optimum of 0 (a long grid cancels every sample) made the search's logarithm raise
    # 'math domain error'. Now every LP stops at the cap and the design meets the band.
    iterations = []
    linprog = si.optimize.linprog

    def counted(*args, **kwargs):
        result = linprog(*args, **kwargs)
        iterations.append(result.nit)
        return result
    monkeypatch.setattr(si.optimize, 'linprog', counted)
    design = si.design_si(0.0, vtol, 0.8, 1.2)
    assert max(iterations) <= si._LP_MAX_ITERATIONS
    assert np.all(design.amplitudes > 0.0)
    assert math.isclose(float(design.amplitudes.sum()), 1.0, rel_tol=1e-12)
    ratios = np.linspace(0.8, 1.2, 4001)
    assert float(np.max(si._vibration(design.amplitudes, design.times, 0.0, ratios))) <= \
        vtol * (1.0 + 1e-6)


# --- auto -----------------------------------------------------------------------------------

@pytest.mark.parametrize('zeta, u', [(0.0, 0.05), (0.05, 0.2), (0.1, 0.3), (0.05, 0.5)])
def test_auto_picks_the_shortest_that_meets_the_band(zeta, u):
    vtol = 0.05
    choice = shapers.choose_auto(zeta, WN, vtol, u)
    lo, hi = 1 - u, 1 + u
    r = np.linspace(lo, hi, 20001)
    # Never one that fails the band.
    assert np.max(sensitivity.sensitivity_curve(choice.train, zeta, WN, r)) <= vtol * (1 + 1e-6)
    # Brute force over the registry (and the SI design): nothing that meets it is shorter.
    for label, other in registry_trains(zeta, vtol):
        if np.max(sensitivity.sensitivity_curve(other, zeta, WN, r)) <= vtol * (1 + 1e-6):
            assert choice.train.duration <= other.duration * (1 + 1e-9), label
    # An SI design of its own (no starts from the registry) is no shorter, to the precision
    # of the SI refinement (a local optimizer: 1e-4 relative in duration).
    alone = auto.si_shaper(zeta, WN, vtol, u)
    assert choice.train.duration <= alone.duration * (1 + 1e-4)
    # The report names the choice, its worst V and the runners up.
    report = choice.train.design['auto_report']
    assert choice.chosen.label in report and 'worst V' in report
    assert all(e.meets for e in choice.runners_up)


def test_auto_leaves_out_only_candidates_longer_than_its_choice():
    # PEI-IS_k's duration is known before its design ((k + 1) tau_d): auto designs it only
    # where it could be as short as SI. What it leaves out is longer than the choice, by the
    # duration of the real design; without SI everything is designed.
    choice = shapers.choose_auto(0.05, WN, 0.05, 0.3)
    skipped = [e for e in choice.evaluations if not e.designed]
    assert {e.name for e in skipped} == {'pei2', 'pei3'}
    for e in skipped:
        real = shapers.make_shaper(e.name[:3], zeta=0.05, omega_n=WN, vtol=0.05,
                                   humps=int(e.name[3:]))
        assert e.duration == pytest.approx(real.duration, rel=1e-12)
        assert e.duration > choice.chosen.duration and not e.meets and e.train is None
        assert 'not designed' in e.reason
    fixed = shapers.choose_auto(0.05, WN, 0.05, 0.3, include_si=False)
    assert all(e.designed for e in fixed.evaluations)
    assert len(fixed.evaluations) == len(shapers.AUTO_CANDIDATES)


def test_auto_without_si_picks_among_the_fixed_families():
    choice = shapers.choose_auto(0.0, WN, 0.05, 0.3, include_si=False)
    assert choice.chosen.name in ('ei2', 'pei2')
    # 2H-EI and PEI-IS2 have the same length undamped; auto takes the larger margin.
    tied = [e for e in choice.evaluations if e.meets
            and abs(e.duration - choice.chosen.duration) < 1e-9 * e.duration]
    assert choice.chosen.worst == min(e.worst for e in tied)


def test_auto_refuses_an_unreachable_band_naming_the_closest():
    with pytest.raises(ValueError, match='closest'):
        shapers.choose_auto(0.0, WN, 0.001, 0.7)


def test_pei3_has_fifteen_impulses():
    # Of the 16 products of F1 F2 F3 F4, F1 F2's and F3 F4's delays both sum to 2 tau_d.
    train = shapers.pei(3, 0.05, zeta=0.05, omega_n=WN)
    assert len(train) == 15
    tau_d = math.pi / (WN * math.sqrt(1 - 0.05 ** 2))
    assert np.any(np.isclose(train.times, 2 * tau_d, rtol=0, atol=1e-12))


def test_the_trust_region_step_is_finite_when_the_lowest_eigenvalue_dwarfs_the_rest():
    # Met in the SI refinement on numpy 1.26 (eigenvalues -17950 ... 0.25): a shift of 1e-12
    # of the largest eigenvalue alone was lost in rounding, the step divided by zero.
    lam = np.array([-17950.42699123, -313.72138936, -42.86423242, 0.25385861973805])
    q = np.linalg.qr(np.random.default_rng(3).normal(size=(4, 4)))[0]
    b = q @ np.diag(lam) @ q.T
    g = np.array([1.4, -0.3, 0.7, 0.2])
    radius = 0.0003515625
    with np.errstate(all='raise'):
        w = si_refine._trust_region_solve(b, g, radius)
    assert np.all(np.isfinite(w))
    assert math.isclose(float(np.linalg.norm(w)), radius, rel_tol=1e-9)
    # It is the minimum on the sphere: no better point along a few random directions.
    value = float(g @ w + w @ b @ w / 2.0)
    for direction in np.random.default_rng(4).normal(size=(200, 4)):
        other = radius * direction / np.linalg.norm(direction)
        assert value <= float(g @ other + other @ b @ other / 2.0) + 1e-15
