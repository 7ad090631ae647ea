"""
Tests of peis_ros.core.streaming: sample-by-sample shaping of increments, bumpless retuning.

Expected outputs come from independent models written here: np.convolve of the input with a
kernel built from the taps, and a literal increment-scheduling loop
(``y[k] = y[k-1] + sum_i c_i du[k - n_i]``, each increment with the shaper active when it
arrived).
"""

import math
import re

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from peis_ros.core.axis_shapers import per_axis_shapers
from peis_ros.core.discrete import DiscreteShaper, discretize
from peis_ros.core.shapers import ei, ImpulseTrain, pei, zv, zvd, ZVFactor
from peis_ros.core.streaming import shape_signal, StreamingShaper
import pytest

ZETA = 0.1
OMEGA_5HZ = 2.0 * math.pi * 5.0


def kernel_of(shaper):
    """Dense FIR kernel of a discrete shaper, built from its taps."""
    kernel = np.zeros(int(shaper.delays[-1]) + 1)
    for n, c in zip(shaper.delays, shaper.weights):
        kernel[n] += c
    return kernel


def convolve_offline(shaper, signal, initial):
    """``y[k] = sum_i c_i u[k - n_i]`` with ``u = initial`` before the first sample."""
    signal = np.asarray(signal, dtype=float).reshape(len(signal), -1)
    span = int(shaper.delays[-1])
    padded = np.vstack([np.broadcast_to(initial, (span, signal.shape[1])), signal])
    kernel = kernel_of(shaper)
    return np.stack([np.convolve(padded[:, j], kernel)[span:span + len(signal)]
                     for j in range(signal.shape[1])], axis=1)


def increment_reference(signal, schedule, initial):
    """
    Run the increment model literally: every increment scheduled with its own shaper.

    ``schedule`` maps a step index to the shaper active from that step on (key 0 needed).
    """
    signal = np.asarray(signal, dtype=float).reshape(len(signal), -1)
    longest = max(s.delays[-1] for s in schedule.values())
    pending = np.zeros((len(signal) + longest + 1, signal.shape[1]))
    previous = np.array(initial, dtype=float) * np.ones(signal.shape[1])
    output = previous.copy()
    result = np.empty_like(signal)
    shaper = schedule[0]
    for k, u in enumerate(signal):
        shaper = schedule.get(k, shaper)
        pending[k + shaper.delays] += np.outer(shaper.weights, u - previous)
        previous = u
        output = output + pending[k]
        result[k] = output
    return result


def stream(shaper, signal, sample_period, initial=None, schedule=None):
    """Run a StreamingShaper over ``signal`` (N, n), switching as ``schedule`` says."""
    signal = np.asarray(signal, dtype=float)
    s = StreamingShaper(shaper, sample_period, signal.shape[1], initial=initial)
    out = np.empty_like(signal)
    for k, u in enumerate(signal):
        if schedule and k in schedule and k > 0:
            s.set_shaper(schedule[k])
        out[k] = s.step(u)
    return out, s


def random_steps(rng, n_samples, n_axes, probability=0.3):
    """Return a piecewise-constant signal in [-1, 1]: random levels held for random times."""
    jumps = rng.random((n_samples, n_axes)) < probability
    levels = rng.uniform(-1.0, 1.0, (n_samples, n_axes))
    index = np.maximum.accumulate(np.where(jumps, np.arange(n_samples)[:, None], 0), axis=0)
    return np.take_along_axis(levels, index, axis=0)


def pei3(mode_hz=5.0, sample_period=0.01):
    return discretize(pei(3, 0.05, zeta=ZETA, omega_n=2.0 * math.pi * mode_hz), sample_period)


# ------------------------------------------------------------------------------------------
# Equality with offline convolution.

@pytest.mark.parametrize('mode_hz, rate_hz, n_axes',
                         [(5.0, 100, 1), (5.0, 50, 3), (0.5, 1000, 6)])
def test_streaming_equals_offline_convolution(mode_hz, rate_hz, n_axes):
    rng = np.random.default_rng(1)
    shaper = pei3(mode_hz, 1.0 / rate_hz)
    n_samples = 3 * shaper.span + 50
    signal = np.cumsum(rng.normal(0.0, 0.05, (n_samples, n_axes)), axis=0)
    signal /= max(1.0, np.abs(signal).max())
    signal[-shaper.span - 5:] = signal[-shaper.span - 6]  # end at rest
    out, s = stream(shaper, signal, 1.0 / rate_hz)
    expected = convolve_offline(shaper, signal, signal[0])
    assert np.abs(out - expected).max() < 1e-12
    offline = shape_signal(shaper, signal, 1.0 / rate_hz)
    assert np.abs(offline - expected).max() < 1e-12
    assert np.abs(offline - out).max() < 1e-12
    # At rest for a span: exactly the input, in both.
    assert out[-1].tobytes() == signal[-1].tobytes()
    assert offline[-1].tobytes() == signal[-1].tobytes()
    assert s.settled


