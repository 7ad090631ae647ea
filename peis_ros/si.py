"""
Specified-insensitivity (SI) shapers: the shortest positive impulse train with V <= vtol on a band.

Pure numpy/scipy, no ROS (Singhose, Derezinski and Singer 1996; formulation in
/work/shared/EXACT-EI-SI.md). Dimensionless as in :mod:`peis_ros.ei_exact`: time
``tau = t omega_n``, frequency ``r = omega / omega_n``, V(r) as there.

1. For a fixed duration T, impulses on a time grid over [0, T]: minimizing the largest V over
   band samples is a linear program once ``|c| <= v`` is replaced by ``Re(c e^{j theta}) <= v``
   for ``DIRECTIONS`` angles (it under-reads |c| by at most cos(pi / DIRECTIONS)).
2. Bisection on T for the shortest grid design whose LP optimum is <= vtol.
3. Continuous refinement: the grid impulses (neighbouring grid points merged) are the start of
   a nonlinear program, minimize t_N subject to V <= vtol at the band samples and at every
   local maximum of V on the band (found again after each round), amplitudes >= 0, sum 1,
   times ordered (SLSQP with analytic gradients). The result is checked on a fine grid of the
   band: V <= vtol (1 + 1e-6) everywhere.
Further starts (e.g. a known shaper that meets the band) can be given; the shortest verified
design wins.

Limits: the band must lie in [SI_MIN_RATIO, SI_MAX_RATIO] omega_n with hi / lo <=
SI_MAX_BAND_RATIO; durations up to SI_MAX_PERIODS undamped periods are searched; beyond, a
clear error.
"""

import math
from typing import NamedTuple, Sequence, Tuple

import numpy as np
from scipy import optimize

__all__ = ['SIDesign', 'design_si', 'SI_MAX_PERIODS', 'SI_MAX_BAND_RATIO', 'SI_MIN_RATIO',
           'SI_MAX_RATIO', 'DIRECTIONS', 'SI_DESCRIPTION']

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
# Band samples of the LP and of the nonlinear program.
_LP_SAMPLES = 30
_NLP_SAMPLES = 30
_CHECK_SAMPLES = 2001
# Bisection steps on the LP's duration (the refinement makes the result grid-independent).
_BISECTIONS = 3
_RTOL = 1e-6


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


def _vibration(amplitudes, times, zeta, ratios):
    return np.abs(_matrix(zeta, np.asarray(times, float), np.asarray(ratios, float))
                  @ amplitudes)


def _lp(zeta, duration, ratios):
    """LP optimum (v, amplitudes, times) of the grid design of ``duration``."""
    count = max(int(math.ceil(_GRID_PER_PERIOD * duration / (2.0 * math.pi))), 4)
    times = np.linspace(0.0, duration, count + 1)
    h = _matrix(zeta, times, ratios)
    theta = 2.0 * math.pi * np.arange(DIRECTIONS) / DIRECTIONS
    rows = (np.exp(1j * theta)[:, None, None] * h[None]).real.reshape(-1, times.size)
    a_ub = np.hstack((rows, -np.ones((rows.shape[0], 1))))
    b_ub = np.zeros(rows.shape[0])
    a_eq = np.hstack((np.ones((1, times.size)), np.zeros((1, 1))))
    c = np.zeros(times.size + 1)
    c[-1] = 1.0
    result = optimize.linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0],
                              bounds=[(0.0, None)] * times.size + [(0.0, None)],
                              method='highs')
    if result.status != 0:
        return None
    return float(result.x[-1]), result.x[:-1], times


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
        out_t.append(float(np.dot(a, times[i:j + 1]) / a.sum()))
        i = j + 1
    out_t = np.array(out_t)
    out_t -= out_t[0]
    out_a = np.array(out_a)
    return out_a / out_a.sum(), out_t


