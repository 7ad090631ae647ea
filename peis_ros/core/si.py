"""
Specified-insensitivity (SI) shapers: the shortest positive impulse train with V <= vtol on a band.

Imports numpy, scipy (the LPs, the root finders) and threadpoolctl (one BLAS thread per design:
:func:`single_threaded_blas`); no ROS (Singhose, Derezinski and Singer 1996; formulation in
/work/shared/EXACT-EI-SI.md). Dimensionless as in :mod:`peis_ros.core.ei_exact`: time
``tau = t omega_n``, frequency ``r = omega / omega_n``, V(r) as there.

1. For a fixed duration T, impulses on a time grid over [0, T]: minimizing the largest V over
   band samples is a linear program once ``|c| <= v`` is replaced by ``Re(c e^{j theta}) <= v``
   for ``DIRECTIONS`` angles (it under-reads |c| by at most cos(pi / DIRECTIONS)). An LP
   that takes more than _LP_MAX_ITERATIONS simplex iterations counts as no design there.
2. A secant on T (from a rough duration guess) for a grid design whose LP optimum is near vtol
   (at most _LP_TRIES LPs).
3. Exact refinement (:mod:`peis_ros.core.si_refine`): from the merged grid impulses, a trust-region
   SQP and Newton on the KKT conditions of the band's active maxima minimize t_N with
   V <= vtol on the band, to solver precision, within a step budget.
4. Where it does not converge (a degenerate optimum: about one design in six of the docs'
   table), the shortest grid design that verifies: the LP's duration bisected (to 0.2 %) for
   an optimum <= vtol cos(pi / DIRECTIONS), then again on a fourfold finer grid around the
   design's impulses with _POLISH_DIRECTIONS directions; a maximum above vtol between the
   samples joins them. Within about 1 % of the refined optimum where both exist.
The result is checked on a fine grid of the band and at its maxima (Newton):
V <= vtol (1 + 1e-6) everywhere.
Further starts (e.g. a known shaper that meets the band) can be given: each is a candidate and,
where shorter than the refined grid design, is refined itself; the shortest verified design
wins. The search ignores the starts, so a design with starts is never longer than one without.

Limits: the band must lie in [SI_MIN_RATIO, SI_MAX_RATIO] omega_n with hi / lo <=
SI_MAX_BAND_RATIO; durations up to SI_MAX_PERIODS undamped periods are searched; beyond, a
clear error.
"""

import math
from typing import NamedTuple, Sequence, Tuple

import numpy as np
from peis_ros.core.si_refine import band_maxima, band_worst, refine_train, RefineFailed
from scipy import optimize
from threadpoolctl import ThreadpoolController

__all__ = ['SIDesign', 'design_si', 'single_threaded_blas', 'SI_MAX_PERIODS',
           'SI_MAX_BAND_RATIO', 'SI_MIN_RATIO', 'SI_MAX_RATIO', 'DIRECTIONS', 'SI_DESCRIPTION']

# Data-like description (a registry row): name, label, the parameters it uses, humps (varies).
SI_DESCRIPTION = {'name': 'si', 'label': 'SI',
                  'parameters': ('zeta', 'omega_n', 'vtol', 'uncertainty'), 'humps': None}

