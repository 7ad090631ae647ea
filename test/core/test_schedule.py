"""Tests of peis_ros.core.schedule: the laws against their closed forms, refusals, shaping."""

import math

import numpy as np
from peis_ros.core.discrete import discretize
from peis_ros.core.schedule import OMEGA_N_MAX, PENDULUM_AMPLITUDE_POWER, pendulum_frequency
from peis_ros.core.schedule import phase_spaced, Schedule, ScheduleError, shape_scheduled
from peis_ros.core.shapers import make_shaper, pei, zvd
import pytest


def test_pendulum_is_sqrt_g_over_length_plus_offset():
    schedule = Schedule('pendulum', offset=0.25, gravity=9.81)
    for length in (0.1, 0.5, 2.0, 37.0):
        mode = schedule.evaluate(length)
        assert mode.omega_n == pytest.approx(math.sqrt(9.81 / (length + 0.25)), rel=1e-15)
        assert mode.zeta is None and not mode.clamped


def test_linear_is_a_plus_b_x():
    schedule = Schedule('linear', a=12.0, b=-0.5)
    for x in (-3.0, 0.0, 7.5, 20.0):
        assert schedule.evaluate(x).omega_n == pytest.approx(12.0 - 0.5 * x, rel=1e-15)


def test_table_interpolates_linearly_and_hits_its_breakpoints():
    schedule = Schedule('table', x=(0.5, 1.0, 2.0), omega_n=(4.0, 3.0, 2.0),
                        zeta=(0.02, 0.04, 0.08))
    for x, omega, zeta in zip(schedule.x, schedule.omega_n, schedule.zeta):
        mode = schedule.evaluate(x)
        assert (mode.omega_n, mode.zeta, mode.clamped) == (omega, zeta, False)
    mode = schedule.evaluate(1.25)
    assert mode.omega_n == pytest.approx(3.0 - 0.25, rel=1e-15)
    assert mode.zeta == pytest.approx(0.04 + 0.25 * 0.04, rel=1e-15)
    assert np.interp(0.8, schedule.x, schedule.omega_n) == \
        pytest.approx(schedule.evaluate(0.8).omega_n, rel=1e-15)


def test_table_clamps_outside_and_says_so():
    schedule = Schedule('table', x=(0.5, 2.0), omega_n=(4.0, 2.0))
    low, high = schedule.evaluate(0.1), schedule.evaluate(9.0)
    assert (low.omega_n, low.clamped) == (4.0, True)
    assert (high.omega_n, high.clamped) == (2.0, True)
    assert 'outside the table [0.5, 2]' in high.note and 'clamped' in high.note
    assert schedule.evaluate(0.5).note == ''


def test_table_over_two_variables_is_bilinear():
    x, y = (0.0, 1.0, 3.0), (0.0, 2.0)
    grid = [[5.0, 6.0], [7.0, 9.0], [4.0, 4.0]]

    def reference(a, b):  # bilinear on the cell, written out
        i = 0 if a < 1.0 else 1
        s = (a - x[i]) / (x[i + 1] - x[i])
        t = b / 2.0
        return ((1 - s) * ((1 - t) * grid[i][0] + t * grid[i][1])
                + s * ((1 - t) * grid[i + 1][0] + t * grid[i + 1][1]))

    schedule = Schedule('table', x=x, y=y, omega_n=[v for row in grid for v in row])
    assert schedule.variables == 2
    for a, b in ((0.0, 0.0), (0.5, 1.0), (2.0, 0.5), (3.0, 2.0), (1.0, 1.5)):
        assert schedule.evaluate(a, b).omega_n == pytest.approx(reference(a, b), rel=1e-14)
    clamped = schedule.evaluate(5.0, -1.0)
    assert clamped.omega_n == 4.0 and clamped.clamped and 'x=5' in clamped.note \
        and 'y=-1' in clamped.note
    with pytest.raises(ScheduleError, match='two variables'):
        schedule.evaluate(1.0)


