"""
Tests of peis_ros.core.trajectory: shaped trajectories the JTC interpolates exactly.

The reference is independent of the module: jtc_interpolation re-implements the JTC's sampling
from its sources, and the direct convolution here sums ``A_i q(t - t_i)`` of the raw message as
that re-implementation samples it (the bridge from the start state included).
"""

import math

from jtc_interpolation import interpolate_between_points, JtcTrajectory, TrajectoryPoint
import numpy as np
from peis_ros.core.shapers import make_shaper
from peis_ros.core.trajectory import (combine, convolve, DEFAULT_MAX_POINTS, HermiteTrajectory,
                                      join, JointTrajectoryData, quantized_train, raw_command,
                                      shape_terms, shape_trajectory, TrajectoryError,
                                      without_redundant_knots)
import pytest

NS = 1_000_000_000
RECEIPT_NS = 1_700_000_000 * NS + 123_456_789  # an epoch-sized clock, as ROS time is
JOINTS = ('shoulder', 'elbow', 'wrist')
START = np.array([0.1, -0.4, 1.2])


def trains():
    """Three joints, three shapers: PEI-IS3, ZVD at another mode, ZV * EI (two modes)."""
    return [make_shaper('pei', zeta=0.05, omega_n=2 * math.pi * 1.3, humps=3),
            make_shaper('zvd', zeta=0.02, omega_n=2 * math.pi * 2.1),
            make_shaper('zv', zeta=0.1, omega_n=2 * math.pi * 3.0).convolve(
                make_shaper('ei', zeta=0.0, omega_n=2 * math.pi * 7.7))]


def trajectory_fields(degree, first_s=0.0, seed=1, count=6, start=START):
    """Points of a smooth-looking move of the joints: times (ns) and fields for ``degree``."""
    rng = np.random.default_rng(seed)
    times = first_s + np.cumsum(np.r_[0.0, rng.uniform(0.15, 0.6, count - 1)])
    times_ns = [int(round(t * NS)) for t in times]
    positions = start + np.cumsum(rng.uniform(-0.5, 0.5, (count, len(start))), axis=0)
    if first_s == 0.0:
        positions[0] = start
    velocities = rng.uniform(-1.0, 1.0, positions.shape) if degree >= 3 else None
    accelerations = rng.uniform(-3.0, 3.0, positions.shape) if degree == 5 else None
    for field in (velocities, accelerations):
        if field is not None:
            field[-1] = 0.0
            if first_s == 0.0:
                field[0] = 0.0
    return times_ns, positions, velocities, accelerations


def data(names, times_ns, positions, velocities=None, accelerations=None, stamp_ns=0):
    """Return JointTrajectoryData from arrays (None: the field absent from every point)."""
    count = len(times_ns)

    def rows(field):
        return [[] for _ in range(count)] if field is None else [list(r) for r in field]
    return JointTrajectoryData.from_points(names, times_ns, rows(positions), rows(velocities),
                                           rows(accelerations), stamp_ns=stamp_ns)


def message_points(times_ns, positions, velocities=None, accelerations=None):
    """Return the same points as the JTC's re-implementation takes them."""
    return [TrajectoryPoint(t, positions[k], () if velocities is None else velocities[k],
                            () if accelerations is None else accelerations[k])
            for k, t in enumerate(times_ns)]


def jtc_of(shaped: HermiteTrajectory):
    """Return the shaped trajectory as a message: stamp at its first knot, times from there."""
    first = int(shaped.offsets_ns[0])
    points = [TrajectoryPoint(t - first, shaped.positions[k],
                              () if shaped.velocities is None else shaped.velocities[k],
                              () if shaped.accelerations is None else shaped.accelerations[k])
              for k, t in enumerate(shaped.offsets_ns)]
    return JtcTrajectory(points, stamp_ns=shaped.origin_ns + first)


def direct_convolution(sample_raw, train_list, sample_ns, rest):
    """``sum_i A_i q(t - t_i)`` per joint, q sampled by ``sample_raw`` (None: at ``rest``)."""
    out = np.zeros((len(sample_ns), len(train_list)))
    for j, train in enumerate(train_list):
        times_ns, amplitudes = quantized_train(train)
        for time_ns, amplitude in zip(times_ns, amplitudes):
            for n, t in enumerate(sample_ns):
                q = sample_raw(int(t - time_ns))
                out[n, j] += amplitude * (rest[j] if q is None else q[0][j])
    return out