SI_MAX_PERIODS = 6.0
SI_MAX_BAND_RATIO = 6.0
SI_MIN_RATIO = 0.05
SI_MAX_RATIO = 20.0
DIRECTIONS = 8
# Grid points per undamped period of the LP's candidate impulse times.
_GRID_PER_PERIOD = 12
# Band samples of the LP; of the final check.
_LP_SAMPLES = 30
_CHECK_SAMPLES = 2001
# LP search: at most this many LPs, stopping once the optimum is within _LP_WINDOW x vtol
# (the refinement converges from there).
_LP_TRIES = 6
_LP_WINDOW = (0.75, 1.1)
# Simplex iterations an LP may take: the designs need at most about 200 (0.72 per row in
# 2,313 LPs of random SI designs), but on some nearly degenerate ones (vtol near 1e-5, when
# a design is tightened for the rate) HiGHS has taken millions (90 s). An LP stopped there is
# treated as no design at that duration. A count, not a time, keeps designs pure functions.
_LP_MAX_ITERATIONS = 2000
# Smallest LP optimum the search uses: an optimum of 0 (a grid long enough to cancel every
# sample) is a valid design, but the search takes its logarithm.
_LP_FLOOR = 1e-300
_RTOL = 1e-6
# LP directions of the fallback's polish (|c| under-read by at most 2 %).
_POLISH_DIRECTIONS = 16


# LAPACK solves (and SLSQP, as the design used it) give last bits that depend on how many
# threads OpenBLAS uses, and optimizers turn them into different designs (1e-11 s): every
# design runs with one BLAS thread, so it is a pure function of its arguments in any process.
_BLAS = ThreadpoolController()


def single_threaded_blas():
    """Return a context manager limiting BLAS to one thread (bits independent of the process)."""
    return _BLAS.limit(limits=1, user_api='blas')


class SIDesign(NamedTuple):
    """An SI design in dimensionless units: amplitudes (sum 1) and times ``t omega_n``."""

    amplitudes: np.ndarray
    times: np.ndarray
    worst: float


def _matrix(zeta, times, ratios):
    """h[k, i] = exp(zeta r_k (tau_i - tau_N) + j r_k s tau_i): V(r_k) = |h[k] . A|."""
    s = math.sqrt(1.0 - zeta * zeta)
    r = ratios[:, None]
    return np.exp(zeta * r * (times - times[-1])) * np.exp(1j * r * s * times)


def _response(h, amplitudes):
    """
    Return h . amplitudes row by row, summed without BLAS.

    A BLAS matrix product may split its sums over threads (OpenBLAS does, with a thread
    count that depends on the environment and the machine), so its last bits, and through
    the optimizers a design's last digits, would depend on the process: numpy's own sum does
    not, and makes every design a pure function of its arguments.
    """
    return np.sum(h * amplitudes, axis=-1)


def _vibration(amplitudes, times, zeta, ratios):
    return np.abs(_response(_matrix(zeta, np.asarray(times, float),
                                    np.asarray(ratios, float)), amplitudes))


def _lp(zeta, duration, ratios, fractions=None, directions=DIRECTIONS):
    """LP optimum (v, amplitudes, times) of the grid design of ``duration`` (or its fractions)."""
    if fractions is None:
        count = max(int(math.ceil(_GRID_PER_PERIOD * duration / (2.0 * math.pi))), 4)
        times = np.linspace(0.0, duration, count + 1)
    else:
        times = duration * fractions
    h = _matrix(zeta, times, ratios)
    theta = 2.0 * math.pi * np.arange(directions) / directions
    rows = (np.exp(1j * theta)[:, None, None] * h[None]).real.reshape(-1, times.size)
    a_ub = np.hstack((rows, -np.ones((rows.shape[0], 1))))
    b_ub = np.zeros(rows.shape[0])
    a_eq = np.hstack((np.ones((1, times.size)), np.zeros((1, 1))))
    c = np.zeros(times.size + 1)
    c[-1] = 1.0
    result = optimize.linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0],
                              bounds=[(0.0, None)] * times.size + [(0.0, None)],
                              method='highs', options={'maxiter': _LP_MAX_ITERATIONS})
    if result.status != 0:
        return None
    return max(float(result.x[-1]), _LP_FLOOR), result.x[:-1], times