def test_an_8000_sample_span_streams_exactly():
    shaper = pei3(0.25, 1e-3)
    assert shaper.span > 7900
    signal = np.zeros((shaper.span + 150, 2))
    signal[100:] = [1.0, -0.25]
    signal[200:] = [0.5, 0.25]
    out, s = stream(shaper, signal, 1e-3, initial=0.0)
    assert np.abs(out - convolve_offline(shaper, signal, 0.0)).max() < 1e-12
    assert not s.settled  # the last change was less than a span ago
    for _ in range(200):
        y = s.step(signal[-1])
    assert s.settled and y.tobytes() == signal[-1].tobytes()


def test_shape_signal_shapes_initial_and_methods():
    rng = np.random.default_rng(2)
    train = pei(2, 0.05, zeta=ZETA, omega_n=OMEGA_5HZ)
    signal = random_steps(rng, 300, 2)
    for method in ('exact', 'linear', 'round'):
        d = discretize(train, 0.01, method)
        out = shape_signal(train, signal, 0.01, discretization=method)
        assert out.shape == signal.shape
        assert np.abs(out - convolve_offline(d, signal, signal[0])).max() < 1e-12
        one = shape_signal(d, signal[:, 0], 0.01, initial=0.3)
        assert one.shape == (300,)
        assert np.abs(one - convolve_offline(d, signal[:, :1], 0.3)[:, 0]).max() < 1e-12
    # A non-product shaper and the identity.
    d = discretize(ei(zeta=ZETA, omega_n=OMEGA_5HZ), 0.01)
    assert np.abs(shape_signal(d, signal, 0.01)
                  - convolve_offline(d, signal, signal[0])).max() < 1e-12
    np.testing.assert_array_equal(shape_signal(ImpulseTrain.identity(), signal, 0.01), signal)


def test_shape_signal_refuses_bad_input():
    d = pei3()
    for signal in ([], np.zeros((3, 2, 2)), [1.0, math.nan], [[1.0], [math.inf]], 'abc'):
        with pytest.raises(ValueError):
            shape_signal(d, signal, 0.01)
    with pytest.raises(ValueError, match='sample_period'):
        shape_signal(d, [1.0, 2.0], 0.02)
    with pytest.raises(ValueError, match='initial'):
        shape_signal(d, np.zeros((4, 2)), 0.01, initial=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='discretization'):
        shape_signal(pei(1, zeta=0.1, omega_n=OMEGA_5HZ), [1.0], 0.01, discretization='x')
    with pytest.raises(ValueError):
        shape_signal(d, [1.0], 0.0)


# ------------------------------------------------------------------------------------------
# Bumpless retuning.

SWITCHES = {
    'pei3 -> zvd(1 Hz)': (pei3(), discretize(zvd(1, zeta=0.05, omega_n=2 * math.pi), 0.01)),
    'pei3 -> bypass': (pei3(), DiscreteShaper.identity(0.01)),
    'bypass -> pei3': (DiscreteShaper.identity(0.01), pei3()),
    'pei1(8 Hz) -> zv(1 Hz)': (discretize(pei(1, zeta=0.1, omega_n=2 * math.pi * 8), 0.01),
                               discretize(zv(zeta=0.0, omega_n=2 * math.pi), 0.01)),
}


def _ramp_and_step():
    ramp = np.clip((np.arange(220) - 20) / 50.0, 0.0, 1.0)[:, None]
    step = np.where(np.arange(220) >= 20, 1.0, 0.0)[:, None]
    return {'ramp': ramp, 'step': step}


def naive_kernel_swap(old, new, signal, switch):
    """Return the FIR of the old kernel until ``switch`` and of the new one after."""
    before = convolve_offline(old, signal, signal[0])
    after = convolve_offline(new, signal, signal[0])
    return np.vstack([before[:switch], after[switch:]])


