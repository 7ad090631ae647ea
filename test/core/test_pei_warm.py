"""A retune's exact PEI design warm-started from the nearest earlier solution (issue 15)."""

import math

import numpy as np
from peis_ros.config.plan import ShaperConfig
from peis_ros.core import pei
from peis_ros.core.pei import cache as pei_cache, exact, peaks as pei_peaks, shaper
from peis_ros.core.pei import warm as pei_warm
from peis_ros.core.pei.cache import CACHE
from peis_ros.core.shapers import make_shaper
import pytest
from scipy import optimize
from worker_helpers import worker_on_the_cpu, WORKER_WAIT_S

WN = 2.0 * math.pi * 2.0
# (zeta, vtol) of the earlier designs: inside the paper's region, at zeta = 0, heavy damping.
BASES = [(0.05, 0.05), (0.0, 0.05), (0.1, 0.03), (0.2, 0.05), (0.3, 0.02), (0.05, 0.1)]
# Steps of a retune: 1 % and 10 % of zeta and of vtol, up and down.
STEPS = [('zeta', 1.01), ('zeta', 0.9), ('zeta', 1.1), ('vtol', 0.99), ('vtol', 1.01),
         ('vtol', 1.1), ('vtol', 0.9)]


@pytest.fixture(autouse=True)
def forget():
    """Start and leave every test with no solution kept (nor cached)."""
    CACHE.clear()
    yield
    CACHE.clear()


def _prv(train, zeta, ratio):
    """Residual vibration from its definition (independent of the package's PRV)."""
    w = WN * np.atleast_1d(ratio)[:, None]
    t = train.times
    terms = train.amplitudes * np.exp(zeta * w * t) * np.exp(1j * w * math.sqrt(1 - zeta ** 2) * t)
    return np.exp(-zeta * w[:, 0] * t[-1]) * np.abs(terms.sum(axis=1))


def _independent_peaks(train, zeta, notches):
    """Global maximum of the PRV between neighbouring notches: dense grid, then bounded search."""
    peaks = []
    for lo, hi in zip(notches[:-1], notches[1:]):
        r = np.linspace(lo, hi, 3000)
        v = _prv(train, zeta, r)
        i = int(np.argmax(v))
        found = optimize.minimize_scalar(
            lambda x: -_prv(train, zeta, x)[0], bounds=(r[max(i - 1, 0)], r[min(i + 1, 2999)]),
            method='bounded', options={'xatol': 1e-12})
        peaks.append(max(-found.fun, v[i]))
    return peaks


def _step(zeta, vtol, name, factor):
    if name == 'vtol':
        return zeta, vtol * factor
    # From zeta = 0 a relative step is none: the step it would be from zeta = 0.1 instead.
    return (zeta * factor if zeta > 0.0 else 0.1 * abs(factor - 1.0)), vtol