def _merge_grid(amplitudes, times, threshold=1e-5):
    """Merge runs of neighbouring grid impulses into one (weighted mean time)."""
    keep = amplitudes > threshold
    out_a, out_t = [], []
    i = 0
    while i < times.size:
        if not keep[i]:
            i += 1
            continue
        j = i
        while j + 1 < times.size and keep[j + 1]:
            j += 1
        a = amplitudes[i:j + 1]
        out_a.append(a.sum())
        out_t.append(float(np.sum(a * times[i:j + 1]) / a.sum()))
        i = j + 1
    out_t = np.array(out_t)
    out_t -= out_t[0]
    out_a = np.array(out_a)
    return out_a / out_a.sum(), out_t


def _verified_worst(amplitudes, times, zeta, lo, hi):
    """Largest V on the band: a fine sample grid and every maximum refined by Newton."""
    ratios = np.linspace(lo, hi, _CHECK_SAMPLES)
    return float(max(np.max(_vibration(amplitudes, times, zeta, ratios)),
                     band_worst(zeta, amplitudes, times, lo, hi)[0]))


def design_si(zeta: float, vtol: float, lo: float, hi: float,
              starts: Sequence[Tuple[np.ndarray, np.ndarray]] = ()) -> SIDesign:
    """
    Design the SI shaper for the band [lo, hi] (omega / omega_n) at damping ``zeta``.

    Parameters
    ----------
    zeta : float
        Damping ratio, 0 <= zeta < 1.
    vtol : float
        Largest residual vibration allowed on the band (fraction).
    lo, hi : float
        Band edges in omega / omega_n.
    starts : sequence of (amplitudes, times)
        Further starting designs (dimensionless), e.g. a registry shaper that meets the band.

    Raises
    ------
    ValueError
        For a band out of the limits or no design within SI_MAX_PERIODS.

    """
    with single_threaded_blas():
        return _design_si(zeta, vtol, lo, hi, starts)


def _duration_guess(vtol, lo, hi):
    """
    First duration (rad) the LP search tries: a rough fit of SI durations (undamped).

    Only where the search starts (the secant on the LP optimum takes it from there):
    about (0.57 + 1.57 ln(hi / lo)) periods at vtol 5 %, longer for smaller vtol.
    """
    scale = (vtol / 0.05)
    periods = 0.57 * scale ** -0.09 + 1.57 * scale ** -0.25 * math.log(hi / lo)
    return 2.0 * math.pi * max(periods, 0.45)


def _lp_search(zeta, vtol, lo, hi, upper):
    """
    LP designs near the shortest feasible grid duration: feasible ones first (shortest first).

    A secant on log(LP optimum / vtol) over the duration, from ``upper`` (a known feasible
    duration: a start that meets the band) or :func:`_duration_guess`, until the optimum is
    within _LP_WINDOW (times vtol) or _LP_TRIES LPs were solved. Returns a list of
    (duration, optimum, grid amplitudes, grid times).
    """
    ratios = np.linspace(lo, hi, _LP_SAMPLES)
    longest = SI_MAX_PERIODS * 2.0 * math.pi
    duration = min(0.97 * upper if upper else _duration_guess(vtol, lo, hi), longest)
    tried = []
    target = math.log(0.95 * vtol)
    for _ in range(_LP_TRIES):
        found = _lp(zeta, duration, ratios)
        value = found[0] if found is not None else math.inf
        if found is not None:
            tried.append((duration, value, found[1], found[2]))
        if _LP_WINDOW[0] * vtol <= value <= _LP_WINDOW[1] * vtol:
            break
        feasible = [item for item in tried if item[1] <= vtol]
        infeasible = [item for item in tried if item[1] > vtol]
        if feasible and infeasible:
            high = min(feasible, key=lambda item: item[0])
            below = [item for item in infeasible if item[0] < high[0]]
            if not below:
                break
            low = max(below, key=lambda item: item[0])
            if high[0] - low[0] < 1e-3 * high[0]:
                break
            x = (math.log(low[1]) - target) / (math.log(low[1]) - math.log(high[1]))
            duration = low[0] + min(max(x, 0.1), 0.9) * (high[0] - low[0])
        elif len(tried) >= 2:
            (t0, v0, _, _), (t1, v1, _, _) = sorted(tried, key=lambda item: item[0])[-2:] \
                if not feasible else sorted(tried, key=lambda item: item[0])[:2]
            slope = (math.log(v1) - math.log(v0)) / (t1 - t0) if t1 != t0 else 0.0
            anchor = (t1, v1) if not feasible else (t0, v0)
            step = (target - math.log(anchor[1])) / slope if slope < 0.0 else math.nan
            factor = 1.0 + step / anchor[0] if math.isfinite(step) else math.nan
            factor = 1.3 if not feasible and not factor > 1.0 else factor
            factor = 0.85 if feasible and not factor < 1.0 else factor
            duration = anchor[0] * min(max(factor, 0.7), 1.5)
        elif feasible:
            duration *= 0.85
        else:
            duration *= 1.25
        if duration > longest:
            if any(item[0] >= longest for item in tried):
                break
            duration = longest
    if not any(item[1] <= _LP_WINDOW[1] * vtol for item in tried):
        return []
    # Nearest the target optimum first.
    return sorted(tried, key=lambda item: abs(math.log(item[1]) - target))


