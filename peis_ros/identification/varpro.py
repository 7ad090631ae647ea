"""
The fits: variable projection of the output-only and the input-output models, and their errors.

Output only (:func:`fit_output`, :func:`output_modes`): Levenberg-Marquardt on the projected
residual with Kaufman's Jacobian; input-output (:func:`fit_input_output`,
:func:`input_output_modes`): scipy's least_squares over the filtered-command columns. Each pair
returns the refined poles, then the modes with their standard errors and Wald statistics (step
3 of :mod:`peis_ros.identification.identify`).
"""

import math

import numpy as np
from peis_ros.identification.modes import make_mode, omega_n_zeta
from scipy import linalg, optimize

__all__ = ['mode_columns', 'fit_output', 'output_modes', 'fit_input_output',
           'input_output_modes']

_MAX_ITERATIONS = 60


# --------------------------------------------------------------------------------------------
# Output only: variable projection with Kaufman's Jacobian.

def mode_columns(t: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Columns exp(sigma t) cos(w t), exp(sigma t) sin(w t) of every pole (sigma, w)."""
    columns = np.empty((t.size, 2 * len(poles)))
    for m, (sigma, omega) in enumerate(poles):
        envelope = np.exp(sigma * t)
        columns[:, 2 * m] = envelope * np.cos(omega * t)
        columns[:, 2 * m + 1] = envelope * np.sin(omega * t)
    return columns


def _solve(columns: np.ndarray, y: np.ndarray):
    q, r = linalg.qr(columns, mode='economic', check_finite=False)
    coefficients = linalg.solve_triangular(r, q.T @ y, check_finite=False)
    residual = y - columns @ coefficients
    return coefficients, residual, q, r


def fit_output(t, y, basis, poles):
    """Refine poles (M x 2, sigma and omega) of the output-only model; return the fit state."""
    poles = np.array(poles, dtype=float).reshape(-1, 2)
    m = len(poles)
    sigma_limit = 50.0 / max(t[-1], 1e-12)
    omega_limit = math.pi / (t[1] - t[0]) if t.size > 1 else math.inf

    def evaluate(p):
        columns = np.hstack([mode_columns(t, p), basis])
        coefficients, residual, q, r = _solve(columns, y)
        return columns, coefficients, residual, q, r

    state = evaluate(poles)
    rss = float(state[2] @ state[2])
    damping = 1e-3
    for _ in range(_MAX_ITERATIONS):
        columns, coefficients, residual, q, _ = state
        jac = np.empty((t.size, 2 * m))
        for k in range(m):
            a, b = coefficients[2 * k], coefficients[2 * k + 1]
            cos, sin = columns[:, 2 * k], columns[:, 2 * k + 1]
            jac[:, 2 * k] = t * (a * cos + b * sin)
            jac[:, 2 * k + 1] = t * (b * cos - a * sin)
        jac -= q @ (q.T @ jac)
        normal = jac.T @ jac
        gradient = jac.T @ residual
        diagonal = np.diag(normal).copy()
        diagonal[diagonal <= 0] = 1.0
        improved = False
        for _ in range(12):
            try:
                step = linalg.solve(normal + damping * np.diag(diagonal), gradient,
                                    assume_a='pos', check_finite=False)
            except (linalg.LinAlgError, ValueError):
                damping *= 10.0
                continue
            trial = poles + step.reshape(-1, 2)
            if np.any(trial[:, 0] > sigma_limit) or np.any(trial[:, 1] <= 0.0) or \
                    np.any(trial[:, 1] >= omega_limit) or \
                    not np.all(np.isfinite(trial)):
                damping *= 10.0
                continue
            try:
                trial_state = evaluate(trial)
            except (linalg.LinAlgError, ValueError):
                damping *= 10.0
                continue
            trial_rss = float(trial_state[2] @ trial_state[2])
            if trial_rss <= rss:
                converged = rss - trial_rss <= 1e-12 * max(rss, 1e-300) or np.all(
                    np.abs(step) <= 1e-10 * (np.abs(poles.ravel()) + 1e-6))
                poles, state, rss = trial, trial_state, trial_rss
                damping = max(damping / 5.0, 1e-9)
                improved = True
                break
            damping *= 8.0
        if not improved or converged:
            break
    return poles, state, rss


def output_modes(t, y, basis, poles, state, rss, rate, tolerance):
    """Return per-mode (IdentifiedMode, significance) from a converged output-only fit."""
    columns, coefficients, residual, q, r = state
    m = len(poles)
    n, k_linear = columns.shape
    dof = max(n - k_linear - 2 * m, 1)
    variance = rss / dof
    # Full Jacobian: linear columns and the pole derivatives of the model.
    jac = np.empty((n, 2 * m))
    for k in range(m):
        a, b = coefficients[2 * k], coefficients[2 * k + 1]
        cos, sin = columns[:, 2 * k], columns[:, 2 * k + 1]
        jac[:, 2 * k] = t * (a * cos + b * sin)
        jac[:, 2 * k + 1] = t * (b * cos - a * sin)
    full = np.hstack([columns, jac])
    try:
        covariance = variance * linalg.pinvh(full.T @ full)
    except (linalg.LinAlgError, ValueError):
        covariance = np.full((full.shape[1],) * 2, np.inf)
    r_inverse = linalg.solve_triangular(r, np.eye(r.shape[0]), check_finite=False)
    linear_covariance = r_inverse @ r_inverse.T
    modes = []
    for k in range(m):
        sigma, omega = poles[k]
        wn, zeta = omega_n_zeta(sigma, omega)
        a, b = coefficients[2 * k], coefficients[2 * k + 1]
        amplitude = math.hypot(a, b)
        i_s, i_w = k_linear + 2 * k, k_linear + 2 * k + 1
        c_pole = covariance[np.ix_([i_s, i_w], [i_s, i_w])]
        g_wn = np.array([sigma / wn, omega / wn])
        g_zeta = np.array([-omega ** 2 / wn ** 3, sigma * omega / wn ** 3])
        wn_se = math.sqrt(max(float(g_wn @ c_pole @ g_wn), 0.0))
        zeta_se = math.sqrt(max(float(g_zeta @ c_pole @ g_zeta), 0.0))
        c_amp = covariance[np.ix_([2 * k, 2 * k + 1], [2 * k, 2 * k + 1])]
        g_amp = np.array([a, b]) / amplitude if amplitude > 0 else np.zeros(2)
        amplitude_se = math.sqrt(max(float(g_amp @ c_amp @ g_amp), 0.0))
        block = linear_covariance[2 * k:2 * k + 2, 2 * k:2 * k + 2]
        try:
            wald = float(np.array([a, b]) @ linalg.solve(block, np.array([a, b]))) / variance
        except (linalg.LinAlgError, ValueError):
            wald = 0.0
        modes.append(make_mode(wn, zeta, amplitude, omega, wn_se, zeta_se, amplitude_se,
                               wald, rate, tolerance))
    return modes


# --------------------------------------------------------------------------------------------
# Input-output: variable projection over filtered-command columns.

def _shift(x: np.ndarray, k: int) -> np.ndarray:
    if k == 0:
        return x
    out = np.zeros_like(x)
    out[k:] = x[:-k]
    return out


def _io_columns(u, t, poles, period, shared, basis):
    """Columns of the input-output model for poles (M x 2 continuous); index ranges per mode."""
    # scipy.signal (with scipy.stats) is imported here, not with the module: it is about 40 % of
    # the shaper node's start-up imports (schema -> identify -> varpro), and only a fit needs it.
    from scipy import signal
    columns = []
    ranges = []
    for sigma, omega in poles:
        lam = np.exp(complex(sigma, omega) * period)
        den = [1.0, -2.0 * lam.real, abs(lam) ** 2]
        w = signal.lfilter([1.0], den, u)
        start = len(columns)
        columns += [_shift(w, 1), _shift(w, 2), _shift(w, 3)]
        envelope = np.exp(sigma * t)
        columns += [envelope * np.cos(omega * t), envelope * np.sin(omega * t)]
        ranges.append((start, len(columns)))
    matrix = np.column_stack(columns + [shared, basis]) if columns else np.hstack([shared,
                                                                                  basis])
    return matrix, ranges


def _lstsq(matrix, y):
    coefficients, _, rank, _ = linalg.lstsq(matrix, y, lapack_driver='gelsd',
                                            check_finite=False)
    return coefficients, y - matrix @ coefficients, rank


def fit_input_output(u, y, t, period, shared, basis, poles):
    poles = np.array(poles, dtype=float).reshape(-1, 2)
    scale = np.abs(poles).ravel() + 1e-3

    def residual(x):
        p = (x * scale).reshape(-1, 2)
        matrix, _ = _io_columns(u, t, p, period, shared, basis)
        return _lstsq(matrix, y)[1]

    result = optimize.least_squares(residual, poles.ravel() / scale, method='lm',
                                    x_scale='jac', xtol=1e-10, ftol=1e-12, gtol=1e-12,
                                    max_nfev=60 * (poles.size + 1))
    poles = (result.x * scale).reshape(-1, 2)
    jac = result.jac / scale[None, :]
    return poles, result.fun, jac


def input_output_modes(u, y, t, period, shared, basis, poles, residual, jac, rate, tolerance):
    n = y.size
    matrix, ranges = _io_columns(u, t, poles, period, shared, basis)
    coefficients, _, rank = _lstsq(matrix, y)
    rss = float(residual @ residual)
    dof = max(n - rank - 2 * len(poles), 1)
    variance = rss / dof
    try:
        covariance = variance * linalg.pinvh(jac.T @ jac)
    except (linalg.LinAlgError, ValueError):
        covariance = np.full((jac.shape[1],) * 2, np.inf)
    modes = []
    for k, (sigma, omega) in enumerate(poles):
        wn, zeta = omega_n_zeta(sigma, omega)
        c_pole = covariance[2 * k:2 * k + 2, 2 * k:2 * k + 2]
        g_wn = np.array([sigma / wn, omega / wn])
        g_zeta = np.array([-omega ** 2 / wn ** 3, sigma * omega / wn ** 3])
        wn_se = math.sqrt(max(float(g_wn @ c_pole @ g_wn), 0.0))
        zeta_se = math.sqrt(max(float(g_zeta @ c_pole @ g_zeta), 0.0))
        lo, hi = ranges[k]
        part = matrix[:, lo:hi] @ coefficients[lo:hi]
        amplitude = float(np.max(np.abs(part)))
        keep = np.ones(matrix.shape[1], dtype=bool)
        keep[lo:hi] = False
        reduced_rss = float(np.sum(_lstsq(matrix[:, keep], y)[1] ** 2))
        wald = max(reduced_rss - rss, 0.0) / variance
        modes.append(make_mode(wn, zeta, amplitude, omega, wn_se, zeta_se, math.nan, wald,
                               rate, tolerance))
    return modes, matrix @ coefficients, matrix, coefficients, ranges
