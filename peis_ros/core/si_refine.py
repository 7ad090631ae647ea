"""
Exact refinement of a specified-insensitivity (SI) train: shortest duration, solver precision.

Pure numpy, no ROS; dimensionless as in :mod:`peis_ros.core.si` (time ``tau = t omega_n``,
frequency ``r = omega / omega_n``). The problem: minimize ``tau_N`` over the amplitudes
``A_1..A_{N-1}`` (``A_N = 1 - sum``) and times ``tau_2..tau_N`` (``tau_1 = 0``) subject to
``c(r) = log V(r) - log vtol <= 0`` on the band. At a solution some band edges and some interior
maxima of V touch vtol (the active set); with ``S(r) = sum_i A_i exp(r lam tau_i)``,
``lam = zeta + j sqrt(1 - zeta^2)`` and ``log V = Re log S - zeta r tau_N``, every first and
second derivative is analytic (Re of the derivatives of ``log S``).

1. A trust-region SQP (Byrd-Omojokun steps, l1 merit, exact Hessian of the Lagrangian) on the
   working set of maxima, started from the band's local maxima near the highest; a maximum
   that rises above vtol joins the working set. An interior maximum follows the train (1-D
   Newton in r), so its constraint's Hessian carries the envelope term.
2. Once close, Newton on the KKT conditions of the active set (the train, the interior peak
   frequencies and the multipliers): quadratic convergence to ``|c| < 1e-12``.
3. Active-set corrections: a negative multiplier leaves, a maximum above vtol joins, and the
   system is solved again. An SQP that runs into a nearly vanished impulse (or two nearly
   coinciding) restarts without it; the whole refinement gives up after STEP_BUDGET SQP
   iterations and KKT systems (the caller then falls back to a verified grid design).

Every step is plain numpy (small dense solves under one BLAS thread, see
:func:`peis_ros.core.si.single_threaded_blas`), so a refinement is a pure function of its start.
"""

import math

import numpy as np

__all__ = ['refine_train', 'band_maxima', 'band_worst', 'RefineFailed', 'STEP_BUDGET']

# KKT residual below which Newton has converged (log V and the stationarity are O(1)).
_KKT_TOL = 1e-12
# Trust-region SQP: stop (and polish) when the null-space gradient and the violation are small.
_SQP_STATIONARITY = 1e-4
_SQP_VIOLATION = 1e-6
# A maximum above vtol by this factor joins the working set during the SQP.
_JOIN_FACTOR = 1.02
# The initial working set: band maxima at least this fraction of the highest.
_START_FRACTION = 0.5
# SQP iterations plus KKT systems a refinement may spend (see refine_train): converging ones
# spend 10 to 60 on the docs' auto table (one 165, one 455), failing ones thousands.
STEP_BUDGET = 200
# A stuck refinement drops an impulse below this fraction of the largest, or merges two
# closer than this fraction of the duration.
_VANISHING = 0.1
_MERGING = 0.02
# An inadmissible SQP step with an impulse below this fraction of the largest (or a gap below
# this fraction of the duration) ends the SQP there: the impulse is dropped (or merged).
_BLOCKED = 0.01


class _Budget:
    """A count of the refinement's expensive steps (SQP iterations, KKT systems): fail fast."""

    def __init__(self, limit):
        self.limit = limit
        self.spent = 0

    def spend(self, count=1):
        self.spent += count
        if self.spent > self.limit:
            raise RefineFailed('step budget exhausted', exhausted=True)


class RefineFailed(Exception):
    """The refinement did not converge from this start (the caller tries another)."""

    def __init__(self, message, last=None, exhausted=False):
        super().__init__(message)
        # The last admissible iterate (amplitudes, times), where there was one.
        self.last = last
        # True where it ran out of its step budget (another start would likely cost as much).
        self.exhausted = exhausted


def _lam(zeta):
    return complex(zeta, math.sqrt(1.0 - zeta * zeta))