def _design_si(zeta, vtol, lo, hi, starts):
    if not SI_MIN_RATIO <= lo < hi <= SI_MAX_RATIO:
        raise ValueError(f'the SI band [{lo:g}, {hi:g}] omega_n must satisfy {SI_MIN_RATIO:g} '
                         f'<= lo < hi <= {SI_MAX_RATIO:g}')
    if hi / lo > SI_MAX_BAND_RATIO:
        raise ValueError(f'the SI band [{lo:g}, {hi:g}] omega_n is wider than hi/lo = '
                         f'{SI_MAX_BAND_RATIO:g}, the widest this design searches')
    starts = [(np.asarray(a, float), np.asarray(t, float)) for a, t in starts]
    # A start that meets the band stays a candidate: SI is never longer than it.
    meeting = [(a, t) for a, t in starts
               if _verified_worst(a, t, zeta, lo, hi) <= vtol * (1.0 + _RTOL)]
    # The search ignores the starts, so a design with starts is never longer than one without.
    grid = _lp_search(zeta, vtol, lo, hi, None)
    if not grid and not meeting:
        raise ValueError(f'no SI shaper keeps V <= {vtol:g} on [{lo:g}, {hi:g}] omega_n '
                         f'within {SI_MAX_PERIODS:g} periods; raise vtol or narrow the band')
    results = []

    def verified(a, t):
        worst = _verified_worst(a, t, zeta, lo, hi)
        if worst <= vtol * (1.0 + _RTOL) and np.all(a > 0.0):
            results.append((float(t[-1]), worst, a, t))
            return True
        return False

    # The exact refinement from the LP design nearest the shortest feasible duration (then
    # from the next one, unless the first ran out of steps: the next would cost as much).
    for _, _, grid_a, grid_t in grid[:2]:
        try:
            if verified(*refine_train(zeta, vtol, *_merge_grid(grid_a, grid_t), lo, hi)):
                break
        except RefineFailed as error:
            if error.exhausted:
                break
    if not results and grid:
        # No refinement converged: the shortest grid design that verifies.
        _grid_design(zeta, vtol, lo, hi, grid, verified)
    shortest = min((item[0] for item in results), default=math.inf)
    for a, t in meeting:
        # A start shorter than what the LP led to: refined itself (it stays a candidate).
        if float(t[-1]) < shortest:
            try:
                verified(*refine_train(zeta, vtol, a, t, lo, hi))
            except RefineFailed:
                pass
            results.append((float(t[-1]), _verified_worst(a, t, zeta, lo, hi), a, t))
    if not results:
        raise ValueError(f'the SI design for [{lo:g}, {hi:g}] omega_n at vtol={vtol:g} did '
                         'not verify between its samples; try a slightly larger vtol')
    duration, worst, a, t = min(results, key=lambda item: (item[0], item[1]))
    return SIDesign(a, t, worst)