@pytest.mark.parametrize('kwargs, message', [
    ({'law': 'table', 'x': (1.0, 1.0, 2.0), 'omega_n': (1.0, 2.0, 3.0)}, 'strictly increasing'),
    ({'law': 'table', 'x': (2.0, 1.0), 'omega_n': (1.0, 2.0)}, 'strictly increasing'),
    ({'law': 'table', 'x': (1.0,), 'omega_n': (1.0,)}, 'at least 2'),
    ({'law': 'table', 'x': (1.0, 2.0), 'omega_n': (1.0,)}, 'has 1 values'),
    ({'law': 'table', 'x': (1.0, 2.0), 'omega_n': (1.0, 2.0), 'zeta': (0.1,)}, 'zeta has 1'),
    ({'law': 'table', 'x': (1.0, 2.0), 'omega_n': (1.0, 2e6)}, 'outside'),
    ({'law': 'table', 'x': (1.0, 2.0), 'omega_n': (1.0, 2.0), 'zeta': (0.1, 1.5)}, r'\[0, 1\)'),
    ({'law': 'table', 'x': (1.0, float('nan')), 'omega_n': (1.0, 2.0)}, 'finite'),
    ({'law': 'pendulum', 'gravity': 0.0}, 'gravity'),
    ({'law': 'spring'}, 'not one of'),
    ({'law': 'linear', 'minimum': 2.0, 'maximum': 1.0}, 'below'),
])
def test_bad_schedules_are_refused(kwargs, message):
    with pytest.raises(ScheduleError, match=message):
        Schedule(**kwargs)


@pytest.mark.parametrize('variable, message', [
    (float('nan'), 'not finite'), (float('inf'), 'not finite'), (-0.5, 'outside'),
    (2e6, 'outside'), ('long', 'not a number'),
])
def test_bad_variables_are_refused(variable, message):
    with pytest.raises(ScheduleError, match=message):
        Schedule('pendulum').evaluate(variable)


def test_pendulum_length_plus_offset_must_be_positive_and_frequency_in_range():
    with pytest.raises(ScheduleError, match='must be > 0'):
        Schedule('pendulum', offset=-1.0).evaluate(0.5)
    with pytest.raises(ScheduleError, match='must be > 0'):  # 0 m: an infinite frequency
        Schedule('pendulum').evaluate(0.0)
    with pytest.raises(ScheduleError, match='outside'):  # 1e-12 m: 3e6 rad/s
        Schedule('pendulum').evaluate(1e-12)
    with pytest.raises(ScheduleError, match='omega_n=-'):
        Schedule('linear', a=1.0, b=-1.0).evaluate(2.0)
    assert Schedule('linear', a=OMEGA_N_MAX).evaluate(0.0).omega_n == OMEGA_N_MAX


def _naive_scheduled(changes, u, sample_period):
    """y[k] = y[k-1] + sum_i c_i du[k - n_i], each du with the shaper of its arrival."""
    shapers = {k: discretize(train, sample_period) for k, train in changes}
    in_force, owner = None, []
    for k in range(len(u)):
        in_force = shapers.get(k, in_force)
        owner.append(in_force)
    y = np.empty_like(u)
    y[0] = u[0]
    du = np.diff(u, prepend=u[0])
    for k in range(1, len(u)):
        total = y[k - 1]
        for j in range(max(0, k - 2000), k + 1):
            shaper = owner[j]
            # the weight of du[j] delivered at step k: taps with delay k - j
            total += du[j] * shaper.weights[shaper.delays == k - j].sum()
        y[k] = total
    return y


def test_shape_scheduled_is_each_increment_by_its_own_shaper():
    rate = 200.0
    t = np.arange(900) / rate
    u = np.clip(t - 0.2, 0.0, 1.5) + 0.3 * np.sin(3.0 * t) * (t > 1.0)
    changes = [(0, pei(2, zeta=0.02, omega_n=6.0)), (250, pei(2, zeta=0.02, omega_n=9.0)),
               (260, zvd(zeta=0.05, omega_n=14.0)), (600, pei(1, zeta=0.0, omega_n=20.0))]
    shaped = shape_scheduled(changes, u, 1.0 / rate)
    np.testing.assert_allclose(shaped, _naive_scheduled(changes, u, 1.0 / rate), atol=1e-12)
    # Bumpless: a change alone never moves the output (the input held around it).
    held = np.where(t < 0.5, 0.0, 1.0)
    hold = shape_scheduled([(0, zvd(zeta=0.0, omega_n=10.0)), (400, zvd(zeta=0.0, omega_n=30.0))],
                           held, 1.0 / rate)
    assert np.all(hold[300:] == 1.0)