@pytest.mark.parametrize('pair', sorted(SWITCHES))
@pytest.mark.parametrize('kind', ['ramp', 'step'])
def test_switch_is_bumpless_at_every_switch_time(pair, kind):
    old, new = SWITCHES[pair]
    signal = _ramp_and_step()[kind]
    largest_input_step = np.abs(np.diff(signal, axis=0)).max()
    largest_weight = max(old.weights.max(), new.weights.max())
    naive_jumps = []
    for switch in range(10, 120, 2):
        out, s = stream(old, signal, 0.01, schedule={switch: new})
        change = np.abs(np.diff(out, axis=0)).max()
        assert change <= 2.0 * largest_input_step + 1e-12
        if kind == 'step':
            # Each sample delivers one tap of the one shaper the step arrived under.
            assert change <= largest_weight * largest_input_step + 1e-12
        expected = increment_reference(signal, {0: old, switch: new}, signal[0])
        assert np.abs(out - expected).max() < 1e-12
        assert s.settled and out[-1].tobytes() == signal[-1].tobytes()
        naive = naive_kernel_swap(old, new, signal, switch)
        naive_jumps.append(np.abs(np.diff(naive, axis=0)).max())
    # A naive kernel swap jumps by a good fraction of the whole move (1.0) at some switch
    # times; the increment shaper never moves by more than two input steps.
    assert max(naive_jumps) > 0.25
    assert max(naive_jumps) > 5.0 * 2.0 * largest_input_step or kind == 'step'


def test_bypass_passes_new_increments_straight_through():
    s = StreamingShaper(pei3(), 0.01, 1, initial=0.0)
    for k in range(10):
        s.step(1.0)
    s.set_shaper(ImpulseTrain.identity())
    assert s.shaper.span == 0
    outputs = [s.step(1.0 + 0.1 * k) for k in range(60)]
    # The old step still finishes with the old weights (one old span), then y == u.
    assert not math.isclose(outputs[0], 1.0)
    assert outputs[-1] == 1.0 + 0.1 * 59
    assert s.settled


def test_setting_the_same_shaper_again_changes_nothing():
    rng = np.random.default_rng(4)
    signal = random_steps(rng, 200, 2)
    d = pei3()
    plain, _ = stream(d, signal, 0.01)
    again, _ = stream(d, signal, 0.01, schedule={k: d for k in range(1, 200, 3)})
    np.testing.assert_array_equal(plain, again)


shapers_100hz = [pei3(), pei3(2.0), DiscreteShaper.identity(0.01),
                 discretize(zvd(2, zeta=0.05, omega_n=2 * math.pi * 1.5), 0.01),
                 discretize(ei(zeta=0.1, omega_n=OMEGA_5HZ), 0.01),
                 discretize(pei(1, zeta=0.0, omega_n=2 * math.pi * 9), 0.01, 'round')]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n_axes=st.integers(1, 3),
       switches=st.lists(st.tuples(st.integers(1, 299), st.integers(0, len(shapers_100hz) - 1)),
                         max_size=8),
       first=st.integers(0, len(shapers_100hz) - 1))
def test_random_switch_sequences_match_the_increment_model(seed, n_axes, switches, first):
    rng = np.random.default_rng(seed)
    signal = random_steps(rng, 300, n_axes, probability=rng.uniform(0.02, 0.5))
    schedule = {0: shapers_100hz[first]}
    schedule.update({k: shapers_100hz[i] for k, i in switches})
    out, s = stream(schedule[0], signal, 0.01, initial=signal[0], schedule=schedule)
    expected = increment_reference(signal, schedule, signal[0])
    assert np.abs(out - expected).max() < 1e-12
    # Hold the last input: everything settles onto it exactly.
    longest = max(d.span for d in shapers_100hz)
    for _ in range(longest + 1):
        y = s.step(signal[-1])
    assert s.settled and y.tobytes() == signal[-1].tobytes()


# ------------------------------------------------------------------------------------------
# Exact settling on long streams.