def _r_derivatives(zeta, a, t, r):
    """Return c, dc/dr, d2c/dr2 of c = log V at the frequencies ``r`` (without log vtol)."""
    lam = _lam(zeta)
    e = np.exp(r[:, None] * lam * t)
    ae = a * e
    s0 = ae.sum(axis=1)
    s1 = (ae * t).sum(axis=1) * lam
    s2 = (ae * t * t).sum(axis=1) * (lam * lam)
    q1 = s1 / s0
    return (np.log(np.abs(s0)) - zeta * r * t[-1], q1.real - zeta * t[-1],
            (s2 / s0 - q1 * q1).real)


def _vibration(zeta, a, t, r):
    lam = _lam(zeta)
    return np.abs(np.sum(a * np.exp(np.asarray(r, float)[:, None] * (lam * t - zeta * t[-1])),
                         axis=1))


def band_maxima(zeta, a, t, lo, hi, newton=8):
    """
    Return the band's local maxima of V: frequencies, values, interior flags.

    The edges come first and count only where V decreases into the band (a local maximum of V
    restricted to it); interior maxima are located on a grid fine for the train's duration,
    then by Newton on dc/dr = 0 within their grid bracket.
    """
    return _scan(zeta, a, t, lo, hi, newton)[:3]


def band_worst(zeta, a, t, lo, hi):
    """
    Return ``(V, r)``: the largest V on [lo, hi] and where (``r = omega / omega_n``).

    The largest of the scan's samples and of its maxima refined by Newton (to machine
    precision in r), so never below what the samples show.
    """
    points, values, _, r, v = _scan(zeta, a, t, lo, hi, 8)
    i = int(np.argmax(v))
    if values.size and values.max() > v[i]:
        k = int(np.argmax(values))
        return float(values[k]), float(points[k])
    return float(v[i]), float(r[i])


def _scan(zeta, a, t, lo, hi, newton):
    """band_maxima's points, values and flags, and the scan's samples (r, V)."""
    samples = int(min(4000, max(300, math.ceil(60.0 * (hi - lo) * t[-1] / (2.0 * math.pi)))))
    r = np.linspace(lo, hi, samples)
    v = _vibration(zeta, a, t, r)
    i = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] > v[2:])) + 1
    left, right, p = r[i - 1], r[i + 1], r[i].copy()
    for _ in range(newton if p.size else 0):
        _, c1, c2 = _r_derivatives(zeta, a, t, p)
        concave = c2 < 0.0
        moved = np.clip(p + np.where(concave, -c1 / np.where(concave, c2, -1.0), 0.0),
                        left, right)
        # Converged (quadratically, from within a grid step): no further Newton step.
        done = np.all(np.abs(moved - p) <= 1e-14 * np.abs(p))
        p = moved
        if done:
            break
    _, slope, _ = _r_derivatives(zeta, a, t, np.array([lo, hi]))
    edges = [r0 for r0, keep in ((lo, slope[0] < 0.0), (hi, slope[1] > 0.0)) if keep]
    points = np.concatenate((edges, p))
    interior = np.concatenate((np.zeros(len(edges), bool), np.ones(p.size, bool)))
    return points, _vibration(zeta, a, t, points), interior, r, v