def test_shape_scheduled_per_axis_and_its_refusal():
    rate = 100.0
    u = np.column_stack([np.linspace(0.0, 1.0, 300), np.linspace(0.0, -2.0, 300)])
    changes = [(0, [zvd(zeta=0.0, omega_n=10.0), zvd(zeta=0.0, omega_n=20.0)]),
               (120, [zvd(zeta=0.0, omega_n=12.0), zvd(zeta=0.0, omega_n=20.0)])]
    shaped = shape_scheduled(changes, u, 1.0 / rate)
    for axis in range(2):
        alone = [(k, shapers[axis]) for k, shapers in changes]
        np.testing.assert_allclose(shaped[:, axis],
                                   _naive_scheduled(alone, u[:, axis], 1.0 / rate), atol=1e-12)
    with pytest.raises(ValueError, match='k = 0'):
        shape_scheduled([(5, zvd(zeta=0.0, omega_n=10.0))], u, 1.0 / rate)


def test_pendulum_frequency_is_sqrt_of_apparent_gravity_over_length():
    assert pendulum_frequency(2.0, gravity=9.81) == pytest.approx(math.sqrt(9.81 / 2.0))
    assert pendulum_frequency(1.5, -0.5, 9.81, 0.5) == pytest.approx(math.sqrt(10.31 / 2.0))
    np.testing.assert_allclose(pendulum_frequency(np.array([0.5, 2.0]), np.array([0.1, 0.2])),
                               np.sqrt((9.80665 - np.array([0.1, 0.2])) / [0.5, 2.0]))
    with pytest.raises(ScheduleError, match='L \\+ offset > 0'):
        pendulum_frequency(0.2, offset_m=-0.3)
    with pytest.raises(ScheduleError, match="L'' < g"):
        pendulum_frequency(1.0, 10.0)