def test_bit_exact_settling_after_a_million_random_steps():
    # 10^6 samples (calls of step) on 2 axes, the ring wrapped ~16000 times.
    shaper = pei3()
    n_samples, n_axes = 1_000_000, 2
    rng = np.random.default_rng(5)
    signal = random_steps(rng, n_samples, n_axes, probability=0.2)
    signal *= rng.uniform(1.0, 1e4, n_axes)  # unequal magnitudes, no pretty numbers
    # Plateaus longer than a span at random places, on all axes at once.
    starts = np.sort(rng.choice(n_samples // 200 - 1, 40, replace=False)) * 200 + 17
    for start in starts:
        signal[start:start + 100] = signal[start]
    s = StreamingShaper(shaper, 0.01, n_axes)
    out = np.empty_like(signal)
    step = s.step
    for k in range(n_samples):
        out[k] = step(signal[k])
    span = shaper.span
    for start in starts:
        # Constant since start, so settled once start + span is processed.
        end = start + 100
        assert out[start + span:end].tobytes() == signal[start + span:end].tobytes()
    for _ in range(span + 1):
        y = step(signal[-1])
    assert y.tobytes() == signal[-1].tobytes() and s.settled


# ------------------------------------------------------------------------------------------
# Properties over random shapers, rates and inputs.

@st.composite
def product_shapers(draw):
    """Draw a product of 1-4 ZV factors at a random usable rate (span <= ~400 samples)."""
    factors = [ZVFactor(2.0 * math.pi * draw(st.floats(0.5, 10.0)), draw(st.floats(0.0, 0.3)))
               for _ in range(draw(st.integers(1, 4)))]
    train = ImpulseTrain.from_factors(factors)
    shortest = min(f.delay for f in factors)
    rate_hz = draw(st.floats(1.0, 100.0 / train.duration * shortest)) / shortest
    rate_hz = max(rate_hz * (1 + 1e-9), 1.0 / shortest * (1 + 1e-9))
    method = draw(st.sampled_from(['exact', 'exact', 'linear', 'round']))
    return discretize(train, 1.0 / rate_hz, method)


def _inputs(draw, n_samples, n_axes):
    seed = draw(st.integers(0, 2 ** 32 - 1))
    return random_steps(np.random.default_rng(seed), n_samples, n_axes,
                        probability=draw(st.floats(0.01, 1.0)))


@settings(max_examples=60, deadline=None)
@given(shaper=product_shapers(), data=st.data(), a=st.floats(-3, 3), b=st.floats(-3, 3))
def test_linearity(shaper, data, a, b):
    n = 2 * shaper.span + 20
    x = _inputs(data.draw, n, 2)
    y = _inputs(data.draw, n, 2)
    sx, _ = stream(shaper, x, shaper.sample_period)
    sy, _ = stream(shaper, y, shaper.sample_period)
    sxy, _ = stream(shaper, a * x + b * y, shaper.sample_period)
    assert np.abs(sxy - (a * sx + b * sy)).max() < 1e-12 * (abs(a) + abs(b) + 1.0) * 10


@settings(max_examples=60, deadline=None)
@given(shaper=product_shapers(), data=st.data(), delay=st.integers(1, 50))
def test_time_invariance_for_a_fixed_shaper(shaper, data, delay):
    n = 2 * shaper.span + 20
    x = _inputs(data.draw, n, 1)
    delayed = np.vstack([np.repeat(x[:1], delay, axis=0), x])
    out, _ = stream(shaper, x, shaper.sample_period)
    out_delayed, _ = stream(shaper, delayed, shaper.sample_period)
    assert np.abs(out_delayed[delay:] - out).max() < 1e-12
    np.testing.assert_array_equal(out_delayed[:delay], np.repeat(x[:1], delay, axis=0))


@settings(max_examples=60, deadline=None)
@given(shaper=product_shapers(), data=st.data())
def test_settles_exactly_one_span_after_the_last_change(shaper, data):
    x = _inputs(data.draw, shaper.span + 30, 3)
    x[-1] = x[-2] + 0.5  # a change on the last sample
    s = StreamingShaper(shaper, shaper.sample_period, 3)
    for u in x:
        s.step(u)
    assert s.settled == (shaper.span == 0)
    for k in range(shaper.span):
        assert not s.settled
        y = s.step(x[-1])
    y = s.step(x[-1]) if shaper.span == 0 else y
    assert s.settled and y.tobytes() == x[-1].tobytes()
    np.testing.assert_array_equal(s.output, x[-1])


# ------------------------------------------------------------------------------------------
# The API: types, initial state, reset, errors.

def test_float_in_float_out_and_arrays_in_arrays_out():
    s = StreamingShaper(pei3(), 0.01)
    assert isinstance(s.step(1.0), float)
    assert isinstance(s.step(np.float64(2.0)), float)
    assert isinstance(s.step(3), float)
    y = s.step(np.array([4.0]))
    assert isinstance(y, np.ndarray) and y.shape == (1,)
    m = StreamingShaper(pei3(), 0.01, n_axes=3, initial=0.0)
    y = m.step([1, 2, 3])
    assert y.shape == (3,) and y.dtype == np.float64
    y[:] = 99.0  # the caller owns the returned array
    assert not np.any(m.output == 99.0)
    assert m.n_axes == 3 and m.sample_period == 0.01 and m.shaper == pei3()
    assert m.discretization == 'exact'


def test_starts_at_rest_at_the_first_sample_or_at_initial():
    s = StreamingShaper(pei3(), 0.01, n_axes=2)
    assert s.started is False and s.settled and np.all(np.isnan(s.output))
    assert s.step([3.0, -1.0]).tolist() == [3.0, -1.0]
    assert s.started is True and s.settled
    t = StreamingShaper(pei3(), 0.01, n_axes=2, initial=0.5)
    assert t.started and t.output.tolist() == [0.5, 0.5]
    y = t.step([3.0, -1.0])
    assert 0.5 < y[0] < 3.0 and -1.0 < y[1] < 0.5


def test_reset_rests_at_a_value():
    s = StreamingShaper(pei3(), 0.01, n_axes=2, initial=0.0)
    s.step([1.0, 1.0])
    assert not s.settled
    s.reset([2.0, 3.0])
    assert s.settled and s.output.tolist() == [2.0, 3.0]
    assert s.step([2.0, 3.0]).tolist() == [2.0, 3.0]
    s.reset(-1.0)
    assert s.step([-1.0, -1.0]).tolist() == [-1.0, -1.0]
    for value in ([1.0], [1.0, math.nan], 'x'):
        with pytest.raises(ValueError):
            s.reset(value)
    assert s.output.tolist() == [-1.0, -1.0]


def test_bad_input_raises_and_leaves_the_state_untouched():
    rng = np.random.default_rng(6)
    signal = random_steps(rng, 120, 2, 0.5)
    good = StreamingShaper(pei3(), 0.01, 2, initial=0.0)
    poked = StreamingShaper(pei3(), 0.01, 2, initial=0.0)
    for k, u in enumerate(signal):
        expected = good.step(u)
        if k % 7 == 3:
            for bad in ([math.nan, 0.0], [0.0, math.inf], [1.0], [1.0, 2.0, 3.0], 1.0,
                        'ab', [[1.0, 2.0]], None):
                with pytest.raises(ValueError):
                    poked.step(bad)
            assert poked.settled == good.settled
        np.testing.assert_array_equal(poked.step(u), expected)
    one = StreamingShaper(pei3(), 0.01, initial=0.0)
    for bad in (math.nan, math.inf, -math.inf, np.float64('nan')):
        with pytest.raises(ValueError, match='finite'):
            one.step(bad)
    assert one.step(0.0) == 0.0 and one.settled


def test_constructor_and_set_shaper_refuse_bad_arguments():
    d = pei3()
    for kwargs in ({'n_axes': 0}, {'n_axes': True}, {'n_axes': 1.5},
                   {'discretization': 'nearest'}, {'initial': [1.0, 2.0]},
                   {'initial': math.nan}):
        with pytest.raises(ValueError):
            StreamingShaper(d, 0.01, **kwargs)
    with pytest.raises(ValueError, match='sample_period'):
        StreamingShaper(d, 0.02)
    with pytest.raises(ValueError, match='too low'):
        StreamingShaper(pei(3, zeta=ZETA, omega_n=OMEGA_5HZ), 1.0 / 20)
    with pytest.raises(ValueError):
        StreamingShaper('pei', 0.01)
    s = StreamingShaper(d, 0.01, initial=0.0)
    s.step(1.0)
    with pytest.raises(ValueError, match='sample_period'):
        s.set_shaper(pei3(5.0, 0.02))
    with pytest.raises(ValueError):
        s.set_shaper(None)
    assert s.shaper == d
    # An ImpulseTrain is discretized with the streaming shaper's own method.
    r = StreamingShaper(d, 0.01, discretization='round')
    r.set_shaper(zvd(1, zeta=0.1, omega_n=OMEGA_5HZ))
    assert r.shaper.method == 'round'
    # Before the first sample: still waiting for it.
    assert not r.started and np.all(np.isnan(r.output))
    assert r.step(2.5) == 2.5 and r.settled


def test_many_retunings_between_short_and_long_shapers():
    # Switching to a longer shaper mid-move enlarges the history; the numbers stay right.
    rng = np.random.default_rng(7)
    long_, short = pei3(1.0), pei3(5.0)
    signal = rng.uniform(-1.0, 1.0, (1200, 2))
    schedule = {k: (long_ if (k // 50) % 2 else short) for k in range(0, 1200, 50)}
    out, s = stream(short, signal, 0.01, schedule=schedule)
    assert np.abs(out - increment_reference(signal, schedule, signal[0])).max() < 1e-12
    for _ in range(long_.span + 1):
        y = s.step(signal[-1])
    assert s.settled and y.tobytes() == signal[-1].tobytes()
    s.set_shaper(short)  # at rest: starts afresh with the new shaper
    assert s.step(signal[-1]).tobytes() == signal[-1].tobytes()
    assert np.abs(s.step([1.0, 1.0]) - (signal[-1] + short.weights[0] * (1.0 - signal[-1]))
                  ).max() < 1e-15


def test_signed_zero_and_huge_integers():
    s = StreamingShaper(pei3(), 0.01, 1)
    s.step(0.0)
    for _ in range(s.shaper.span + 1):
        s.step(0.0)
    assert s.settled
    # -0.0 equals 0.0: no move, still settled.
    assert s.step(-0.0) == 0.0 and s.settled
    with pytest.raises(ValueError, match='finite'):
        s.step(10 ** 400)
    with pytest.raises(ValueError, match='finite'):
        StreamingShaper(pei3(), 0.01, 2).step([1.0, 10 ** 400])
    assert s.settled and s.step(0.0) == 0.0


def test_every_refusal_says_exactly_why():
    """Each refusal's whole message: what was wrong, with the value and the expected shape."""
    def refused(message, call, *args, **kwargs):
        with pytest.raises(ValueError, match='^' + re.escape(message) + '$'):
            call(*args, **kwargs)

    d = pei3()
    refused('n_axes=0 must be an integer >= 1', StreamingShaper, d, 0.01, n_axes=0)
    refused("discretization='nearest' must be one of exact, linear, round", StreamingShaper,
            d, 0.01, discretization='nearest')
    refused('initial must be a scalar or have shape (1,), got shape (2,)', StreamingShaper,
            d, 0.01, initial=[1.0, 2.0])
    refused('initial must be finite, got nan', StreamingShaper, d, 0.01, initial=math.nan)
    refused("initial must be a number or an array of 1 numbers, got 'x'", StreamingShaper,
            d, 0.01, initial='x')
    refused('the discrete shaper was made for sample_period=0.01 s but this shaper runs at '
            '0.02 s; discretize it again', StreamingShaper, d, 0.02)
    refused("shaper must be an ImpulseTrain or a DiscreteShaper, got <class 'str'>",
            StreamingShaper, 'pei', 0.01)
    refused('2 shapers given for 3 axes: give one shaper, or one per axis', StreamingShaper,
            [d, d], 0.01, n_axes=3)
    s = StreamingShaper(d, 0.01, n_axes=2, initial=0.0)
    refused("value must be a number or an array of 2 numbers, got 'x'", s.reset, 'x')
    refused('value must be a scalar or have shape (2,), got shape (1,)', s.reset, [1.0])
    refused('value must be finite, got [1.0, nan]', s.reset, [1.0, math.nan])
    refused('step takes an array of 2 values, got a scalar', s.step, 1.0)
    refused("step takes an array of 2 numbers, got 'ab'", s.step, 'ab')
    refused('step takes an array of shape (2,), got shape (1,)', s.step, [1.0])
    refused('input must be finite, got an integer beyond the float range', s.step,
            [10 ** 400, 0])
    with pytest.raises(ValueError, match=r'^input must be finite, got array\(\[nan'):
        s.step([math.nan, 0.0])
    one = StreamingShaper(d, 0.01)
    refused('input must be finite, got an integer beyond the float range', one.step,
            10 ** 400)
    refused('signal must be an array of numbers', shape_signal, d, ['a'], 0.01)
    refused('signal must have shape (N,) or (N, n_axes) with N >= 1, got shape (0,)',
            shape_signal, d, [], 0.01)
    refused('signal must be finite', shape_signal, d, [0.0, math.inf], 0.01)
    refused('signal must be finite, got an integer beyond the float range', shape_signal, d,
            [0, 10 ** 400], 0.01)
    refused('initial must be a finite scalar or have shape (2,)', shape_signal, d,
            np.zeros((3, 2)), 0.01, initial=[0.0, 1.0, 2.0])
    refused('initial must be a finite scalar or have shape (2,)', shape_signal, d,
            np.zeros((3, 2)), 0.01, initial=[0.0, math.nan])
    for initial in ('x', [10 ** 400, 0], [1j, 0], [[0.0], 'x']):
        refused(f'initial must be a finite scalar or have shape (2,), got {initial!r}',
                shape_signal, d, np.zeros((3, 2)), 0.01, initial=initial)
    refused("discretization='nearest' must be one of exact, linear, round", shape_signal, d,
            [0.0], 0.01, discretization='nearest')
    # Nothing refused moved the state.
    assert s.output.tolist() == [0.0, 0.0] and s.settled


def test_shape_signal_takes_integer_samples_and_a_single_sample():
    """Integers are shaped as the floats they are (float out); one sample is a signal too."""
    d = pei3()
    steps = [0, 0, 3, 3, 3, 3, 7, 7] + [7] * d.span
    shaped = shape_signal(d, steps, 0.01)
    assert shaped.dtype == np.float64
    np.testing.assert_array_equal(shaped, shape_signal(d, np.array(steps, float), 0.01))
    assert 0.0 < shaped[3] < 3.0 and shaped[-1] == 7.0
    two_axes = shape_signal(d, np.array([steps, steps]).T, 0.01, initial=[0, 0])
    np.testing.assert_array_equal(two_axes[:, 1], shaped)
    assert shape_signal(d, [2.5], 0.01).tolist() == [2.5]
    np.testing.assert_allclose(shape_signal(d, [2.5], 0.01, initial=0.0),
                               [2.5 * d.weights[d.delays == 0].sum()])


@pytest.mark.parametrize('n_axes', [2, 40])
def test_integer_rest_values_are_floats(n_axes):
    """Rest values (initial, reset) given as integers are floats (2 and 40 axes: both paths)."""
    d = pei3()
    s = StreamingShaper(d, 0.01, n_axes=n_axes, initial=[1] * n_axes)
    assert s.output.dtype == np.float64 and s.output.tolist() == [1.0] * n_axes
    assert s.step(np.ones(n_axes)).tolist() == [1.0] * n_axes and s.settled
    s.reset([3] * n_axes)
    assert s.output.dtype == np.float64
    assert s.step(np.full(n_axes, 3.0)).tolist() == [3.0] * n_axes and s.settled
    y = s.step(np.full(n_axes, 4.0))
    assert np.all((3.0 < y) & (y < 4.0)) and not s.settled


def test_shape_signal_with_two_shapers_over_three_axes():
    """Two distinct shapers (one shared by two axes): each column as it alone is shaped."""
    a, b = pei3(), discretize(zvd(1, zeta=ZETA, omega_n=OMEGA_5HZ), 0.01)
    signal = random_steps(np.random.default_rng(8), 300, 3)
    shaped = shape_signal([a, b, a], signal, 0.01)
    for axis, shaper in enumerate([a, b, a]):
        np.testing.assert_array_equal(shaped[:, axis], shape_signal(shaper, signal[:, axis], 0.01))


def test_impulse_trains_are_discretized_with_the_method_asked_for():
    """One train for every axis or one per axis, 'exact' by default: the taps discretize gives."""
    a = pei(2, 0.05, zeta=ZETA, omega_n=OMEGA_5HZ)
    b = zvd(1, zeta=ZETA, omega_n=2 * math.pi * 3.0)
    assert per_axis_shapers(a, 2, 0.01) == (discretize(a, 0.01, 'exact'),) * 2
    assert per_axis_shapers([a, b], 2, 0.01) == (discretize(a, 0.01, 'exact'),
                                                 discretize(b, 0.01, 'exact'))
    signal = random_steps(np.random.default_rng(9), 200, 2)
    for method in ('exact', 'linear', 'round'):
        da, db = discretize(a, 0.01, method), discretize(b, 0.01, method)
        assert per_axis_shapers([a, b], 2, 0.01, method) == (da, db)
        one = StreamingShaper(a, 0.01, n_axes=2, discretization=method)
        assert one.shaper == da
        both = StreamingShaper([a, b], 0.01, n_axes=2, discretization=method)
        assert both.shapers == (da, db) and both.shaper is None
    # Streamed: each axis its own train's exact taps.
    out, _ = stream([a, b], signal, 0.01)
    for axis, train in enumerate([a, b]):
        column = signal[:, axis:axis + 1]
        assert np.abs(out[:, axis:axis + 1] - convolve_offline(
            discretize(train, 0.01, 'exact'), column, column[0])).max() < 1e-12


@pytest.mark.parametrize('order', [(0, 1), (1, 0), (0, 1, 0), (1, 1, 0)])
def test_two_distinct_shapers_shape_each_axis_with_its_own(order):
    """Exactly two distinct shapers (the smallest per-axis case), and a retune that swaps them."""
    pair = [pei3(), discretize(zvd(1, zeta=ZETA, omega_n=2 * math.pi * 2.0), 0.01)]
    assert pair[0].span != pair[1].span
    first = [pair[i] for i in order]
    swapped = [pair[1 - i] for i in order]
    signal = random_steps(np.random.default_rng(10), 400, len(order))
    out, _ = stream(first, signal, 0.01)
    for axis, shaper in enumerate(first):
        column = signal[:, axis:axis + 1]
        assert np.abs(out[:, axis:axis + 1]
                      - convolve_offline(shaper, column, column[0])).max() < 1e-12
    out, _ = stream(first, signal, 0.01, schedule={150: swapped})
    for axis in range(len(order)):
        column = signal[:, axis:axis + 1]
        expected = increment_reference(column, {0: first[axis], 150: swapped[axis]}, column[0])
        assert np.abs(out[:, axis:axis + 1] - expected).max() < 1e-12


@pytest.mark.parametrize('n_axes', [1, 2, 32, 33, 40])
def test_a_signed_zero_after_a_move_is_no_move(n_axes):
    """-0.0 where 0.0 was (after a move, not only at rest): still settled, on both paths."""
    d = pei3()
    for scalar in ([True, False] if n_axes == 1 else [False]):
        s = StreamingShaper(d, 0.01, n_axes=n_axes, initial=1.0)
        held = np.linspace(0.0, 1.0, n_axes)  # one zero (the first value), the rest not
        for _ in range(d.span + 1):
            y = s.step(float(held[0]) if scalar else held)
        assert s.settled and np.array_equal(np.atleast_1d(y), held)
        signed = held.copy()
        signed[0] = -0.0
        assert signed.tobytes() != held.tobytes()
        for _ in range(3):
            y = s.step(-0.0 if scalar else signed)
            assert s.settled and np.array_equal(np.atleast_1d(y), held)
        # A real move is still one.
        moved = held + 0.5
        y = s.step(float(moved[0]) if scalar else moved)
        assert not s.settled and np.all((held < y) & (y < moved))


def test_holds_shorter_than_a_grown_ring_then_moves():
    """
    A short shaper on a ring grown for a long one: rests shorter than the ring, then moves.

    The ring keeps the long shaper's length after the long shaper is replaced, so a short rest
    leaves rows of the ring that the short shaper reads at the next move (every rest length,
    at many ring positions): the increment model says what comes out.
    """
    short, long_ = pei3(5.0), pei3(2.0)
    rng = np.random.default_rng(11)
    levels = [0.0] * 5 + [1.0] * 5 + [0.3] * (long_.span + 5)  # the long shaper's move at 10
    for _ in range(3):
        for hold in range(1, long_.span - short.span + 3):
            # A move, settled one short span later, then held `hold` more steps.
            levels += [rng.uniform(-1.0, 1.0)] * (short.span + 1 + hold)
    signal = np.array(levels)[:, None]
    schedule = {0: short, 8: long_, 12: short}
    out, s = stream(short, signal, 0.01, schedule=schedule)
    assert np.abs(out - increment_reference(signal, schedule, signal[0])).max() < 1e-12


def test_many_replaced_shapers_pending_at_once_deliver_their_own_increments():
    """A schedule's rate: a retune every few samples, shared and per-axis, all still pending."""
    rng = np.random.default_rng(23)
    shared = [pei3(mode_hz, 0.01) for mode_hz in (2.0, 2.5, 3.1, 4.0)]
    short = discretize(zvd(1, zeta=ZETA, omega_n=2 * math.pi * 6.0), 0.01)
    per_axis = [[shared[0], short, shared[2]], [short, short, shared[3]],
                [shared[1], shared[3], short]]
    choices = [[s] * 3 for s in shared] + per_axis
    schedule = {k: choices[rng.integers(len(choices))] for k in range(7, 500, 7)}
    first = choices[0]
    signal = np.cumsum(rng.normal(0.0, 0.05, (700, 3)), axis=0)
    signal[560:] = signal[559]  # ends at rest: every segment finishes
    out, s = stream(first, signal, 0.01, schedule=schedule)
    assert s.settled and out[-1].tobytes() == signal[-1].tobytes()
    for axis in range(3):
        column = signal[:, axis:axis + 1]
        axis_schedule = {0: first[axis], **{k: shapers[axis] for k, shapers in schedule.items()}}
        expected = increment_reference(column, axis_schedule, column[0])
        assert np.abs(out[:, axis:axis + 1] - expected).max() < 1e-12