def _band_maxima(amplitudes, times, zeta, lo, hi, samples=400):
    """Frequencies of the local maxima of V on [lo, hi] (and the edges), refined."""
    r = np.linspace(lo, hi, samples)
    v = _vibration(amplitudes, times, zeta, r)
    inner = v[1:-1]
    found = [lo, hi]
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for k in np.flatnonzero((inner >= v[:-2]) & (inner >= v[2:])) + 1:
        a, b = r[k - 1], r[k + 1]
        # 30 golden steps: the maximum's frequency to 1e-6 of a grid step.
        for _ in range(30):
            m1, m2 = b - golden * (b - a), a + golden * (b - a)
            v1, v2 = _vibration(amplitudes, times, zeta, [m1, m2])
            if v1 < v2:
                a = m1
            else:
                b = m2
        found.append(0.5 * (a + b))
    return np.array(found)


def _refine(zeta, vtol, amplitudes, times, lo, hi):
    """Minimize t_N with V <= vtol on the band (SLSQP); the train or None."""
    n = times.size
    if n < 2:
        return None
    s = math.sqrt(1.0 - zeta * zeta)
    lam = complex(zeta, s)
    period = 2.0 * math.pi
    base = np.linspace(lo, hi, _NLP_SAMPLES)
    scale = 1.0 / (vtol * vtol)
    x = np.concatenate((amplitudes, times[1:]))
    # Times bounded near the start's duration (the objective only shortens a feasible start;
    # an infeasible one may need a little more room).
    longest = 1.25 * float(times[-1])
    extra = _band_maxima(amplitudes, times, zeta, lo, hi)
    for _ in range(4):
        ratios = np.concatenate((base, extra))

        def split(x):
            return x[:n], np.concatenate(([0.0], x[n:]))

        def vib_constraint(x, ratios=ratios):
            a, t = split(x)
            d = _matrix(zeta, t, ratios) @ a
            # Scaled to O(1): 1 - (V / vtol)^2 >= 0.
            return 1.0 - (d.real ** 2 + d.imag ** 2) * scale

        def vib_jacobian(x, ratios=ratios):
            a, t = split(x)
            g = _matrix(zeta, t, ratios)
            d = g @ a
            jac = np.empty((ratios.size, x.size))
            jac[:, :n] = -2.0 * (d.conjugate()[:, None] * g).real
            dd_dt = ratios[:, None] * lam * a[1:] * g[:, 1:]
            dd_dt[:, -1] -= zeta * ratios * d
            jac[:, n:] = -2.0 * (d.conjugate()[:, None] * dd_dt).real
            return jac * scale

        order = np.zeros((n - 1, x.size))
        for i in range(n - 1):
            order[i, n + i] = 1.0
            if i:
                order[i, n + i - 1] = -1.0
        objective = np.zeros(x.size)
        objective[-1] = 1.0
        constraints = [
            {'type': 'ineq', 'fun': vib_constraint, 'jac': vib_jacobian},
            {'type': 'eq', 'fun': lambda x: np.array([np.sum(x[:n]) - 1.0]),
             'jac': lambda x: np.concatenate((np.ones(n), np.zeros(n - 1)))[None, :]},
            {'type': 'ineq', 'fun': lambda x: order @ x, 'jac': lambda x: order},
        ]
        result = optimize.minimize(
            lambda x: x[-1] / period, x, jac=lambda x: objective / period, method='SLSQP',
            bounds=[(0.0, 1.0)] * n + [(0.0, longest)] * (n - 1), constraints=constraints,
            options={'maxiter': 100, 'ftol': 1e-13})
        if not np.all(np.isfinite(result.x)):
            return None
        x = result.x
        a, t = split(x)
        extra = _band_maxima(a, t, zeta, lo, hi)
        worst = np.max(_vibration(a, t, zeta, extra))
        if worst <= vtol * (1.0 + 0.1 * _RTOL):
            break
    return _clean(*split(x))


