"""Tests of the simulated flexible plant: exact discretization and the vibration amplitude."""

import math

import numpy as np
from peis_ros.plant import ModalPlant, Mode, simulate, vibration_amplitude, zoh_matrices
from peis_ros.sensitivity import residual_vibration, step_response
from peis_ros.shapers import ImpulseTrain
import pytest


def test_samples_equal_the_continuous_step_response():
    """The ZOH discretization is exact for a held step: samples match the closed form."""
    mode = Mode(2.0 * math.pi * 2.0, 0.05)
    period = 0.01
    positions = simulate([mode], np.ones(300), period, initial=0.0)[:, 0]
    times = period * np.arange(1, 301)
    exact = step_response(ImpulseTrain.identity(), mode.zeta, mode.omega_n, times)
    np.testing.assert_allclose(positions, exact, atol=1e-12)


def test_exact_at_a_coarse_rate_and_without_damping():
    """Exactness does not depend on the rate: 3 samples per period, zeta = 0."""
    mode = Mode(2.0 * math.pi, 0.0)
    period = 1.0 / 3.0
    positions = simulate([mode], np.full(30, 2.5), period, initial=0.0)[:, 0]
    times = period * np.arange(1, 31)
    np.testing.assert_allclose(positions, 2.5 * (1.0 - np.cos(mode.omega_n * times)),
                               atol=1e-12)


def test_vibration_amplitude_is_the_envelope():
    """The amplitude from (deflection, velocity) is the envelope of the free decay."""
    mode = Mode(10.0, 0.1)
    omega_d = mode.omega_n * math.sqrt(1.0 - mode.zeta ** 2)
    amplitude, phase = 0.7, 0.4
    for t in (0.0, 0.3, 1.1):
        envelope = amplitude * math.exp(-mode.zeta * mode.omega_n * t)
        d = envelope * math.cos(omega_d * t + phase)
        v = (-mode.zeta * mode.omega_n * d
             - envelope * omega_d * math.sin(omega_d * t + phase))
        assert vibration_amplitude(mode, d, v) == pytest.approx(envelope, rel=1e-12)


def test_shaped_over_raw_amplitude_is_the_residual_vibration():
    """A sampled shaper reduces the vibration left by a move by exactly its V."""
    period = 0.01
    shaper = ImpulseTrain([0.0, 0.12, 0.31], [0.3, 0.45, 0.25])
    delays = np.rint(shaper.times / period).astype(int)
    raw = np.concatenate((np.zeros(5), np.ones(200)))
    shaped = sum(a * np.concatenate((np.zeros(n), raw[:raw.size - n]))
                 for n, a in zip(delays, shaper.amplitudes))
    modes = [Mode(2.0 * math.pi * f, 0.05) for f in (1.5, 2.0, 2.6)]
    raw_plant = ModalPlant(modes, period)
    shaped_plant = ModalPlant(modes, period)
    raw_at_rest = shaped_at_rest = None
    for k, (u, y) in enumerate(zip(raw, shaped)):
        raw_plant.step(u)
        shaped_plant.step(y)
        # Each stream comes to rest at its own last change: raw at sample 5, shaped 31 later.
        if k == 5:
            raw_at_rest = raw_plant.vibration()
        if k == 5 + delays[-1]:
            shaped_at_rest = shaped_plant.vibration()
    predicted = [residual_vibration(shaper, m.zeta, m.omega_n) for m in modes]
    np.testing.assert_allclose(shaped_at_rest / raw_at_rest, predicted, rtol=1e-9)


def test_bad_arguments_are_refused():
    """Bad modes and periods raise ValueError with the reason."""
    with pytest.raises(ValueError, match='omega_n'):
        zoh_matrices(Mode(0.0, 0.1), 0.01)
    with pytest.raises(ValueError, match='zeta'):
        zoh_matrices(Mode(1.0, 1.0), 0.01)
    with pytest.raises(ValueError, match='sample_period'):
        zoh_matrices(Mode(1.0, 0.1), 0.0)
    with pytest.raises(ValueError, match='at least one mode'):
        ModalPlant([], 0.01)