def _derivatives(zeta, a, t, r, hessian=True):
    """
    Return c_k = log V(r_k), its gradient and Hessian in z = (A_1..A_{N-1}, tau_2..tau_N, r).

    Full variables (A_1..A_N, tau_1..tau_N, r) first, reduced by A_N = 1 - sum, tau_1 = 0.
    """
    n = a.size
    lam = _lam(zeta)
    rc = r[:, None]
    e = np.exp(rc * lam * t)
    ae = a * e
    s0 = ae.sum(axis=1)
    m = 2 * n + 1
    ds = np.empty((r.size, m), complex)
    ds[:, :n] = e
    ds[:, n:2 * n] = ae * (rc * lam)
    ds[:, 2 * n] = (ae * t).sum(axis=1) * lam
    dl = ds / s0[:, None]
    c = np.log(np.abs(s0)) - zeta * r * t[-1]
    dc = dl.real.copy()
    dc[:, 2 * n - 1] -= zeta * r
    dc[:, 2 * n] -= zeta * t[-1]
    g = np.empty((r.size, 2 * n - 1))
    g[:, :n - 1] = dc[:, :n - 1] - dc[:, n - 1:n]
    g[:, n - 1:2 * n - 2] = dc[:, n + 1:2 * n]
    g[:, 2 * n - 2] = dc[:, 2 * n]
    if not hessian:
        return c, g, None
    h = np.zeros((r.size, m, m), complex)
    i = np.arange(n)
    rl = rc * lam
    h[:, i, n + i] = h[:, n + i, i] = rl * e
    h[:, n + i, n + i] = ae * rl * rl
    h[:, i, 2 * n] = h[:, 2 * n, i] = lam * t * e
    h[:, n + i, 2 * n] = h[:, 2 * n, n + i] = ae * lam * (1.0 + rl * t)
    h[:, 2 * n, 2 * n] = (ae * t * t).sum(axis=1) * lam * lam
    d2 = (h / s0[:, None, None] - dl[:, :, None] * dl[:, None, :]).real
    d2[:, 2 * n - 1, 2 * n] -= zeta
    d2[:, 2 * n, 2 * n - 1] -= zeta
    keep = np.concatenate((np.arange(n - 1), np.arange(n + 1, 2 * n + 1)))
    hz = d2[:, keep][:, :, keep]
    hz[:, :, :n - 1] -= d2[:, keep, n - 1][:, :, None]
    hz[:, :n - 1, :] -= d2[:, n - 1, keep][:, None, :]
    hz[:, :n - 1, :n - 1] += d2[:, n - 1, n - 1][:, None, None]
    return c, g, hz


def _unpack(y, n):
    a = np.empty(n)
    a[:-1] = y[:n - 1]
    a[-1] = 1.0 - y[:n - 1].sum()
    return a, np.concatenate(([0.0], y[n - 1:]))


def _admissible(a, t):
    return bool(np.all(a > 0.0) and np.all(np.diff(t) > 0.0))


def _locate(zeta, a, t, p, lo, hi):
    """Interior maxima followed from ``p``: 1-D Newton on dc/dr = 0, steps capped, in band."""
    for _ in range(6):
        _, c1, c2 = _r_derivatives(zeta, a, t, p)
        concave = c2 < 0.0
        step = np.clip(np.where(concave, -c1 / np.where(concave, c2, -1.0), 0.0), -0.02, 0.02)
        p = np.clip(p + step, lo, hi)
        if np.all(np.abs(step) < 1e-13):
            break
    return p


def _constraints(zeta, log_vtol, y, n, points, interior, lo, hi):
    """c, gradient G and Hessians H (in y) of the working set, interior maxima re-located."""
    a, t = _unpack(y, n)
    ny = 2 * n - 2
    r = np.array(points, float)
    if interior.any():
        r[interior] = _locate(zeta, a, t, r[interior], lo, hi)
    c, g, h = _derivatives(zeta, a, t, r)
    hy = h[:, :ny, :ny].copy()
    if interior.any():
        hr = h[interior, :ny, ny]
        hrr = h[interior, ny, ny]
        # The maximum moves with y: d2c/dy2 = H_yy - H_yr H_ry / H_rr (H_rr < 0 at a maximum).
        hy[interior] -= (hr[:, :, None] * hr[:, None, :]
                         / np.where(hrr < 0.0, hrr, -1e300)[:, None, None])
    return c - log_vtol, g[:, :ny], hy, r


def _trust_region_solve(b, g, radius):
    """Return argmin g.w + w.b.w / 2 over |w| <= radius (eigen-decomposition, secular equation)."""
    if g.size == 0:
        return g
    lam, q = np.linalg.eigh(b)
    gq = q.T @ g
    if lam[0] > 0.0:
        w = -gq / lam
        if np.linalg.norm(w) <= radius:
            return q @ w
    # The shift past -lam[0] relative to the largest |eigenvalue|, lam[0]'s included: 1e-12
    # of lam[-1] alone is lost in rounding when lam[0] is far more negative (lam + low = 0).
    low = max(0.0, -lam[0]) + 1e-12 * max(1.0, abs(lam[0]), abs(lam[-1]))
    g2 = gq * gq
    if math.sqrt(float(np.sum(g2 / (lam + low) ** 2))) < radius:
        # The hard case: the rest of the radius along the lowest eigenvector.
        w = -gq / (lam + low)
        w[0] = 0.0
        w[0] = math.sqrt(max(radius * radius - float(w @ w), 0.0))
        return q @ w
    # Newton on 1 / |w(x)| = 1 / radius from the left (More and Sorensen): monotone.
    x = low
    for _ in range(30):
        inverse = lam + x
        norm2 = float(np.sum(g2 / inverse ** 2))
        norm = math.sqrt(norm2)
        step = (norm - radius) / radius * norm2 / float(np.sum(g2 / inverse ** 3))
        x += step
        if abs(step) <= 1e-12 * max(x, 1e-300):
            break
    return q @ (-gq / (lam + x))