def _clean(amplitudes, times):
    """Drop vanishing impulses, merge coinciding ones, renormalize; (amplitudes, times)."""
    keep = amplitudes > 1e-10
    a, t = amplitudes[keep], times[keep]
    order = np.argsort(t, kind='stable')
    a, t = a[order], t[order]
    merged_a, merged_t = [a[0]], [t[0]]
    for ai, ti in zip(a[1:], t[1:]):
        if ti - merged_t[-1] <= 1e-9 * max(t[-1], 1.0):
            merged_a[-1] += ai
        else:
            merged_a.append(ai)
            merged_t.append(ti)
    merged_t = np.array(merged_t) - merged_t[0]
    merged_a = np.array(merged_a)
    return merged_a / merged_a.sum(), merged_t


def _verified_worst(amplitudes, times, zeta, lo, hi):
    ratios = np.linspace(lo, hi, _CHECK_SAMPLES)
    extra = _band_maxima(amplitudes, times, zeta, lo, hi)
    return float(max(np.max(_vibration(amplitudes, times, zeta, ratios)),
                     np.max(_vibration(amplitudes, times, zeta, extra))))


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
    if not SI_MIN_RATIO <= lo < hi <= SI_MAX_RATIO:
        raise ValueError(f'the SI band [{lo:g}, {hi:g}] omega_n must satisfy {SI_MIN_RATIO:g} '
                         f'<= lo < hi <= {SI_MAX_RATIO:g}')
    if hi / lo > SI_MAX_BAND_RATIO:
        raise ValueError(f'the SI band [{lo:g}, {hi:g}] omega_n is wider than hi/lo = '
                         f'{SI_MAX_BAND_RATIO:g}, the widest this design searches')
    lp_ratios = np.linspace(lo, hi, _LP_SAMPLES)
    period = 2.0 * math.pi
    longest = SI_MAX_PERIODS * period
    starts = [(np.asarray(a, float), np.asarray(t, float)) for a, t in starts]
    best = None
    # Shortest feasible grid duration: bracketed by the shortest start that meets the band
    # (its duration is feasible), else by doubling from about a ZV shaper's half period;
    # then bisected.
    meeting = [t[-1] for a, t in starts if _verified_worst(a, t, zeta, lo, hi)
               <= vtol * (1.0 + _RTOL)]
    duration = min(meeting) if meeting else 0.9 * math.pi
    while True:
        found = _lp(zeta, duration, lp_ratios)
        if found is not None and found[0] <= vtol:
            best = (duration, found)
            break
        if duration >= longest:
            break
        duration = min(2.0 * duration, longest)
    if best is None and not meeting:
        raise ValueError(f'no SI shaper keeps V <= {vtol:g} on [{lo:g}, {hi:g}] omega_n '
                         f'within {SI_MAX_PERIODS:g} periods; raise vtol or narrow the band')
    if best is not None:
        low, high = 0.5 * best[0], best[0]
        for _ in range(_BISECTIONS):
            middle = 0.5 * (low + high)
            found = _lp(zeta, middle, lp_ratios)
            if found is not None and found[0] <= vtol:
                high, best = middle, (middle, found)
            else:
                low = middle
    candidates = ([_merge_grid(best[1][1], best[1][2])] if best is not None else []) + starts
    results = []
    for amplitudes, times in candidates:
        tries = [(amplitudes, times)]
        refined = _refine(zeta, vtol, amplitudes, times, lo, hi)
        if refined is not None:
            tries.insert(0, refined)
            if _verified_worst(*refined, zeta, lo, hi) > vtol * (1.0 + _RTOL):
                # Not converged onto the band yet: one more refinement from where it ended.
                again = _refine(zeta, vtol, *refined, lo, hi)
                if again is not None:
                    tries.insert(0, again)
        for a, t in tries:
            worst = _verified_worst(a, t, zeta, lo, hi)
            if worst <= vtol * (1.0 + _RTOL) and np.all(a > 0.0):
                results.append((float(t[-1]), worst, a, t))
                break
    if not results:
        # The grid design itself, one grid step longer, always verifies on the LP samples;
        # between samples it may not: report honestly.
        raise ValueError(f'the SI design for [{lo:g}, {hi:g}] omega_n at vtol={vtol:g} did '
                         'not verify between its samples; try a slightly larger vtol')
    duration, worst, a, t = min(results, key=lambda item: (item[0], item[1]))
    return SIDesign(a, t, worst)