def test_phase_spaced_keeps_a_constant_frequency_and_scales_with_it():
    train = pei(2, zeta=0.0, omega_n=3.0)
    same = phase_spaced(train, 3.0, lambda tau: np.full_like(tau, 3.0))
    np.testing.assert_allclose(same.times, train.times, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(same.amplitudes, train.amplitudes, rtol=1e-12)
    assert same.design['phase_spaced'] == 1.0
    double = phase_spaced(train, 3.0, lambda tau: np.full_like(tau, 6.0), amplitude_power=0.5)
    np.testing.assert_allclose(double.times, np.asarray(train.times) / 2, rtol=1e-9)
    np.testing.assert_allclose(double.amplitudes, train.amplitudes, rtol=1e-12)


def test_phase_spaced_times_solve_the_accumulated_phase_of_a_linear_frequency():
    # omega(tau) = w0 + c tau: phase w0 tau + c tau^2 / 2 = omega_design t_i.
    train = zvd(zeta=0.0, omega_n=2.0)
    w0, slope = 2.0, 0.3
    spaced = phase_spaced(train, 2.0, lambda tau: w0 + slope * tau, step_s=1e-4)
    phases = 2.0 * np.asarray(train.times)
    expected = (-w0 + np.sqrt(w0 ** 2 + 2 * slope * phases)) / slope
    np.testing.assert_allclose(spaced.times, expected, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize('rate', [-0.4, 0.25])
def test_phase_spaced_times_and_weights_of_a_hoisting_pendulum_closed_form(rate):
    # L = L0 + r tau, omega = sqrt(g / L): integral = (2 sqrt(g) / r) (sqrt(L) - sqrt(L0)),
    # so tau_i = ((sqrt(L0) + r phase_i / (2 sqrt(g)))^2 - L0) / r.
    gravity, start = 9.81, 2.0
    omega0 = math.sqrt(gravity / start)
    train = pei(2, zeta=0.0, omega_n=omega0)
    spaced = phase_spaced(train, omega0, lambda tau: pendulum_frequency(start + rate * tau,
                                                                        gravity=gravity),
                          amplitude_power=PENDULUM_AMPLITUDE_POWER['velocity'], step_s=1e-4)
    phases = omega0 * np.asarray(train.times)
    expected = ((math.sqrt(start) + rate * phases / (2 * math.sqrt(gravity))) ** 2
                - start) / rate
    np.testing.assert_allclose(spaced.times, expected, rtol=1e-7, atol=1e-9)
    weights = np.asarray(train.amplitudes) * ((start / (start + rate * expected)) ** 0.25)
    np.testing.assert_allclose(spaced.amplitudes, weights / weights.sum(), rtol=1e-7)
    assert math.fsum(spaced.amplitudes) == pytest.approx(1.0, abs=1e-12)


def _free_motion(omega, start_s, end_s, position, velocity, step_s=1e-3):
    """Integrate y'' + omega(t)^2 y = 0 by RK4; return (y, y')."""
    state = np.array([position, velocity], dtype=np.float64)

    def slope(t, s):
        return np.array([s[1], -omega(t) ** 2 * s[0]])

    t = start_s
    while t < end_s - 1e-12:
        h = min(step_s, end_s - t)
        k1 = slope(t, state)
        k2 = slope(t + h / 2, state + h / 2 * k1)
        k3 = slope(t + h / 2, state + h / 2 * k2)
        k4 = slope(t + h, state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return state


@pytest.mark.parametrize('channel', ['velocity', 'position'])
def test_phase_spaced_and_weighted_zv_cancels_a_hoisting_pendulum(channel):
    # The pendulum's offset y'' + Omega(t)^2 y = -a. A velocity step shaped by ZV is two
    # impulses of acceleration (each a step of y'); a position step, two impulse derivatives
    # (each a step of y). The rope shortens 2.0 -> 0.8 m at 0.4 m/s over the span.
    gravity, start, rate = 9.81, 2.0, -0.4

    def omega(t):
        return pendulum_frequency(start + rate * t, gravity=gravity)

    omega0 = omega(0.0)
    train = make_shaper('zv', zeta=0.0, omega_n=omega0)
    kick = [0.0, -1.0] if channel == 'velocity' else [-1.0, 0.0]

    def residual(shaper):
        state = np.zeros(2)
        times = list(shaper.times) + [3.0]
        for i, amplitude in enumerate(shaper.amplitudes):
            state = state + amplitude * np.array(kick)
            state = _free_motion(omega, times[i], times[i + 1], *state)
        # The amplitude of the free motion after the last impulse, as a step of y' (m/s).
        return math.hypot(state[0] * omega(3.0), state[1])

    instantaneous = residual(train)
    phase_only = residual(phase_spaced(train, omega0, omega))
    weighted = residual(phase_spaced(train, omega0, omega, PENDULUM_AMPLITUDE_POWER[channel]))
    wrong_sign = residual(phase_spaced(train, omega0, omega,
                                       -PENDULUM_AMPLITUDE_POWER[channel]))
    scale = 1.0 if channel == 'velocity' else omega0
    assert instantaneous > 0.05 * scale
    # Measured (instantaneous, phase only, weighted, wrong sign), per unit step: velocity
    # 0.164, 0.0467, 0.00168, 0.0935; position 0.404, 0.110, 0.00136, 0.219.
    assert phase_only < 0.5 * instantaneous
    assert weighted < 0.02 * instantaneous
    assert weighted < 0.05 * phase_only
    assert wrong_sign > 1.5 * phase_only


def test_phase_spaced_refuses_what_gives_no_shaper():
    train = zvd(zeta=0.0, omega_n=2.0)
    with pytest.raises(ScheduleError, match='omega_design'):
        phase_spaced(train, 0.0, lambda tau: np.full_like(tau, 2.0))
    with pytest.raises(ScheduleError, match='omega\\(0\\)'):
        phase_spaced(train, 2.0, lambda tau: np.full_like(tau, math.nan))
    with pytest.raises(ScheduleError, match='finite and > 0'):
        phase_spaced(train, 2.0, lambda tau: 2.0 - tau)
    with pytest.raises(ScheduleError, match='reaches only'):
        phase_spaced(train, 2.0, lambda tau: 2.0 / (1.0 + 10.0 * tau) ** 2)


def test_planned_frequency_follows_the_law_along_a_plan():
    from peis_ros.core.schedule import planned_frequency
    rope = Schedule('pendulum', gravity=9.81, offset=0.1)
    np.testing.assert_allclose(planned_frequency(rope, [1.9, 0.9], [0.0, 0.81]),
                               [math.sqrt(9.81 / 2.0), 3.0], rtol=1e-15)
    line = Schedule('linear', a=2.0, b=0.5)
    np.testing.assert_allclose(planned_frequency(line, [0.0, 4.0], [9.0, 9.0]), [2.0, 4.0])
    table = Schedule('table', x=[0.0, 1.0], omega_n=[2.0, 4.0])
    np.testing.assert_allclose(planned_frequency(table, [-1.0, 0.5, 3.0], [0, 0, 0]),
                               [2.0, 3.0, 4.0])  # clamped outside, as evaluate
    with pytest.raises(ScheduleError, match='outside its valid range'):
        planned_frequency(rope, [1.0, -0.5], [0.0, 0.0])
    with pytest.raises(ScheduleError, match="L'' < g"):
        planned_frequency(rope, [1.0], [10.0])
    with pytest.raises(ScheduleError, match='two variables'):
        planned_frequency(Schedule('table', x=[0, 1], y=[0, 1], omega_n=[1, 2, 3, 4]),
                          [0.5], [0.0])


def test_planned_shaper_is_phase_spaced_on_the_plan_held_past_its_end():
    from peis_ros.core.schedule import planned_shaper
    from peis_ros.core.trajectory import HermiteTrajectory
    rope = Schedule('pendulum', gravity=9.81)
    train = pei(2, zeta=0.0, omega_n=math.sqrt(9.81 / 2.0))
    omega = math.sqrt(9.81 / 2.0)
    # A plan that holds 2.0 m: the design itself, times and amplitudes.
    still = HermiteTrajectory(['hoist'], 0, [0, 10**9], [[2.0], [2.0]], [[0.0], [0.0]])
    same = planned_shaper(train, omega, rope, still, 0, 0.3, 0.5)
    np.testing.assert_allclose(same.times, train.times, rtol=0, atol=1e-9)
    np.testing.assert_allclose(same.amplitudes, train.amplitudes, rtol=0, atol=1e-12)
    # A cubic hoist 2.0 -> 0.5 m over 4 s: phase_spaced on sqrt((g - L'') / L) of it.
    hoist = HermiteTrajectory(['hoist'], 0, [0, 4 * 10**9], [[2.0], [0.5]], [[0.0], [0.0]])

    def smoothstep(tau):
        s = np.clip((1.0 + np.asarray(tau)) / 4.0, 0.0, 1.0)
        inside = (s > 0) & (s < 1)
        length = 2.0 - 1.5 * s * s * (3 - 2 * s)
        return pendulum_frequency(length, np.where(inside, -1.5 * (6 - 12 * s) / 16, 0.0),
                                  9.81)

    spaced = planned_shaper(train, omega, rope, hoist, 0, 1.0, -0.5)
    expected = phase_spaced(train, omega, smoothstep, -0.5)
    np.testing.assert_allclose(spaced.times, expected.times, rtol=0, atol=1e-9)
    np.testing.assert_allclose(spaced.amplitudes, expected.amplitudes, rtol=0, atol=1e-12)
    assert spaced.times[-1] < train.times[-1] - 0.5  # the rope shortens: the mode speeds up