def _kkt_newton(zeta, log_vtol, a, t, points, interior, mu, budget, iterations=40):
    """
    Newton on the KKT conditions of the active set; (a, t, points, mu) or RefineFailed.

    Unknowns: y, the interior peak frequencies, the multipliers. Equations: e_T + G^T mu = 0,
    c_k = 0, dc/dr = 0 at the interior peaks.
    """
    n = a.size
    ny = 2 * n - 2
    points = np.array(points, float)
    k = points.size
    ki = np.flatnonzero(interior)
    nk = ki.size
    free = ny + np.arange(nk)

    def unpack(z):
        aa, tt = _unpack(z[:ny], n)
        rr = points.copy()
        rr[ki] = z[ny:ny + nk]
        return aa, tt, rr, z[ny + nk:]

    def system(z):
        budget.spend()
        aa, tt, rr, m = unpack(z)
        c, g, h = _derivatives(zeta, aa, tt, rr)
        f = np.empty(ny + nk + k)
        f[:ny] = g[:, :ny].T @ m
        f[ny - 1] += 1.0
        f[ny:ny + nk] = g[ki, ny]
        f[ny + nk:] = c - log_vtol
        jac = np.zeros((f.size, f.size))
        jac[:ny, :ny] = np.einsum('k,kij->ij', m, h[:, :ny, :ny])
        jac[:ny, free] = m[ki] * h[ki, :ny, ny].T
        jac[:ny, ny + nk:] = g[:, :ny].T
        jac[ny:ny + nk, :ny] = h[ki, ny, :ny]
        jac[free, free] = h[ki, ny, ny]
        jac[ny + nk:, :ny] = g[:, :ny]
        jac[ny + nk + ki, free] = g[ki, ny]
        return f, jac

    z = np.concatenate((a[:-1], t[1:], points[ki], mu))
    f, jac = system(z)
    norm = np.linalg.norm(f)
    for _ in range(iterations):
        if norm < _KKT_TOL:
            return unpack(z)
        try:
            step = np.linalg.solve(jac, -f)
        except np.linalg.LinAlgError:
            raise RefineFailed('singular KKT system') from None
        scale = 1.0
        while True:
            zn = z + scale * step
            aa, tt, _, _ = unpack(zn)
            if _admissible(aa, tt):
                fn, jn = system(zn)
                normn = np.linalg.norm(fn)
                if normn < norm * (1.0 - 1e-4 * scale) or normn < _KKT_TOL:
                    break
            scale *= 0.5
            if scale < 1e-4:
                raise RefineFailed('KKT Newton stalled')
        z, f, jac, norm = zn, fn, jn, normn
    raise RefineFailed('KKT Newton did not converge')


