"""
The shaping plan (peis_ros.config.plan), without ROS: per-axis resolution, checks, designs.

One function resolves a shaper parameter for an axis (ShapingPlan.value): the node-wide value,
overridden by ``<channel>.<name>`` (one value for every axis, or one per axis); an extra mode
has its own ``<mode>.<name>`` for the values it sets and the node-wide ones for the rest.
"""

import os

import numpy as np
from peis_ros.config.plan import build_shaper, design_plan, rescaled_design, ShaperConfig
from peis_ros.config.plan import ShapingPlan
from peis_ros.config.schema import ConfigError, defaults, MODE_DEFAULTS, SHAPER_PARAMETERS
from peis_ros.core.discrete import combine
from peis_ros.core.sensitivity import residual_vibration
import pytest
import yaml

RATE_HZ = 200.0
TS = 1.0 / RATE_HZ
VALUES = {'omega_n': 10.0, 'zeta': 0.05, 'design': 'exact', 'discretization': 'linear',
          'arm.omega_n': [20.0], 'leg.omega_n': [30.0, 31.0, 32.0], 'leg.zeta': [0.1],
          'base.omega_n': 50.0, 'base.shaper': 'zv', 'base.channels': ['leg', 'tool']}
CHANNELS = ('arm', 'leg', 'tool')
DEFAULT_CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), 'config', 'peis_shaper.yaml')


def _plan(values=VALUES):
    return ShapingPlan.from_values(values, CHANNELS, ['base'])


def test_the_value_of_an_axis_is_node_wide_then_the_channels_then_the_axis():
    plan = _plan()
    assert plan.value('omega_n', 'tool', 0) == 10.0  # node-wide
    assert [plan.value('omega_n', 'arm', axis) for axis in range(3)] == [20.0] * 3  # channel
    assert [plan.value('omega_n', 'leg', axis) for axis in range(3)] == [30.0, 31.0, 32.0]
    assert plan.value('zeta', 'leg', 2) == 0.1 and plan.value('zeta', 'arm', 1) == 0.05
    assert plan.value('omega_n') == 10.0  # no channel: node-wide
    for channel in CHANNELS:  # not per axis: node-wide everywhere
        assert plan.value('discretization', channel, 1) == 'linear'


def test_an_extra_mode_has_its_own_values_and_the_node_wide_rest():
    plan = _plan()
    [base] = plan.modes
    assert plan.value('omega_n', 'leg', 1, base) == 50.0  # not leg's per-axis 31
    assert plan.value('zeta', 'leg', 1, base) == MODE_DEFAULTS['zeta']  # not leg.zeta
    assert plan.value('shaper', 'leg', 1, base) == 'zv'
    assert plan.value('humps', 'leg', 1, base) == MODE_DEFAULTS['humps']
    assert plan.value('discretization', 'leg', 1, base) == 'linear'  # the node-wide one
    assert plan.config('leg', 1, base) == plan.primary._replace(
        shaper='zv', humps=2, zeta=0.0, omega_n=50.0, vtol=MODE_DEFAULTS['vtol'])


def test_axis_configs_are_the_resolved_values():
    plan = _plan()
    leg = plan.axis_configs('leg')
    assert len(leg) == 3 and all(len(axis) == 2 for axis in leg)  # the primary and base
    assert [axis[0].omega_n for axis in leg] == [30.0, 31.0, 32.0]
    assert all(axis[0].zeta == 0.1 and axis[1].omega_n == 50.0 for axis in leg)
    assert plan.axis_configs('arm') == ((plan.primary._replace(omega_n=20.0),),)  # no base
    assert plan.axis_configs('tool') == ((plan.primary, plan.config('tool', 0, plan.modes[0])),)


def test_changes_go_through_the_same_resolution():
    plan = _plan().replace({'leg.omega_n': [], 'omega_n': 11.0, 'base.omega_n': 60,
                            'base.humps': 3})
    assert plan.value('omega_n', 'leg', 1) == 11.0  # leg's list cleared: node-wide
    assert plan.value('omega_n', 'arm', 1) == 20.0  # arm's kept
    assert plan.value('zeta', 'leg', 0) == 0.1
    [base] = plan.modes
    assert base.omega_n == 60.0 and isinstance(base.omega_n, float) and base.humps == 3
    assert plan.summary() == ('arm.omega_n=[20.0]; leg.zeta=[0.1]; mode base: shaper=zv, '
                              'humps=3, zeta=0, omega_n=60 rad/s, vtol=0.05, channels leg, '
                              'tool')
    assert _plan().replace({}) == _plan()