@pytest.mark.parametrize('humps', [1, 2, 3])
@pytest.mark.parametrize('zeta, vtol', BASES)
def test_warm_design_is_the_cold_design(humps, zeta, vtol, cold_evaluations):
    if humps == 3 and zeta == 0.3:
        zeta = 0.25  # at 0.3 the upper hump's peak jumps: test_a_jumping_peak_is_solved_cold
    shaper._design_exact(humps, zeta, vtol)
    base = CACHE.warm_starts.nearest(humps, zeta, vtol)
    assert base is not None and base.params == shaper._design_exact(humps, zeta, vtol, False)
    for name, factor in STEPS:
        new_zeta, new_vtol = _step(zeta, vtol, name, factor)
        CACHE.clear()
        cold = shaper._design_exact(humps, new_zeta, new_vtol, warm=False)
        CACHE.clear()
        CACHE.warm_starts.add(humps, base)
        before = dict(CACHE.stats)
        del cold_evaluations[:]
        warm = shaper._design_exact(humps, new_zeta, new_vtol)
        # The warm path was taken: no cold evaluation, a few Newton iterations.
        assert CACHE.stats['warm'] == before['warm'] + 1, (name, factor)
        assert cold_evaluations == []
        assert 1 <= CACHE.stats['iterations'] - before['iterations'] <= 8
        assert warm.eps == pytest.approx(cold.eps, rel=0, abs=1e-12)
        if humps == 3:
            assert warm.delta == pytest.approx(cold.delta, rel=0, abs=1e-12)
        else:
            assert warm.delta is None and cold.delta is None
        # The solution it keeps is exact: the binding humps at vtol to 1e-12 (the package's
        # peaks), and every hump at or below vtol by an independent search.
        kept = CACHE.warm_starts.nearest(humps, new_zeta, new_vtol)
        assert kept.params == warm
        peaks = pei.hump_peaks(humps, new_zeta, warm)
        for j in kept.binding:
            assert peaks[j] == pytest.approx(new_vtol, rel=1e-12)
        train = make_shaper('pei', zeta=new_zeta, omega_n=WN, humps=humps, vtol=new_vtol)
        notches = sorted(1.0 / c for c in pei_peaks.factor_scales(humps, warm))
        independent = _independent_peaks(train, new_zeta, notches)
        assert max(independent) == pytest.approx(new_vtol, rel=1e-6)
        assert max(independent) <= new_vtol * (1 + 1e-6)


@pytest.mark.parametrize('humps, zeta, vtol, binding', [(2, 0.5, 0.01, (0,)),
                                                        (3, 0.38, 0.006, (0, 2)),
                                                        (3, 0.5, 0.002, (0, 1))])
def test_designs_bound_by_other_humps_are_kept_and_retuned_warm(humps, zeta, vtol, binding,
                                                                cold_evaluations):
    # With heavy damping the lower hump binds (two humps), or a pair other than the paper's
    # upper two (three): the cold design is kept with the humps that bind it (those at vtol
    # by an independent search), and a retune from it is warm and equals the cold design.
    params = shaper._design_exact(humps, zeta, vtol)
    kept = CACHE.warm_starts.nearest(humps, zeta, vtol)
    assert kept is not None and kept.params == params and kept.binding == binding
    train = make_shaper('pei', zeta=zeta, omega_n=WN, humps=humps, vtol=vtol)
    notches = sorted(1.0 / c for c in pei_peaks.factor_scales(humps, params))
    peaks = _independent_peaks(train, zeta, notches)
    assert [j for j, peak in enumerate(peaks) if abs(peak - vtol) <= 1e-6 * vtol] == list(binding)
    new_zeta = zeta * 1.01
    cold = exact.cold_exact(humps, new_zeta, vtol)
    before = dict(CACHE.stats)
    del cold_evaluations[:]
    warm = shaper._design_exact(humps, new_zeta, vtol)
    assert CACHE.stats['warm'] == before['warm'] + 1 and cold_evaluations == []
    assert warm.eps == pytest.approx(cold.eps, rel=0, abs=1e-12)
    if humps == 3:
        assert warm.delta == pytest.approx(cold.delta, rel=0, abs=1e-12)


@pytest.mark.parametrize('humps', [2, 3])
def test_a_slider_sweep_designs_warm_and_exactly(humps, cold_evaluations):
    # A zeta slider dragged across the domain, then a vtol slider: after the first design
    # every step is warm and equals the cold design.
    points = [(z, 0.05) for z in np.linspace(0.0, 0.2, 21)]
    points += [(0.2, v) for v in np.geomspace(0.05, 0.02, 11)[1:]]
    for zeta, vtol in points:
        warm = shaper._design_exact(humps, zeta, vtol)
        cold = exact.cold_exact(humps, zeta, vtol)
        assert warm.eps == pytest.approx(cold.eps, rel=0, abs=1e-11)
        if humps == 3:
            assert warm.delta == pytest.approx(cold.delta, rel=0, abs=1e-11)
    assert CACHE.stats['warm'] >= len(points) - 1