def _sqp(zeta, log_vtol, a, t, points, interior, lo, hi, budget, iterations=80):
    """
    Trust-region SQP on the working set; (a, t, points, mu, interior) near the KKT point.

    Returns as soon as Newton on the KKT conditions converges from the iterate (with positive
    multipliers), or when the SQP itself is within _SQP_STATIONARITY/_SQP_VIOLATION.
    """
    n = a.size
    ny = 2 * n - 2
    vtol = math.exp(log_vtol)
    y = np.concatenate((a[:-1], t[1:]))
    points = np.array(points, float)
    interior = np.array(interior, bool)
    e_t = np.zeros(ny)
    e_t[-1] = 1.0
    radius, penalty = 0.3, 1.0
    c, g, h, points = _constraints(zeta, log_vtol, y, n, points, interior, lo, hi)
    mu = np.linalg.lstsq(g.T, -e_t, rcond=None)[0]
    for _ in range(iterations):
        budget.spend()
        k = points.size
        w = np.einsum('k,kij->ij', mu, h)
        basis = np.linalg.qr(g.T, mode='complete')[0][:, k:]
        stationarity = np.linalg.norm(basis.T @ e_t) if basis.shape[1] else 0.0
        violation = np.max(np.abs(c))
        a_now, t_now = _unpack(y, n)
        if stationarity < _SQP_STATIONARITY and violation < _SQP_VIOLATION:
            return a_now, t_now, points, mu, interior
        if stationarity < 1e-3 and np.min(mu, initial=0.0) < 0.0 and k > 1:
            # Stationary on the working set with a negative multiplier: that constraint
            # holds the duration up instead of down, it leaves the working set.
            keep = np.arange(k) != int(np.argmin(mu))
            points, interior = points[keep], interior[keep]
            c, g, h, points = _constraints(zeta, log_vtol, y, n, points, interior, lo, hi)
            mu = np.linalg.lstsq(g.T, -e_t, rcond=None)[0]
            radius = max(radius, 0.05)
            continue
        if stationarity < 0.1 and violation < 0.02 and np.all(mu > 0.0):
            try:
                found = _kkt_newton(zeta, log_vtol, a_now, t_now, points, interior, mu,
                                    budget, 10)
                if np.all(found[3] > 0.0):
                    return found + (interior,)
            except RefineFailed:
                if budget.spent > budget.limit:
                    raise
        # Byrd-Omojokun: a normal step towards the constraints, then the tangential one.
        normal = np.linalg.lstsq(g, -c, rcond=None)[0]
        length = np.linalg.norm(normal)
        if length > 0.8 * radius:
            normal *= 0.8 * radius / length
            length = 0.8 * radius
        tangent = _trust_region_solve(basis.T @ w @ basis, basis.T @ (e_t + w @ normal),
                                      math.sqrt(max(radius * radius - length * length, 0.0)))
        d = normal + basis @ tangent
        drop = np.sum(np.abs(c)) - np.sum(np.abs(c + g @ d))
        model = d[-1] + 0.5 * d @ w @ d
        penalty = max(penalty, 1.2 * np.max(np.abs(mu)) + 0.01)
        if drop > 0.0 and model > 0.0:
            penalty = max(penalty, model / (0.7 * drop))
        predicted = -model + penalty * drop
        yn = y + d
        an, tn = _unpack(yn, n)
        ratio = -1.0
        if _admissible(an, tn):
            cn, gn, hn, pn = _constraints(zeta, log_vtol, yn, n, points, interior, lo, hi)
            merit = y[-1] + penalty * np.sum(np.abs(c))
            actual = merit - (yn[-1] + penalty * np.sum(np.abs(cn)))
            ratio = actual / predicted if predicted > 0.0 else -1.0
        elif (np.min(a_now) < _BLOCKED * np.max(a_now)
              or np.min(np.diff(t_now)) < _BLOCKED * t_now[-1]):
            # The step leaves the admissible set through an impulse that is nearly gone (or
            # two that nearly coincide): shrinking the region would only creep to that bound.
            raise RefineFailed('an impulse vanishes', (a_now, t_now))
        step = np.linalg.norm(d)
        if ratio > 0.75 and step > 0.9 * radius:
            radius *= 2.0
        elif ratio < 0.25:
            radius = 0.25 * step
        if ratio > 0.1:
            y, c, g, h, points = yn, cn, gn, hn, pn
            # A maximum outside the working set that rises above vtol joins it.
            cand, values, flags = band_maxima(zeta, an, tn, lo, hi, newton=1)
            new = [i for i in range(cand.size) if values[i] > vtol * _JOIN_FACTOR
                   and np.min(np.abs(points - cand[i])) > 1e-3]
            if new and points.size + len(new) <= ny:
                points = np.concatenate((points, cand[new]))
                interior = np.concatenate((interior, flags[new]))
                c, g, h, points = _constraints(zeta, log_vtol, y, n, points, interior, lo, hi)
            mu = np.linalg.lstsq(g.T, -e_t, rcond=None)[0]
        if radius < 1e-10:
            raise RefineFailed('trust region collapsed', _unpack(y, n))
    raise RefineFailed('SQP did not converge', _unpack(y, n))


