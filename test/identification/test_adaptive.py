"""The pure parts of adaptive retuning: windows after moves and the retune guards."""

import math

import numpy as np
from peis_ros.identification.adaptive import MoveWindows, RetunePolicy
from peis_ros.identification.modes import IdentifiedMode
import pytest


def mode(frequency_hz, zeta=0.05, confidence=1.0, se_hz=1e-4):
    return IdentifiedMode(frequency_hz, 2 * math.pi * frequency_hz, zeta, 1.0, frequency_hz,
                          se_hz, 1e-4, 1e-3, 1e4, confidence, False)


def feed(windows, command, measurement):
    return [w for w in (windows.add([c], [m]) for c, m in zip(command, measurement)) if w]


def test_residual_windows_after_moves_skip_short_pauses():
    windows = MoveWindows('residual', min_samples=20, max_samples=50, settle_samples=2)
    # Rest, a shaped step with a 10-sample pause inside, rest 80 samples, another move.
    command = np.r_[np.zeros(30), np.linspace(0, 0.5, 5), np.full(10, 0.5),
                    np.linspace(0.5, 1, 5), np.ones(80), np.linspace(1, 2, 5), np.full(15, 2.0)]
    measurement = np.arange(command.size, dtype=float)
    found = feed(windows, command, measurement)
    assert len(found) == 1
    window = found[0]
    assert window.measurement.shape == (50, 1) and window.move == 1
    # It starts settle_samples after the rest began.
    assert window.measurement[0, 0] == 30 + 5 + 10 + 5 + 1
    assert windows.moves == 2


def test_a_window_closes_at_the_next_move_if_long_enough():
    windows = MoveWindows('residual', min_samples=20, max_samples=500, settle_samples=0)
    command = np.r_[np.zeros(5), 1.0, np.ones(30), 2.0, np.full(10, 2.0), 3.0]
    found = feed(windows, command, np.zeros(command.size))
    assert [w.measurement.shape[0] for w in found] == [30]


def test_input_output_windows_hold_the_move_and_its_lead_in():
    windows = MoveWindows('input_output', min_samples=20, max_samples=40, settle_samples=2,
                          pre_samples=5)
    command = np.r_[np.zeros(30), np.linspace(0, 1, 10)[1:], np.ones(60)]
    found = feed(windows, command, command * 2)
    assert len(found) == 1
    window = found[0]
    assert window.command.shape[0] == 5 + 9 + 2 + 40 - 1
    assert window.command[0, 0] == 0.0 and window.command[-1, 0] == 1.0
    np.testing.assert_array_equal(window.measurement, window.command * 2)


def test_policy_guards():
    policy = RetunePolicy(min_confidence=0.9, max_relative_change=0.2, min_interval_s=2.0,
                          hysteresis=0.02)
    wn = 2 * math.pi * 2.0
    assert policy.decide(None, wn, 0.05, 0.0).reason == 'no_mode'
    assert policy.decide(mode(2.5, confidence=0.5), wn, 0.05, 0.0).reason == 'low_confidence'
    clipped = policy.decide(mode(2.5), wn, 0.05, 0.0)
    assert clipped.retune and clipped.clipped
    assert clipped.omega_n == pytest.approx(wn * 1.2)
    policy.applied(0.0)
    assert policy.decide(mode(2.5), wn * 1.2, 0.05, 1.0).reason == 'interval'
    full = policy.decide(mode(2.5), wn * 1.2, 0.05, 3.0)
    assert full.retune and not full.clipped
    assert full.omega_n == pytest.approx(2 * math.pi * 2.5)
    assert policy.decide(mode(2.51), 2 * math.pi * 2.5, 0.05, 9.0).reason == 'hysteresis'
    # A change above the hysteresis but within two standard errors is not worth a retune.
    assert policy.decide(mode(2.6, se_hz=0.06), 2 * math.pi * 2.5, 0.05,
                         9.0).reason == 'within_uncertainty'
    # zeta alone moves when it changed by more than its hysteresis.
    zeta_only = policy.decide(mode(2.5, zeta=0.1), 2 * math.pi * 2.5, 0.05, 9.0)
    assert zeta_only.retune and zeta_only.zeta == pytest.approx(0.1)
    assert zeta_only.omega_n == 2 * math.pi * 2.5


def test_bad_window_arguments():
    with pytest.raises(ValueError, match='kind'):
        MoveWindows('both')
    with pytest.raises(ValueError, match='min_samples'):
        MoveWindows('residual', min_samples=10, max_samples=5)


def test_variable_track_gives_the_value_of_a_window_or_why_not():
    from peis_ros.identification.adaptive import VariableTrack
    track = VariableTrack(history=100, timeout_s=1.0, tolerance=0.01)
    track.sample(0.0)  # no value yet
    for k in range(10):
        track.received(1.0 + 0.001 * k, 0.1 * k)
        track.sample(0.1 * k)
    at = track.at(10)
    assert at.reason == '' and at.value == pytest.approx(1.0045)
    # One pair without a value in the window: none.
    assert track.at(11).reason == 'no_variable' and '1 of the 11' in track.at(11).message
    # More pairs asked than recorded: none either.
    assert track.at(50).reason == 'no_variable'
    # Stale: the last value is older than the timeout at the pair.
    track.sample(0.9 + 1.5)
    assert track.at(3).reason == 'no_variable' and 'older than 1 s' in track.at(3).message
    # Moving by more than the tolerance during the window.
    for k in range(5):
        track.received(1.0 + 0.1 * k, 3.0 + 0.01 * k)
        track.sample(3.0 + 0.01 * k)
    moved = track.at(5)
    assert moved.reason == 'variable_moved' and 'from 1 to 1.4' in moved.message
    track.tolerance = 0.5
    assert track.at(5).value == pytest.approx(1.2)
    # A window longer than the history kept: said so; kept longer, answered.
    track.keep(3)
    assert 'kept for the last 3' in track.at(5).message
    track.keep(100)
    assert track.at(3).value == pytest.approx(1.3)
    # timeout 0: never stale.
    never = VariableTrack(history=10, timeout_s=0.0, tolerance=0.0)
    never.received(2.0, 0.0)
    never.sample(1e6)
    assert never.at(1).value == 2.0


def test_table_with_adds_or_replaces_a_breakpoint():
    from peis_ros.identification.adaptive import table_with
    x, omega_n, zeta = [0.5, 2.0], [4.4, 2.2], [0.02, 0.03]
    # Between the breakpoints: a new one, in order; the others untouched.
    assert table_with(x, omega_n, zeta, 1.0, 3.1, 0.025, 0.01) == (
        [0.5, 1.0, 2.0], [4.4, 3.1, 2.2], [0.02, 0.025, 0.03], None)
    # Within the tolerance of one: that one takes the mode, its x kept.
    assert table_with(x, omega_n, zeta, 2.004, 2.25, None, 0.01) == (
        [0.5, 2.0], [4.4, 2.25], [0.02, 0.03], 1)
    # Outside the table: it grows at the end; zeta not given: the table's there (clamped).
    assert table_with(x, omega_n, zeta, 3.0, 1.8, None, 0.01) == (
        [0.5, 2.0, 3.0], [4.4, 2.2, 1.8], [0.02, 0.03, 0.03], None)
    # zeta not scheduled stays so.
    assert table_with(x, omega_n, [], 0.1, 9.0, 0.05, 0.01) == (
        [0.1, 0.5, 2.0], [9.0, 4.4, 2.2], [], None)
    assert x == [0.5, 2.0] and omega_n == [4.4, 2.2]  # the inputs are not changed