def _grid_design(zeta, vtol, lo, hi, grid, verified, tries=12):
    """
    Fallback: the shortest grid design that verifies between its samples (LP bisection).

    An LP optimum <= vtol cos(pi / DIRECTIONS) keeps V <= vtol at the LP's samples; the
    shortest such duration is bracketed from the search's LPs and bisected to 0.2 %. A band
    maximum above vtol between the samples joins them (a cutting plane) and the LP is solved
    again at that duration.
    """
    ratios = [np.linspace(lo, hi, _LP_SAMPLES)]
    limit = vtol * math.cos(math.pi / DIRECTIONS)
    longest = SI_MAX_PERIODS * 2.0 * math.pi
    solved = {item[0]: (item[1], item[2], item[3]) for item in grid}

    def lp(duration):
        if duration not in solved:
            found = _lp(zeta, duration, ratios[0])
            solved[duration] = (math.inf, None, None) if found is None else found
        return solved[duration]

    high = _bisect(solved, lp, limit, longest, tries)
    if high is None:
        return
    # Polish: the grid refined fourfold around the design's impulses (fractions of the
    # duration), bisected again from there.
    value, amplitudes, times = lp(high)
    spacing = float(np.min(np.diff(times))) / high
    support = times[amplitudes > 1e-9] / high
    fractions = np.unique(np.clip(np.concatenate(
        [support + spacing * k / 4.0 for k in range(-3, 4)] + [[0.0, 1.0]]), 0.0, 1.0))
    fine = {}

    def lp_fine(duration):
        if duration not in fine:
            found = _lp(zeta, duration, ratios[0], fractions, _POLISH_DIRECTIONS)
            fine[duration] = (math.inf, None, None) if found is None else found
        return fine[duration]

    fine_limit = vtol * math.cos(math.pi / _POLISH_DIRECTIONS)
    lp_fine(high)
    lp_fine(0.97 * high)
    polished = _bisect(fine, lp_fine, fine_limit, longest, tries)
    for table, solve, top, bound in ((fine, lp_fine, polished, fine_limit),
                                     (solved, lp, high, limit)):
        if top is not None and _verify_lp(zeta, vtol, lo, hi, table, solve, top, bound,
                                          longest, verified, ratios):
            return


def _bisect(solved, lp, limit, longest, tries):
    """Return the shortest duration with an LP optimum <= limit (``solved`` bisected, 0.2 %)."""
    feasible = [d for d, item in solved.items() if item[0] <= limit]
    high = min(feasible, default=None)
    while high is None:
        duration = min(1.25 * max(solved), longest)
        if lp(duration)[0] <= limit:
            high = duration
        elif duration >= longest:
            return None
    below = [d for d, item in solved.items() if d < high and item[0] > limit]
    low = max(below, default=0.8 * high)
    for _ in range(tries):
        if high - low <= 2e-3 * high:
            break
        middle = 0.5 * (low + high)
        if lp(middle)[0] <= limit:
            high = middle
        else:
            low = middle
    return high


def _verify_lp(zeta, vtol, lo, hi, solved, lp, high, limit, longest, verified, ratios):
    """Verify the LP design at ``high`` (or up to 4 % longer) between its samples; True if."""
    for _ in range(8):
        value, amplitudes, times = lp(high)
        if value <= limit:
            keep = amplitudes > 1e-12
            a, t = amplitudes[keep], times[keep]
            a, t = a / a.sum(), t - t[0]
            if verified(a, t):
                return True
            # Between the samples above vtol: those maxima become samples too.
            points, values, _ = band_maxima(zeta, a, t, lo, hi)
            ratios[0] = np.unique(np.concatenate((ratios[0], points[values > vtol])))
            solved.clear()
        else:
            high = min(1.005 * high, longest)
    return False