def sample_times(start_ns, end_ns, rate_hz=1000):
    """Return the 1 kHz control-loop instants from ``start_ns`` to ``end_ns``."""
    return np.arange(start_ns, end_ns, NS // rate_hz, dtype=np.int64)


@pytest.mark.parametrize('degree', [1, 3, 5])
@pytest.mark.parametrize('first_s', [0.0, 0.4])
def test_the_jtc_interpolation_of_the_output_is_the_convolution(degree, first_s):
    """Linear, cubic, quintic; with and without the bridge from the start state: 1e-9."""
    times_ns, positions, velocities, accelerations = trajectory_fields(degree, first_s)
    traj = data(JOINTS, times_ns, positions, velocities, accelerations)
    raw = raw_command(traj, JOINTS, RECEIPT_NS, start_positions=START)
    train_list = trains()
    shaped = shape_trajectory(raw, train_list)
    assert shaped.degree == degree
    # The raw message as the JTC runs it: stamp 0 -> its first sample, the bridge from START.
    raw_jtc = JtcTrajectory(message_points(times_ns, positions, velocities, accelerations),
                            before=(RECEIPT_NS, TrajectoryPoint(0, START)))
    raw_jtc.sample(RECEIPT_NS)
    duration_ns = max(quantized_train(t)[0][-1] for t in train_list)
    end_ns = RECEIPT_NS + times_ns[-1] + duration_ns
    samples = sample_times(RECEIPT_NS, end_ns + NS // 2)
    expected = direct_convolution(raw_jtc.sample, train_list, samples, START)
    out_jtc = jtc_of(shaped)
    actual = out_jtc.sample_array(samples)[0]
    assert np.max(np.abs(actual - expected)) < 1e-9
    # It ends at rest at the last input point, later by the longest shaper.
    assert shaped.origin_ns + shaped.end_ns == end_ns
    assert np.allclose(shaped.positions[-1], positions[-1], atol=1e-12)
    # Every knot of the output is one of t_k + t_i.
    assert shaped.offsets_ns.size <= raw.offsets_ns.size * sum(len(t) for t in train_list)
    # The core's own direct convolution agrees too (the tests below use it).
    core = convolve(raw, train_list, (samples - RECEIPT_NS) / NS)
    assert np.max(np.abs(core - expected)) < 1e-9


def test_velocities_and_accelerations_are_the_convolutions_derivatives():
    """The output's velocity and acceleration, as the JTC samples them, are exact as well."""
    times_ns, positions, velocities, accelerations = trajectory_fields(5, 0.3, seed=4)
    raw = raw_command(data(JOINTS, times_ns, positions, velocities, accelerations), JOINTS,
                      RECEIPT_NS, start_positions=START)
    train_list = trains()
    shaped = shape_trajectory(raw, train_list)
    samples = sample_times(RECEIPT_NS, RECEIPT_NS + shaped.end_ns + NS // 5)
    _, vel, acc = jtc_of(shaped).sample_array(samples)
    offsets = (samples - RECEIPT_NS) / NS
    assert np.max(np.abs(vel - convolve(raw, train_list, offsets, 1))) < 1e-8
    assert np.max(np.abs(acc - convolve(raw, train_list, offsets, 2))) < 1e-6


def test_joints_in_any_order_are_arranged_by_name():
    """A trajectory naming the joints in another order is the same command."""
    times_ns, positions, velocities, _ = trajectory_fields(3, 0.0)
    order = [2, 0, 1]
    reordered = data([JOINTS[j] for j in order], times_ns, positions[:, order],
                     velocities[:, order])
    straight = data(JOINTS, times_ns, positions, velocities)
    a = raw_command(reordered, JOINTS, RECEIPT_NS)
    b = raw_command(straight, JOINTS, RECEIPT_NS)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.velocities, b.velocities)


def test_partial_joints_hold_at_the_start_state_when_allowed():
    """A joint left out holds where it is; refused without allow_partial_joints."""
    times_ns, positions, _, _ = trajectory_fields(1, 0.5)
    traj = data(JOINTS[:2], times_ns, positions[:, :2])
    with pytest.raises(TrajectoryError, match='allow_partial_joints'):
        raw_command(traj, JOINTS, RECEIPT_NS, start_positions=START)
    raw = raw_command(traj, JOINTS, RECEIPT_NS, start_positions=START,
                      allow_partial_joints=True)
    assert np.all(raw.positions[:, 2] == START[2])
    with pytest.raises(TrajectoryError, match='not known'):
        raw_command(traj, JOINTS, RECEIPT_NS, allow_partial_joints=True)


def refusal(**change):
    """Build a valid cubic trajectory's fields with ``change`` applied; return the error."""
    fields = {'joint_names': list(JOINTS), 'times_ns': [0, NS, 2 * NS],
              'positions': [list(START), [0.2, 0.0, 1.0], [0.3, 0.1, 0.9]],
              'velocities': [[0.0] * 3, [0.1, 0.1, 0.1], [0.0] * 3], 'accelerations': None,
              'effort': None}
    fields.update(change)
    with pytest.raises(TrajectoryError) as error:
        JointTrajectoryData.from_points(**fields)
    return str(error.value)


def test_every_bad_input_is_refused_whole_with_its_reason():
    """The JTC's rules and the shaping's, each with a message naming what is wrong."""
    pos = [list(START), [0.2, 0.0, 1.0], [0.3, 0.1, 0.9]]
    assert 'empty joint_names' in refusal(joint_names=[])
    assert 'duplicate joint names: elbow' in refusal(joint_names=['elbow', 'elbow', 'wrist'])
    assert 'empty trajectory' in refusal(times_ns=[], positions=[], velocities=[])
    assert 'not strictly increasing' in refusal(times_ns=[0, NS, NS])
    assert 'not strictly increasing' in refusal(times_ns=[0, 2 * NS, NS])
    assert 'negative' in refusal(times_ns=[-1, NS, 2 * NS])
    assert 'point 1 has 2 positions for 3 joints' in refusal(
        positions=[pos[0], pos[1][:2], pos[2]])
    assert 'point 1 has none velocities' in refusal(
        velocities=[[0.0] * 3, [], [0.0] * 3])
    assert 'is nan' in refusal(positions=[pos[0], [0.2, math.nan, 1.0], pos[2]])
    assert 'is inf' in refusal(velocities=[[0.0] * 3, [math.inf, 0, 0], [0.0] * 3])
    assert 'effort' in refusal(effort=[[1.0] * 3] * 3)
    assert 'no positions' in refusal(positions=[[], [], []])
    assert 'accelerations without velocities' in refusal(
        velocities=None, accelerations=[[0.0] * 3] * 3)
    assert 'last point is not at rest: velocities of wrist' in refusal(
        velocities=[[0.0] * 3, [0.1] * 3, [0.0, 0.0, 0.5]])
    assert 'last point is not at rest: accelerations' in refusal(
        accelerations=[[0.0] * 3, [0.1] * 3, [0.0, 0.2, 0.0]])
    too_many = DEFAULT_MAX_POINTS + 1
    assert f'{too_many} points: more than max_points' in refusal(
        times_ns=list(range(too_many)), positions=[[0.0] * 3] * too_many, velocities=None)


def test_refusals_that_need_the_context():
    """Unknown joints, no start state for a bridge, a stamp in the past, a moving first point."""
    times_ns, positions, velocities, _ = trajectory_fields(3, 0.5)
    traj = data(('shoulder', 'elbow', 'hand'), times_ns, positions, velocities)
    with pytest.raises(TrajectoryError, match='unknown joints: hand'):
        raw_command(traj, JOINTS, RECEIPT_NS, start_positions=START)
    traj = data(JOINTS, times_ns, positions, velocities)
    with pytest.raises(TrajectoryError, match='time_from_start 0.5 s > 0.*not known'):
        raw_command(traj, JOINTS, RECEIPT_NS)
    past = data(JOINTS, times_ns, positions, velocities, stamp_ns=RECEIPT_NS - 10 * NS)
    with pytest.raises(TrajectoryError, match='ends .* before it was received'):
        raw_command(past, JOINTS, RECEIPT_NS, start_positions=START)
    velocities = velocities.copy()
    velocities[0] = 0.3
    moving = data(JOINTS, [t - times_ns[0] for t in times_ns], positions, velocities)
    with pytest.raises(TrajectoryError, match='first point is moving'):
        raw_command(moving, JOINTS, RECEIPT_NS, start_positions=START)


def test_a_union_past_max_points_is_refused_not_truncated():
    """The shaped point count is checked before anything is built."""
    times_ns, positions, _, _ = trajectory_fields(1, 0.0, count=50)
    raw = raw_command(data(JOINTS, times_ns, positions), JOINTS, RECEIPT_NS)
    shaped = shape_trajectory(raw, trains())
    with pytest.raises(TrajectoryError, match=f'would have {shaped.offsets_ns.size} points'):
        shape_trajectory(raw, trains(), max_points=shaped.offsets_ns.size - 1)


@pytest.mark.parametrize('degree', [1, 3, 5])
def test_a_new_trajectory_joins_the_running_one_bumplessly(degree):
    """The joined output continues the running one and is the joined command's convolution."""
    train_list = trains()
    times_ns, positions, velocities, accelerations = trajectory_fields(degree, 0.5, seed=2)
    old = raw_command(data(JOINTS, times_ns, positions, velocities, accelerations), JOINTS,
                      RECEIPT_NS, start_positions=START)
    old_shaped = shape_trajectory(old, train_list)
    switch_ns = RECEIPT_NS + times_ns[2] + 123_457  # mid-segment, mid-motion
    new_fields = trajectory_fields(degree, 0.3, seed=3, count=4, start=positions[-1])
    new = data(JOINTS, *new_fields)
    joined = join(old, new, switch_ns)
    from_ns = switch_ns - RECEIPT_NS
    shaped = shape_trajectory(joined, train_list, from_ns=from_ns)
    # Bumpless: the new output starts at the running output's state, to the degree's order.
    assert shaped.offsets_ns[0] == from_ns
    for order in range((degree + 1) // 2):
        before = old_shaped.evaluate([from_ns / NS], order)[0]
        after = [shaped.positions, shaped.velocities, shaped.accelerations][order][0]
        assert np.max(np.abs(after - before)) < 1e-9
    # The joined command, independently: the old message until the switch, then the new one
    # bridged from the old message's state there, as the JTC would run the new one.
    old_jtc = JtcTrajectory(message_points(times_ns, positions, velocities, accelerations),
                            before=(RECEIPT_NS, TrajectoryPoint(0, START)))
    old_jtc.sample(RECEIPT_NS)
    state = old_jtc.sample(switch_ns)
    fields = (degree + 1) // 2
    new_jtc = JtcTrajectory(message_points(*new_fields),
                            before=(switch_ns, TrajectoryPoint(0, *state[:fields])))
    new_jtc.sample(switch_ns)

    def joined_raw(t_ns):
        return old_jtc.sample(t_ns) if t_ns < switch_ns else new_jtc.sample(t_ns)
    out_jtc = jtc_of(shaped)
    end_ns = shaped.origin_ns + shaped.end_ns
    samples = sample_times(switch_ns, end_ns + NS // 4)
    expected = direct_convolution(joined_raw, train_list, samples, START)
    assert np.max(np.abs(out_jtc.sample_array(samples)[0] - expected)) < 1e-9
    assert np.allclose(shaped.positions[-1], new_fields[1][-1], atol=1e-12)


@pytest.mark.parametrize('degree', [1, 3, 5])
def test_a_replan_from_the_shaped_state_continues_without_a_jump(degree):
    """
    A replan as MoveIt sends it: time_from_start 0 at the robot's state (the shaped command).

    The output goes on from the running output (to the degree's order) and is, to 1e-9 as the
    JTC samples it, the convolution of the raw command built independently here: the old
    message until the switch, then the new one plus the offset (running raw state minus its
    first point) fading to zero over the shaper's duration in one Hermite segment.
    """
    train_list = trains()
    duration_ns = max(int(quantized_train(t)[0][-1]) for t in train_list)
    times_ns, positions, velocities, accelerations = trajectory_fields(degree, 0.5, seed=2)
    old = raw_command(data(JOINTS, times_ns, positions, velocities, accelerations), JOINTS,
                      RECEIPT_NS, start_positions=START)
    old_shaped = shape_trajectory(old, train_list)
    switch_ns = RECEIPT_NS + times_ns[2] + 123_457  # mid-segment, mid-motion
    from_ns = switch_ns - RECEIPT_NS
    fields = (degree + 1) // 2
    robot = [old_shaped.evaluate([from_ns / NS], order)[0] for order in range(fields)]
    new_times, new_positions, new_velocities, new_accelerations = trajectory_fields(
        degree, 0.0, seed=3, count=4, start=robot[0])
    new_times = [t - new_times[0] for t in new_times]
    new_fields = [new_positions, new_velocities, new_accelerations][:fields]
    for order in range(1, fields):
        new_fields[order][0] = robot[order]
    new_fields += [None] * (3 - fields)
    new = data(JOINTS, new_times, *new_fields)
    # The raw command is far from where the robot is: a plain join refuses it.
    assert np.max(np.abs(old.state_at(from_ns)[0] - robot[0])) > 0.01
    with pytest.raises(TrajectoryError, match='are not those of the running command'):
        join(old, new, switch_ns)
    with pytest.raises(TrajectoryError, match='neither the running shaped command'):
        join(old, new, switch_ns, shaped_positions=robot[0] + 0.2, fade_ns=duration_ns)
    joined = join(old, new, switch_ns, shaped_positions=robot[0], fade_ns=duration_ns)
    shaped = shape_trajectory(joined, train_list, from_ns=from_ns)
    assert shaped.offsets_ns[0] == from_ns
    for order in range(fields):
        after = [shaped.positions, shaped.velocities, shaped.accelerations][order][0]
        assert np.max(np.abs(after - robot[order])) < 1e-9
    # The joined raw command, independently of the module.
    old_jtc = JtcTrajectory(message_points(times_ns, positions, velocities, accelerations),
                            before=(RECEIPT_NS, TrajectoryPoint(0, START)))
    old_jtc.sample(RECEIPT_NS)
    new_jtc = JtcTrajectory(message_points(new_times, *new_fields), stamp_ns=switch_ns)
    state = old_jtc.sample(switch_ns)
    first = new_jtc.sample(switch_ns)
    gap = TrajectoryPoint(0, *[np.subtract(state[k], first[k]) for k in range(fields)])
    rest = TrajectoryPoint(0, *[np.zeros(len(JOINTS))] * fields)

    def joined_raw(t_ns):
        if t_ns < switch_ns:
            return old_jtc.sample(t_ns)
        value = new_jtc.sample(t_ns)
        if t_ns < switch_ns + duration_ns:
            fade = interpolate_between_points(switch_ns, gap, switch_ns + duration_ns, rest,
                                              t_ns)
            value = [np.add(value[k], fade[k]) for k in range(3)]
        return value
    out_jtc = jtc_of(shaped)
    end_ns = shaped.origin_ns + shaped.end_ns
    samples = sample_times(switch_ns, end_ns + NS // 4)
    expected = direct_convolution(joined_raw, train_list, samples, START)
    assert np.max(np.abs(out_jtc.sample_array(samples)[0] - expected)) < 1e-9
    # At rest exactly at the new last point; no later than the fade or the new end allows.
    assert np.allclose(shaped.positions[-1], new_positions[-1], atol=1e-12)
    assert end_ns == switch_ns + max(new_times[-1], duration_ns) + duration_ns


def test_join_refusals():
    """Another degree, a first point before the switch, a start that is not the running one."""
    train_list = trains()
    times_ns, positions, velocities, _ = trajectory_fields(3, 0.5, seed=2)
    old = raw_command(data(JOINTS, times_ns, positions, velocities), JOINTS, RECEIPT_NS,
                      start_positions=START)
    switch_ns = RECEIPT_NS + times_ns[2]
    linear = data(JOINTS, *trajectory_fields(1, 0.3, seed=3, count=3)[:2])
    with pytest.raises(TrajectoryError,
                       match='degree 1 and those of the running trajectory with degree 3'):
        join(old, linear, switch_ns)
    cubic = trajectory_fields(3, 0.3, seed=3, count=3)
    early = data(JOINTS, *cubic, stamp_ns=switch_ns - NS)
    with pytest.raises(TrajectoryError, match='before it was received'):
        join(old, early, switch_ns)
    # time_from_start 0 while it runs: must start at the running command's state.
    state = old.state_at(switch_ns - RECEIPT_NS)
    t0 = [t - cubic[0][0] for t in cubic[0]]
    pos, vel = cubic[1].copy(), cubic[2].copy()
    pos[0], vel[0] = state[0] + 0.01, state[1]
    with pytest.raises(TrajectoryError, match='time_from_start 0 .* positions of shoulder'):
        join(old, data(JOINTS, t0, pos, vel), switch_ns)
    pos[0] = state[0] + 1e-6  # within the join tolerance: taken to be exactly there
    joined = join(old, data(JOINTS, t0, pos, vel), switch_ns)
    shaped = shape_trajectory(joined, train_list, from_ns=switch_ns - RECEIPT_NS)
    old_shaped = shape_trajectory(old, train_list)
    assert np.max(np.abs(shaped.positions[0] - old_shaped.evaluate(
        [(switch_ns - RECEIPT_NS) / NS])[0])) < 1e-12
    partial = data(JOINTS[:2], t0, pos[:, :2], vel[:, :2])
    with pytest.raises(TrajectoryError, match='allow_partial_joints'):
        join(old, partial, switch_ns)
    with pytest.raises(TrajectoryError, match='leaves out wrist, which are moving'):
        join(old, partial, switch_ns, allow_partial_joints=True)


def test_knots_before_the_shapers_reach_are_dropped_on_join():
    """A long run of joins keeps only the knots the convolution still reads."""
    train_list = trains()
    duration_ns = max(quantized_train(t)[0][-1] for t in train_list)
    times_ns, positions, velocities, accelerations = trajectory_fields(5, 0.2, count=12)
    old = raw_command(data(JOINTS, times_ns, positions, velocities, accelerations), JOINTS,
                      RECEIPT_NS, start_positions=START)
    switch_ns = RECEIPT_NS + times_ns[-2]
    new = data(JOINTS, *trajectory_fields(5, 0.3, seed=9, count=3, start=positions[-1]))
    keep_from = switch_ns - RECEIPT_NS - duration_ns
    kept = join(old, new, switch_ns, keep_from_ns=keep_from)
    full = join(old, new, switch_ns)
    assert kept.offsets_ns.size < full.offsets_ns.size
    assert kept.offsets_ns[0] <= keep_from
    from_ns = switch_ns - RECEIPT_NS
    a = shape_trajectory(kept, train_list, from_ns=from_ns)
    b = shape_trajectory(full, train_list, from_ns=from_ns)
    assert np.array_equal(a.offsets_ns, b.offsets_ns)
    assert np.max(np.abs(a.positions - b.positions)) < 1e-12


@pytest.mark.parametrize('degree', [1, 5])
def test_a_join_after_a_retune_keeps_the_running_shaping(degree):
    """The running command keeps its trains, the change gets the new: no jump, exact."""
    old_trains = trains()
    new_trains = [make_shaper('zvd', zeta=0.0, omega_n=2 * math.pi * 1.9)] * len(JOINTS)
    times_ns, positions, velocities, accelerations = trajectory_fields(degree, 0.5, seed=2)
    old = raw_command(data(JOINTS, times_ns, positions, velocities, accelerations), JOINTS,
                      RECEIPT_NS, start_positions=START)
    old_shaped = shape_trajectory(old, old_trains)
    switch_ns = RECEIPT_NS + times_ns[2] + 777
    new_fields = trajectory_fields(degree, 0.3, seed=3, count=4, start=positions[-1])
    joined = join(old, data(JOINTS, *new_fields), switch_ns)
    from_ns = switch_ns - RECEIPT_NS
    change = combine(joined, old, -1.0)
    shaped = shape_terms([(old, old_trains), (change, new_trains)], from_ns=from_ns)
    for order in range((degree + 1) // 2):
        before = old_shaped.evaluate([from_ns / NS], order)[0]
        after = [shaped.positions, shaped.velocities, shaped.accelerations][order][0]
        assert np.max(np.abs(after - before)) < 1e-9
    # Independently: the old message with the old trains plus (joined - old) with the new.
    old_jtc = JtcTrajectory(message_points(times_ns, positions, velocities, accelerations),
                            before=(RECEIPT_NS, TrajectoryPoint(0, START)))
    old_jtc.sample(RECEIPT_NS)
    state = old_jtc.sample(switch_ns)
    fields = (degree + 1) // 2
    new_jtc = JtcTrajectory(message_points(*new_fields),
                            before=(switch_ns, TrajectoryPoint(0, *state[:fields])))
    new_jtc.sample(switch_ns)

    def joined_raw(t_ns):
        return old_jtc.sample(t_ns) if t_ns < switch_ns else new_jtc.sample(t_ns)
    end_ns = shaped.origin_ns + shaped.end_ns
    samples = sample_times(switch_ns, end_ns + NS // 4)
    expected = (direct_convolution(old_jtc.sample, old_trains, samples, START)
                + direct_convolution(joined_raw, new_trains, samples, START)
                - direct_convolution(old_jtc.sample, new_trains, samples, START))
    assert np.max(np.abs(jtc_of(shaped).sample_array(samples)[0] - expected)) < 1e-9
    assert np.allclose(shaped.positions[-1], new_fields[1][-1], atol=1e-12)


def test_an_unknown_joint_is_named_before_anything_else():
    """Even where a state would be missing or a join refused, the unknown joint is the reason."""
    times_ns, positions, _, _ = trajectory_fields(1, 0.0)
    traj = data(('shoulder', 'hand'), times_ns, positions[:, :2])
    with pytest.raises(TrajectoryError, match='unknown joints: hand'):
        raw_command(traj, JOINTS, RECEIPT_NS)
    running = raw_command(data(JOINTS, times_ns, positions), JOINTS, RECEIPT_NS)
    with pytest.raises(TrajectoryError, match='unknown joints: hand'):
        join(running, traj, RECEIPT_NS + times_ns[1])


def test_knots_one_polynomial_runs_through_are_left_out_exactly():
    """A sampled quintic (a minimum-jerk move) is 2 knots; genuine breakpoints all stay."""
    times = np.linspace(0.0, 2.0, 40)
    s = times / 2.0
    travel = np.array([0.5, -0.3, 1.1])
    fields = [START + travel * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)[:, None],
              travel * ((30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / 2.0)[:, None],
              travel * ((60 * s - 180 * s ** 2 + 120 * s ** 3) / 4.0)[:, None]]
    times_ns = [int(round(t * NS)) for t in times]
    traj = data(JOINTS, times_ns, *fields)
    raw = raw_command(traj, JOINTS, RECEIPT_NS, start_positions=START)
    reduced = without_redundant_knots(raw)
    assert reduced.offsets_ns.tolist() == [0, times_ns[-1]]
    samples = np.linspace(-0.1, 2.1, 997)
    # The 40 points are one quintic to what ns-rounded times leave of it (about 1e-11 in
    # positions; the derivatives by the segments' widths, 0.05 s, less).
    for order, bound in enumerate((1e-9, 1e-7, 1e-5)):
        assert np.max(np.abs(reduced.evaluate(samples, order)
                             - raw.evaluate(samples, order))) < bound
    # The shaped trajectory has (2 breakpoints) x (impulse times) points and is, as the JTC
    # samples it, the convolution of the 40-point message.
    train_list = trains()
    shaped = shape_trajectory(raw, train_list)
    assert shaped.offsets_ns.size <= 2 * sum(len(t) for t in train_list)
    raw_jtc = JtcTrajectory(message_points(times_ns, *fields))
    raw_jtc.sample(RECEIPT_NS)
    duration_ns = max(quantized_train(t)[0][-1] for t in train_list)
    sampled = sample_times(RECEIPT_NS, RECEIPT_NS + times_ns[-1] + duration_ns + NS // 4)
    expected = direct_convolution(raw_jtc.sample, train_list, sampled, START)
    assert np.max(np.abs(jtc_of(shaped).sample_array(sampled)[0] - expected)) < 1e-9
    # Genuine breakpoints (a kink in the jerk at every knot) are all kept.
    bumped = [field.copy() for field in fields]
    bumped[2][1:-1] += 1e-3 * np.cos(np.arange(38))[:, None]
    kept = without_redundant_knots(raw_command(data(JOINTS, times_ns, *bumped), JOINTS,
                                               RECEIPT_NS, start_positions=START))
    assert kept.offsets_ns.size == 40