def test_an_unusable_warm_start_falls_back_to_cold(cold_evaluations):
    zeta, vtol = 0.05, 0.05
    shaper._design_exact(2, zeta, vtol)
    base = CACHE.warm_starts.nearest(2, zeta, vtol)
    # The wrong hump marked binding (the lower one, below vtol here): Newton sets it to vtol,
    # the upper one rises above it, and the check refuses what the cold solver would not find.
    wrong = base._replace(binding=(1 - base.binding[0],))
    CACHE.clear()
    CACHE.warm_starts.add(2, wrong)
    before = dict(CACHE.stats)
    params = shaper._design_exact(2, zeta * 1.01, vtol)
    assert CACHE.stats['cold'] == before['cold'] + 1 and cold_evaluations
    assert params.eps == pytest.approx(exact.cold_exact(2, zeta * 1.01, vtol).eps, abs=1e-12)
    # Too far from every kept solution: not even tried.
    assert CACHE.warm_starts.nearest(2, 0.2, vtol) is None
    assert CACHE.warm_starts.nearest(2, zeta, 0.2) is None


def test_a_jumping_peak_is_solved_cold(cold_evaluations):
    # PEI-IS3 at zeta 0.3, vtol 0.02: delta ~ 0.89, the upper hump spans wr 0.53..9 and holds
    # two maxima. From zeta 0.3 to 0.27 its global maximum jumps from wr ~2.8 to ~2.0: the
    # warm Newton follows the old one (a local maximum, the humps at vtol), the check sees
    # the grid rise above it, and the cold solver designs.
    shaper._design_exact(3, 0.3, 0.02)
    base = CACHE.warm_starts.nearest(3, 0.3, 0.02)
    assert base.peaks_wr[2] > 2.5
    followed = pei_warm._newton_warm(3, 0.27, 0.02, base)
    assert followed is not None
    p, w, _ = followed
    assert w[2] > 2.5
    assert pei_warm._cold_choice_matches(3, 0.27, 0.02, p, w, base.binding) is None
    cold = exact.cold_exact(3, 0.27, 0.02)
    CACHE.clear()
    CACHE.warm_starts.add(3, base)
    before = dict(CACHE.stats)
    del cold_evaluations[:]
    params = shaper._design_exact(3, 0.27, 0.02)
    assert CACHE.stats['cold'] == before['cold'] + 1 and cold_evaluations
    assert params.eps == pytest.approx(cold.eps, abs=1e-12)
    assert params.delta == pytest.approx(cold.delta, abs=1e-12)
    assert max(pei.hump_peaks(3, 0.27, params)) <= 0.02 * (1 + 1e-9)
    assert CACHE.warm_starts.nearest(3, 0.27, 0.02).peaks_wr[2] < 2.2


def test_the_warm_starts_keep_the_newest_solutions():
    starts = pei_cache.WarmStarts(size=3)
    made = []
    for zeta in (0.01, 0.02, 0.03, 0.04):
        params = pei.PEIParameters(zeta)
        made.append(pei_warm.Solution(zeta, 0.05, params, (1.0,), (0,), None))
        starts.add(1, made[-1])
    assert starts.nearest(1, 0.011, 0.05) is made[1]  # the oldest one went
    assert starts.nearest(1, 0.039, 0.0505) is made[3]
    assert starts.nearest(2, 0.039, 0.05) is None
    # A fresh memory holds every hump count (the first design of a process, before any clear).
    fresh = pei_cache.WarmStarts(size=3)
    for humps in (1, 2, 3):
        assert fresh.nearest(humps, 0.039, 0.05) is None
        fresh.add(humps, made[3])
        assert fresh.nearest(humps, 0.039, 0.05) is made[3]
    starts.clear()
    assert starts.nearest(1, 0.04, 0.05) is None


def test_a_refused_design_is_refused_warm_too():
    limit = exact.pei_limit(3, 0.2)
    pei.pei_parameters(0.2, 0.97 * limit, 3)
    with pytest.raises(ValueError, match='no solution above'):
        pei.pei_parameters(0.2, 1.03 * limit, 3)  # near a kept solution, past the limit


