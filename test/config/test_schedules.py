"""Tests of peis_ros.config.schedules: a schedule's parameters, their checks, its plan changes."""

import math

from peis_ros.config.plan import ShapingPlan
from peis_ros.config.schedules import build_schedule, LIVE_SCHEDULE_FIELDS, schedule_parameters
from peis_ros.config.schema import ConfigError
import pytest


def _values(name='rope', **fields):
    return {f'{name}.{field.replace("__", ".")}': value for field, value in fields.items()}


def test_every_schedule_parameter_is_a_row_and_the_subscription_is_fixed():
    specs = {spec.name: spec for spec in schedule_parameters('rope')}
    assert {'rope.law', 'rope.topic', 'rope.type', 'rope.joint', 'rope.index',
            'rope.applies_to', 'rope.offset', 'rope.gravity', 'rope.table.x',
            'rope.table.omega_n', 'rope.table.zeta', 'rope.rate_hz', 'rope.dead_band',
            'rope.timeout_s', 'rope.linear.a', 'rope.linear.b'} <= set(specs)
    for fixed in ('topic', 'type', 'joint', 'index', 'applies_to'):
        assert specs[f'rope.{fixed}'].read_only and fixed not in LIVE_SCHEDULE_FIELDS
    assert 'law' in LIVE_SCHEDULE_FIELDS and 'table.x' in LIVE_SCHEDULE_FIELDS
    assert specs['rope.topic'].default == 'rope'


def test_a_pendulum_schedule_moves_channels_and_extra_modes():
    config = build_schedule('rope', _values(applies_to=['trolley', 'sway'], offset=0.5),
                            ['trolley', 'hoist'], ['sway'])
    assert (config.channels, config.modes) == (('trolley',), ('sway',))
    mode = config.schedule.evaluate(1.5)
    assert mode.omega_n == pytest.approx(math.sqrt(9.80665 / 2.0), rel=1e-15)
    changes = config.changes(mode)
    assert changes == {'trolley.omega_n': (mode.omega_n,), 'sway.omega_n': mode.omega_n}
    plan = ShapingPlan.from_values({'sway.omega_n': 9.0}, ['trolley', 'hoist'], ['sway'])
    moved = plan.replace(changes)
    assert moved.value('omega_n', 'trolley') == mode.omega_n
    assert moved.value('omega_n', 'hoist') == plan.primary.omega_n
    assert moved.value('omega_n', mode=moved.modes[0]) == mode.omega_n


def test_a_table_with_zeta_schedules_zeta_too():
    config = build_schedule('arm', _values('arm', law='table', applies_to=['arm'],
                                           table__x=[0.0, 1.0], table__omega_n=[10.0, 20.0],
                                           table__zeta=[0.02, 0.04]), ['arm'], [])
    changes = config.changes(config.schedule.evaluate(0.5))
    assert changes['arm.omega_n'] == (15.0,)
    assert changes['arm.zeta'] == (pytest.approx(0.03, rel=1e-15),)


@pytest.mark.parametrize('fields, message', [
    ({}, 'applies_to is not set'),
    ({'applies_to': ['crane']}, "'crane' is neither a channel"),
    ({'applies_to': ['trolley', 'trolley']}, 'twice'),
    ({'applies_to': ['trolley'], 'law': 'table', 'table__x': [1.0, 1.0],
      'table__omega_n': [1.0, 2.0]}, 'strictly increasing'),
    ({'applies_to': ['trolley'], 'law': 'table', 'table__x': [1.0, 2.0], 'table__omega_n': [1.0]},
     'has 1 values'),
    ({'applies_to': ['trolley'], 'law': 'table'}, 'at least 2'),
    ({'applies_to': ['trolley'], 'law': 'wave'}, 'not one of'),
])
def test_bad_schedules_are_refused_naming_the_schedule(fields, message):
    with pytest.raises(ConfigError, match=message):
        build_schedule('rope', _values(**fields), ['trolley'], [])