def test_from_values_takes_the_defaults_for_what_is_not_given():
    plan = ShapingPlan.from_values({}, ['setpoint'])
    assert plan.primary == ShaperConfig.defaults()
    assert plan.axis_values == (('setpoint.omega_n', ()), ('setpoint.zeta', ()))
    assert plan.summary() == '' and plan.per_axis('setpoint') is None


@pytest.mark.parametrize('change, message', [
    ({'arm.omega_n': [0.0]}, r'^arm\.omega_n=\[0\.0\]: 0 is outside \[0\.001, 100000\] '
                             r'\(Natural frequency'),
    ({'leg.zeta': [0.1, 1.2, 0.1]}, r'^leg\.zeta=\[0\.1, 1\.2, 0\.1\]: 1\.2 is outside '
                                    r'\[0, 0\.99\]'),
    ({'base.zeta': 1.5}, r'^base\.zeta=1\.5 is outside \[0, 0\.99\]$'),
    ({'base.humps': 4}, r'^base\.humps=4 is outside \[1, 3\]$'),
    ({'base.shaper': 'zw'}, r"^base\.shaper='zw' is not one of: "),
    ({'base.omega_n': None}, r'^base\.omega_n is not set: extra mode base needs'),
    ({'base.channels': ['legs']}, r"^base\.channels=\['legs'\]: 'legs' is not a channel "
                                  r'\(channels: arm, leg, tool\)$'),
    ({'design': 'fits'}, r"^design='fits' is not one of: exact, fit$"),
])
def test_refusals_say_which_value_and_why(change, message):
    with pytest.raises(ConfigError, match=message):
        _plan({**VALUES, **change})
    with pytest.raises(ConfigError, match=message):
        _plan().replace(change)


def test_per_axis_lists_must_fit_the_channel():
    plan = _plan()
    plan.check_axes('leg', 3)
    plan.check_axes('arm', 7)  # one value: any number of axes
    with pytest.raises(ConfigError, match=r'^leg\.omega_n has 3 values but channel leg has 2 '
                                          r'axes: give \[\] \(the node-wide omega_n\), one '
                                          r'value, or 2$'):
        plan.axis_configs('leg', 2)
    with pytest.raises(ConfigError, match=r'^leg\.omega_n has 3 values but leg\.zeta has 2: '
                                          'per-axis lists must have one value per axis$'):
        plan.replace({'leg.zeta': [0.1, 0.2]}).check_axes('leg', None)


def _default_config_values():
    with open(DEFAULT_CONFIG) as stream:
        parameters = yaml.safe_load(stream)['/**']['ros__parameters']
    return {name: value for name, value in parameters.items() if not isinstance(value, dict)}


def test_the_default_config_designs_the_default_shaper():
    values = _default_config_values()
    # The shipped file states the schema's defaults (the lists without one are left unset).
    assert {name: values.get(name) for name in ShaperConfig._fields} == \
        defaults(SHAPER_PARAMETERS)
    plan = ShapingPlan.from_values(values, values['channels'])
    sample_period = 1.0 / values['rate_hz']
    designed = design_plan(plan, {'setpoint': None}, lambda c: build_shaper(c, sample_period),
                           sample_period)
    expected = build_shaper(ShaperConfig.defaults(), sample_period)
    assert designed.primary == expected and expected.train.name == 'pei2'
    [(design, served)] = designed.distinct()
    assert served == ['setpoint (all axes)']
    assert design.active_discrete == expected.discrete
    assert designed.max_span == expected.discrete.span
    # PEI-IS2: V <= vtol on a band around the mode, zero at its two notches.
    config = plan.primary
    ratios = [0.7 + 0.01 * i for i in range(81)]
    vibration = residual_vibration(expected.train, config.zeta,
                                   [config.omega_n * r for r in ratios])
    assert max(vibration) <= config.vtol * (1 + 1e-6)
    assert min(vibration) < 1e-3


def test_a_design_of_per_axis_values_and_an_extra_mode():
    plan = _plan()
    designed = design_plan(plan, dict.fromkeys(CHANNELS),
                           lambda c: build_shaper(c, TS), TS)
    leg = designed.axis_designs('leg')
    assert len(leg) == 3 and len(designed.axis_designs('arm')) == 1
    for axis, design in enumerate(leg):
        primary, base = plan.axis_configs('leg')[axis]
        assert design.discrete == combine([build_shaper(primary, TS).discrete,
                                           build_shaper(base, TS).discrete], TS)
    [tool] = designed.axis_designs('tool')
    assert tool.designs[0] is designed.primary  # the node-wide primary designed once
    assert tool.train.name == designed.primary.train.name + '*zv'


# --------------------------------------------------------------------------------------------
# rescaled_design: an omega_n change without a design, where that is exact.