@pytest.mark.parametrize('humps', [1, 2, 3])
def test_a_retune_past_an_unknown_limit_is_refused_from_a_kept_design(humps):
    # Past the limit the perturbation would pass PERTURBATION_MAX. A retune there from a kept
    # design 2 % away, the limit not yet found (the design below it succeeded): the warm
    # Newton must not carry the perturbations past the cap; the refusal names the limit.
    zeta = 0.1
    limit = exact.pei_limit(humps, zeta)
    CACHE.clear()
    below = pei.pei_parameters(zeta, 0.99 * limit, humps)
    assert max(below.eps, below.delta or 0.0) < pei.PERTURBATION_MAX
    assert CACHE.warm_starts.nearest(humps, zeta, 1.01 * limit) is not None
    assert CACHE.limits == {}
    with pytest.raises(ValueError, match=f'has no solution above vtol={limit:.3g} at zeta=0.1 '):
        pei.pei_parameters(zeta, 1.01 * limit, humps)


@pytest.mark.parametrize('start, retune', [((0.35, 0.01), (0.36, 0.01)),
                                           ((0.36, 0.008), (0.37, 0.008))])
def test_a_retune_across_a_binding_switch_is_solved_cold(start, retune, cold_evaluations):
    # PEI-IS3 designed with the upper two humps at vtol; a step in zeta past where the lower
    # hump rises above them (zeta ~ 0.355 at vtol 0.01): the warm Newton follows the upper
    # pair and converges with the lower hump 0.4 % (1.6 %) above vtol. The check refuses it,
    # and the cold solver designs with another pair: every hump at or below vtol.
    shaper._design_exact(3, *start)
    base = CACHE.warm_starts.nearest(3, *retune)
    assert base is not None and base.binding == (1, 2)
    assert pei_warm._newton_warm(3, *retune, base) is not None
    cold = exact.cold_exact(3, *retune)
    before = dict(CACHE.stats)
    del cold_evaluations[:]
    params = shaper._design_exact(3, *retune)
    assert CACHE.stats['cold'] == before['cold'] + 1 and cold_evaluations
    assert params.eps == pytest.approx(cold.eps, abs=1e-12)
    assert params.delta == pytest.approx(cold.delta, abs=1e-12)
    zeta, vtol = retune
    train = make_shaper('pei', zeta=zeta, omega_n=WN, humps=3, vtol=vtol)
    notches = sorted(1.0 / c for c in pei_peaks.factor_scales(3, params))
    peaks = _independent_peaks(train, zeta, notches)
    assert max(peaks) <= vtol * (1 + 1e-6)
    assert max(peaks) == pytest.approx(vtol, rel=1e-6)


def test_the_design_worker_keeps_its_warm_starts():
    # Retunes are designed in the worker process: the solutions it keeps must be there.
    with worker_on_the_cpu() as worker:
        first = worker.design(ShaperConfig.defaults(humps=3, zeta=0.05, omega_n=WN))
        second = worker.design(ShaperConfig.defaults(humps=3, zeta=0.0505, omega_n=WN))
        assert first is not None and second is not None
        stats = worker._pool.submit(
            eval, "dict(__import__('peis_ros.core.pei.cache', fromlist=['CACHE']).CACHE.stats)"
        ).result(WORKER_WAIT_S)
    assert stats['warm'] >= 1 and stats['cold'] >= 1, stats
    expected = exact.cold_exact(3, 0.0505, 0.05)
    assert second.design['eps'] == pytest.approx(expected.eps, abs=1e-12)
    assert second.design['delta'] == pytest.approx(expected.delta, abs=1e-12)


# docs/benchmarks.md (Retunes, and its table of bench/bench_warm_start.py): the warm Newton,
# started along the kept solution's tangent in zeta and log vtol, takes 2 iterations after a
# 1 % step and 3 after a 10 % step, one more at zeta 0.2. A wrong tangent still converges
# to the same design (Newton, then the check), only in more iterations: this pins the cost.
def _documented_iterations(zeta, factor):
    return (2 if abs(factor - 1.0) < 0.05 else 3) + (1 if zeta >= 0.2 else 0)