# A hoist's plan: 2.0 m -> 0.5 m over 4 s, cubic (positions and velocities), ending at rest.
PLAN = {'joint_names': ['slew', 'hoist'], 'times_ns': [0, 2_000_000_000, 4_000_000_000],
        'positions': [[0.0, 2.0], [0.1, 1.25], [0.2, 0.5]],
        'velocities': [[0.0, 0.0], [0.05, -0.5], [0.0, 0.0]]}


def _plan_schedule(**fields):
    return build_schedule('rope', _values(applies_to=['trolley'], plan_topic='hoist_plan',
                                          joint='hoist', **fields), ['trolley'], [])


def test_a_plan_needs_its_joint_and_weights_follow_what_the_channel_commands():
    from peis_ros.config.schedules import PLAN_AMPLITUDE_POWER
    from peis_ros.core.schedule import PENDULUM_AMPLITUDE_POWER
    with pytest.raises(ConfigError, match='rope.plan_topic=.* needs rope.joint'):
        build_schedule('rope', _values(applies_to=['trolley'], plan_topic='hoist_plan'),
                       ['trolley'], [])
    with pytest.raises(ConfigError, match="plan_weights='speed' is not one of"):
        _plan_schedule(plan_weights='speed')
    # Position commands: steps of position meet the free motion's derivative (power -1/2);
    # velocity commands: impulses of acceleration meet Omega^-1/2 cos(phase) (power +1/2).
    assert _plan_schedule().amplitude_power == PENDULUM_AMPLITUDE_POWER['position'] == -0.5
    assert _plan_schedule(plan_weights='velocity').amplitude_power == 0.5
    assert PLAN_AMPLITUDE_POWER['none'] == 0.0
    assert _plan_schedule(plan_weights='none').amplitude_power == 0.0
    assert build_schedule('rope', _values(applies_to=['trolley']), ['trolley'],
                          []).plan_topic == ''


def test_a_plan_runs_as_the_jtc_runs_it():
    from peis_ros.config.schedules import read_plan
    config = _plan_schedule()
    plan = read_plan(config, 'hoist', receipt_ns=7_000_000_000, **PLAN)
    assert plan.joint_names == ('hoist',) and plan.origin_ns == 7_000_000_000
    assert plan.degree == 3
    assert plan.evaluate([0.0, 2.0, 4.0, 9.0], joint=0).tolist() == [2.0, 1.25, 0.5, 0.5]
    # A stamp in the future: it starts then, bridged from the measured variable.
    later = read_plan(config, 'hoist', receipt_ns=7_000_000_000, stamp_ns=8_000_000_000,
                      current=2.0, **{**PLAN, 'times_ns': [1, 2_000_000_000, 4_000_000_000]})
    assert later.offsets_ns.tolist() == [0, 1_000_000_001, 3_000_000_000, 5_000_000_000]


@pytest.mark.parametrize('change, reason', [
    ({'joint_names': ['slew', 'boom']}, "joint 'hoist' is not in it"),
    ({'positions': [[0.0, 2.0], [0.1, math.nan], [0.2, 0.5]]}, 'must be finite'),
    ({'times_ns': [0, 2_000_000_000, 2_000_000_000]}, 'times not strictly increasing'),
    ({'positions': [[0.0, 2.0], [0.1, -1.0], [0.2, 0.5]]}, 'outside its valid range'),
    ({'velocities': [[0.0, 0.0], [0.05, -0.5], [0.0, -0.1]]}, 'the last point is not at rest'),
])
def test_a_bad_plan_is_refused_whole_with_the_reason(change, reason):
    from peis_ros.config.schedules import read_plan
    with pytest.raises(ConfigError, match=f'plan refused: .*{reason}'):
        read_plan(_plan_schedule(), 'hoist', receipt_ns=0, **{**PLAN, **change})