def assert_designs_equal(design, expected, tolerance=1e-12):
    """Assert two ShaperDesigns have the same config, train and taps (to ``tolerance``)."""
    assert design.config == expected.config
    np.testing.assert_allclose(design.train.times, expected.train.times, rtol=0, atol=tolerance)
    np.testing.assert_allclose(design.train.amplitudes, expected.train.amplitudes, rtol=0,
                               atol=tolerance)
    assert dict(design.train.design).keys() == dict(expected.train.design).keys()
    assert np.array_equal(design.discrete.delays, expected.discrete.delays)
    np.testing.assert_allclose(design.discrete.weights, expected.discrete.weights, rtol=0,
                               atol=tolerance)


@pytest.mark.parametrize('values', [
    {'shaper': 'pei', 'humps': 2, 'zeta': 0.05}, {'shaper': 'pei', 'humps': 3, 'zeta': 0.0},
    {'shaper': 'pei', 'humps': 2, 'zeta': 0.05, 'design': 'fit'},
    {'shaper': 'zvd', 'zeta': 0.1}, {'shaper': 'zvddd', 'zeta': 0.02},
    {'shaper': 'zv', 'zeta': 0.3}, {'shaper': 'mzv', 'zeta': 0.0},
    {'shaper': 'ei', 'zeta': 0.05, 'design': 'fit'},
    {'shaper': 'ei2', 'zeta': 0.0, 'design': 'fit'},
    {'shaper': 'pei', 'humps': 2, 'zeta': 0.05, 'discretization': 'linear'},
    {'shaper': 'zvd', 'zeta': 0.05, 'discretization': 'round'}, {'shaper': 'none'},
    {'shaper': 'custom', 'custom_amplitudes': (0.25, 0.5, 0.25),
     'custom_times': (0.0, 0.2, 0.4), 'custom_time_unit': 'periods'},
])
def test_rescaled_design_equals_the_full_design(values):
    sample_period = 1e-3
    source = build_shaper(ShaperConfig.defaults(omega_n=12.566370614359172, **values),
                          sample_period)
    for omega_n in (12.566370614359172 + 1e-9, 13.1, 20.0, 24.57, 31.4159):
        config = ShaperConfig.defaults(omega_n=omega_n, **values)
        rescaled = rescaled_design(source, config, sample_period)
        assert rescaled is not None
        assert_designs_equal(rescaled, build_shaper(config, sample_period))


@pytest.mark.parametrize('values', [
    {'shaper': 'si', 'zeta': 0.05}, {'shaper': 'auto', 'zeta': 0.05},
    {'shaper': 'ei', 'zeta': 0.05}, {'shaper': 'ei2', 'zeta': 0.05},
    {'shaper': 'ei3', 'zeta': 0.0},
    {'shaper': 'custom', 'custom_amplitudes': (0.5, 0.5), 'custom_times': (0.0, 0.1)},
])
def test_rescaled_design_leaves_rated_and_second_timed_shapers_to_the_design(values):
    # SI, auto and the exact EI family are designed to hold their band at the rate: the check
    # depends on omega_n in samples, so they must be designed (and checked) again.
    sample_period = 1e-3
    source = build_shaper(ShaperConfig.defaults(omega_n=12.0, **values), sample_period)
    assert rescaled_design(source, ShaperConfig.defaults(omega_n=14.0, **values),
                           sample_period) is None


def test_rescaled_design_only_for_a_change_of_omega_n():
    sample_period = 1e-3
    source = build_shaper(ShaperConfig.defaults(shaper='pei', humps=2, zeta=0.05,
                                                omega_n=12.0), sample_period)
    for other in ({'zeta': 0.06}, {'humps': 3}, {'vtol': 0.04}, {'shaper': 'zvd'},
                  {'discretization': 'linear'}, {'design': 'fit'}):
        config = ShaperConfig.defaults(**{'shaper': 'pei', 'humps': 2, 'zeta': 0.05,
                                          'omega_n': 14.0, **other})
        assert rescaled_design(source, config, sample_period) is None, other
    # enabled does not change the design: a bypassed config rescales too.
    config = ShaperConfig.defaults(shaper='pei', humps=2, zeta=0.05, omega_n=14.0,
                                   enabled=False)
    assert rescaled_design(source, config, sample_period).config == config


def test_rescaled_design_refuses_what_the_design_refuses():
    sample_period = 1e-2
    source = build_shaper(ShaperConfig.defaults(shaper='zvd', zeta=0.0, omega_n=3.0),
                          sample_period)
    fast = ShaperConfig.defaults(shaper='zvd', zeta=0.0, omega_n=400.0)  # faster than 100 Hz
    with pytest.raises(ConfigError) as full:
        build_shaper(fast, sample_period)
    with pytest.raises(ConfigError) as rescaled:
        rescaled_design(source, fast, sample_period)
    assert str(rescaled.value) == str(full.value)