@pytest.mark.parametrize('humps', [1, 2, 3])
@pytest.mark.parametrize('zeta, vtol', [(0.0, 0.05), (0.05, 0.05), (0.1, 0.03), (0.2, 0.05)])
def test_a_warm_retune_takes_the_documented_newton_iterations(humps, zeta, vtol):
    shaper._design_exact(humps, zeta, vtol)
    base = CACHE.warm_starts.nearest(humps, zeta, vtol)
    assert base is not None and base.tangent is not None
    for name, factor in [('zeta', 1.01), ('zeta', 0.99), ('vtol', 1.01), ('vtol', 0.99),
                         ('zeta', 1.1), ('zeta', 0.9), ('vtol', 1.1), ('vtol', 0.9)]:
        new_zeta, new_vtol = _step(zeta, vtol, name, factor)
        CACHE.clear()
        CACHE.warm_starts.add(humps, base)
        before = dict(CACHE.stats)
        shaper._design_exact(humps, new_zeta, new_vtol)
        assert CACHE.stats['warm'] == before['warm'] + 1, (name, factor)
        iterations = CACHE.stats['iterations'] - before['iterations']
        assert iterations <= _documented_iterations(zeta, factor), (name, factor, iterations)


@pytest.mark.parametrize('humps', [1, 2, 3])
@pytest.mark.parametrize('name', ['zeta', 'vtol'])
def test_a_slider_in_1_percent_steps_retunes_each_step_in_two_iterations(humps, name):
    # Each step warm from the previous step's warm solution (its tangent from the warm
    # Newton's last iteration, not from a polished cold design).
    zeta, vtol = 0.05, 0.05
    shaper._design_exact(humps, zeta, vtol)
    for _ in range(8):
        zeta, vtol = _step(zeta, vtol, name, 1.01)
        before = dict(CACHE.stats)
        shaper._design_exact(humps, zeta, vtol)
        assert CACHE.stats['warm'] == before['warm'] + 1, (zeta, vtol)
        iterations = CACHE.stats['iterations'] - before['iterations']
        assert iterations <= 2, (zeta, vtol, iterations)


def _solution_vector(humps, zeta, vtol):
    """Return the kept solution's (p, w) at (zeta, vtol), designed from nothing kept."""
    CACHE.clear()
    shaper._design_exact(humps, zeta, vtol)
    kept = CACHE.warm_starts.nearest(humps, zeta, vtol)
    return np.array(list(kept.params[:2 if humps == 3 else 1]) + list(kept.peaks_wr))


@pytest.mark.parametrize('humps', [1, 2, 3])
@pytest.mark.parametrize('zeta, vtol', [(0.05, 0.05), (0.1, 0.03)])
def test_a_warm_solutions_tangent_is_the_derivative_of_the_design(humps, zeta, vtol):
    # The tangent kept with a warm-retuned solution (from the warm Newton's last iteration,
    # not a polished cold design) against central differences of designs, 1e-4 apart in zeta
    # and in log vtol (their error ~1e-8); the tangent's own forward difference in zeta is
    # good to ~1e-6 relative.
    shaper._design_exact(humps, zeta / 1.01, vtol)
    before = CACHE.stats['warm']
    shaper._design_exact(humps, zeta, vtol)
    assert CACHE.stats['warm'] == before + 1
    tangent = CACHE.warm_starts.nearest(humps, zeta, vtol).tangent
    h = 1e-4
    by_zeta = (_solution_vector(humps, zeta + h, vtol)
               - _solution_vector(humps, zeta - h, vtol)) / (2.0 * h)
    by_log_vtol = (_solution_vector(humps, zeta, vtol * math.exp(h))
                   - _solution_vector(humps, zeta, vtol * math.exp(-h))) / (2.0 * h)
    for kept, expected in zip(tangent, (by_zeta, by_log_vtol)):
        assert np.abs(np.array(kept) - expected).max() <= 1e-5 * np.abs(expected).max()