def _start_set(values, n):
    """Return the indices of the band maxima the working set starts with (the highest first)."""
    order = np.argsort(-values, kind='stable')
    chosen = [i for i in order if values[i] >= _START_FRACTION * values[order[0]]]
    return np.array(chosen[:2 * n - 2], dtype=int)


def _one_impulse_less(a, t):
    """Return the train without its vanishing impulse (or its closest two merged), or None."""
    if a.size <= 2:
        return None
    smallest = int(np.argmin(a))
    gaps = np.diff(t)
    closest = int(np.argmin(gaps))
    if a[smallest] < _VANISHING * np.max(a):
        a, t = np.delete(a, smallest), np.delete(t, smallest)
    elif gaps[closest] < _MERGING * t[-1]:
        a = a.copy()
        a[closest] += a[closest + 1]
        t = t.copy()
        t[closest] = (a[closest] * t[closest] + a[closest + 1] * t[closest + 1]) / a[closest]
        a, t = np.delete(a, closest + 1), np.delete(t, closest + 1)
    else:
        return None
    return a / a.sum(), t - t[0]


def refine_train(zeta, vtol, amplitudes, times, lo, hi, rounds=12, steps=STEP_BUDGET):
    """
    Return the locally shortest train near the start (amplitudes, times) with V <= vtol.

    Raises RefineFailed where it does not converge from this start, or within ``steps`` SQP
    iterations and KKT systems (converging refinements take far fewer; a start that needs
    more leads nowhere: the caller's fallback is cheaper). The result's every band maximum is
    <= vtol (1 + 1e-9), its active ones equal vtol to ~1e-12.
    """
    a = np.array(amplitudes, float)
    t = np.array(times, float)
    if a.size < 2:
        raise RefineFailed('fewer than two impulses')
    log_vtol = math.log(vtol)
    budget = _Budget(steps)
    points, values, interior = band_maxima(zeta, a, t, lo, hi)
    chosen = _start_set(values, a.size)
    points, interior = points[chosen], interior[chosen]
    feasible, seen = [], set()
    for _ in range(rounds):
        try:
            a1, t1, r1, mu, interior = _sqp(zeta, log_vtol, a, t, points, interior, lo, hi,
                                            budget)
        except RefineFailed as error:
            # Stuck against a bound: an impulse vanishing (or two merging) means the
            # solution has one impulse less; start again without it.
            if budget.spent > budget.limit:
                break
            fewer = _one_impulse_less(*error.last) if error.last is not None else None
            if fewer is None:
                raise
            a, t = fewer
            points, values, interior = band_maxima(zeta, a, t, lo, hi)
            chosen = _start_set(values, a.size)
            points, interior = points[chosen], interior[chosen]
            continue
        try:
            a, t, points, mu = _kkt_newton(zeta, log_vtol, a1, t1, r1, interior, mu, budget)
        except RefineFailed:
            if budget.spent > budget.limit:
                break
            raise
        inside = ~interior | ((points > lo) & (points < hi))
        if not inside.all():
            # An interior maximum left the band: the edge takes its place.
            points = np.where(inside, points, np.where(points <= lo, lo, hi))
            interior = interior & inside
            continue
        cand, values, flags = band_maxima(zeta, a, t, lo, hi)
        over = [i for i in range(cand.size) if values[i] > vtol * (1.0 + 1e-9)
                and np.min(np.abs(points - cand[i])) > 1e-7]
        if not over:
            feasible.append((float(t[-1]), a, t))
            if np.min(mu) >= 0.0:
                return a, t
            # Feasible, but a negative multiplier says it can be shorter without that one.
            signature = tuple(np.round(points, 6))
            if signature in seen:
                break
            seen.add(signature)
            keep = np.arange(points.size) != int(np.argmin(mu))
            points, interior = points[keep], interior[keep]
            continue
        points = np.concatenate((points, cand[over]))
        interior = np.concatenate((interior, flags[over]))
    if feasible:
        # The active set cycles (a degenerate optimum): the shortest feasible KKT point of a
        # working set found on the way.
        _, a, t = min(feasible, key=lambda item: item[0])
        return a, t
    if budget.spent > budget.limit:
        raise RefineFailed('step budget exhausted', exhausted=True)
    raise RefineFailed('active set did not settle')
