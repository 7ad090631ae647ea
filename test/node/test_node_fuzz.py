"""
Random parameter sets through the node's parameter services: it never dies or lies.

One node process for the module (message mode, the default shaper) takes 2,000 hypothesis
cases: one to four parameters at a time, set one by one (``SetParameters``, what ``ros2 param
set`` calls) or together (``SetParametersAtomically``), with plausible values of the right
type (which make the node design shapers, many of them impossible), values of wrong types
(an integer for a double included), NaN, infinities, huge numbers, random strings and lists,
read-only and undeclared names. Every case checks that the node still runs, that every answer
is a success or carries a reason, that the parameters read back are the ones accepted, and
that they describe a shaper the core can build (the node never runs an invalid one), and that
the node's latched ~/impulse_train and ~/discrete_taps are the core's shaper and discrete taps
for them (every case: a retune the node accepted but did not apply is caught where it happens).
At the end the default shaper is set again and a step is shaped exactly as the core shapes it.
"""

import functools
import math
import os

from diagnostic_msgs.msg import DiagnosticArray
from hypothesis import given, HealthCheck, settings, strategies as st
from node_harness import latched_shaper_topics
import numpy as np
from peis_ros.config.plan import build_shaper, ShaperConfig
from peis_ros.config.schema import ConfigError
from peis_ros.core.rated import design_for_rate
from peis_ros.core.shapers import SHAPER_NAMES
from peis_ros.node.design_worker import DESIGN_TIMEOUT_S
import pytest
from rclpy.parameter import Parameter, parameter_value_to_python
from ros_helpers import ChannelDriver, oracle, oracle_shaper, running_node
from ros_helpers import SHAPER_PARAMETER_NAMES

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
N_AXES = 2
EXAMPLES = int(os.environ.get('PEIS_FUZZ_EXAMPLES', '2000'))
READ_ONLY = ('rate_hz', 'mode', 'channels', 'qos_depth', 'qos_reliability', 'max_axes',
             'executor', 'setpoint.type', 'setpoint.axes', 'setpoint.input_topic')
WRITABLE = SHAPER_PARAMETER_NAMES + ('publish_when_settled', 'input_timeout_s')
INT64 = 2 ** 63 - 1

# Any value a parameter message can carry (no empty lists: their type is ambiguous).
_ANY_VALUE = st.one_of(
    st.booleans(),
    st.integers(min_value=-INT64 - 1, max_value=INT64),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0]),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=True), min_size=1, max_size=3),
    st.lists(st.integers(min_value=-10, max_value=10), min_size=1, max_size=3),
    st.lists(st.text(max_size=4), min_size=1, max_size=3),
    st.lists(st.booleans(), min_size=1, max_size=3),
)


def _spread(low, high, log=False):
    """Return floats spread over [low, high] (hypothesis' own floats repeat a few values)."""
    fraction = st.integers(min_value=0, max_value=10 ** 9).map(lambda k: k / 10 ** 9)
    if log:
        return fraction.map(lambda f: low * (high / low) ** f)
    return fraction.map(lambda f: low + (high - low) * f)


# Values of the right type, mostly in range: these make the node design a shaper.
_PLAUSIBLE = {
    'shaper': st.sampled_from(SHAPER_NAMES + ('pie', '', 'ZV', 'zvdddd')),
    'humps': st.integers(min_value=0, max_value=4),
    'zeta': st.one_of(st.floats(min_value=0.0, max_value=0.99), _spread(0.0, 0.4),
                      st.integers(min_value=0, max_value=1)),  # integers for a double
    'omega_n': st.one_of(st.floats(min_value=1e-3, max_value=1e5).map(float),
                         _spread(3.0, 1000.0, log=True),
                         st.integers(min_value=1, max_value=400)),
    'vtol': st.one_of(st.floats(min_value=1e-3, max_value=0.5), _spread(0.01, 0.3)),
    'design': st.sampled_from(('exact', 'fit', 'fast', '')),
    'discretization': st.sampled_from(('exact', 'linear', 'round', 'nearest')),
    'enabled': st.booleans(),
    'publish_when_settled': st.booleans(),
    'input_timeout_s': st.one_of(_spread(0.0, 10.0), st.integers(min_value=0, max_value=5)),
}
# Mostly the writable names (four in five), then read-only, undeclared and odd ones.
_NAME = st.one_of(
    st.sampled_from(WRITABLE * 8 + READ_ONLY + ('use_sim_time', 'no_such_parameter', '')),
    st.text(alphabet='abcdefghijklmnopqrstuvwxyz_.', min_size=1, max_size=10))


@st.composite
def _parameter(draw):
    name = draw(_NAME)
    if name in _PLAUSIBLE and draw(st.integers(0, 9)) < 8:
        value = draw(_PLAUSIBLE[name])
    else:
        value = draw(_ANY_VALUE)
    return name, value


_CASES = st.tuples(st.lists(_parameter(), min_size=1, max_size=4), st.booleans())


@functools.lru_cache(maxsize=4096)
def _buildable(config: ShaperConfig) -> bool:
    try:
        build_shaper(config, 1.0 / RATE_HZ)
    except ConfigError:
        return False
    return True


class FuzzedNode:
    """The node process, the graph, its parameter client and the expected parameter values."""

    def __init__(self, process, graph):
        self.process = process
        self.graph = graph
        self.client = graph.parameters()
        self.channel = ChannelDriver(graph, 'float64_multi_array', '/setpoint',
                                     '/setpoint_shaped', N_AXES)
        self.trains, self.taps = latched_shaper_topics(graph)
        self.initial = graph.get_parameters(WRITABLE)
        self.expected = dict(self.initial)
        # Start the stream at rest; it stays there (nothing is driven while fuzzing), so no
        # increments of any fuzzed shaper are pending at the end.
        self.channel.drive_settled(np.zeros((1, N_AXES)), 1)
        self.cases = 0
        self.answers = {'accepted': 0, 'refused': 0}

    def read(self):
        """Return the writable parameters as the node reports them."""
        response = self.graph.call(self.client.get_parameters(list(WRITABLE)))
        return {name: parameter_value_to_python(value)
                for name, value in zip(WRITABLE, response.values)}


@pytest.fixture(scope='module')
def node():
    """Start the node in message mode on its defaults."""
    args = ['-p', 'mode:=message', '-p', f'rate_hz:={RATE_HZ}', '-p', 'qos_depth:=1000',
            '-p', f'setpoint.axes:={N_AXES}']
    with running_node(args, FuzzedNode) as harness:
        yield harness


def _parameter_objects(pairs):
    return [Parameter(name, value=value) for name, value in pairs]


def _coerced(name, value):
    """Return the value the node holds after accepting ``value`` for ``name``."""
    if name in ('zeta', 'omega_n', 'vtol', 'input_timeout_s') and isinstance(value, int) and \
            not isinstance(value, bool):
        return float(value)
    return value


@functools.lru_cache(maxsize=4096)
def _core_tables(key):
    """
    Return the core's impulse train and discrete taps for the shaper parameters ``key``.

    Built with the core directly (not the node's config layer): SI, auto and the EI family
    designed for the rate as the node does (core.rated.design_for_rate, which designs the
    others with make_shaper and discretizes them): (times, amplitudes, delays, weights).
    """
    parameters = dict(key)
    if not parameters['enabled'] or parameters['shaper'] == 'none':
        return (np.zeros(1), np.ones(1), np.zeros(1), np.ones(1))
    rated = design_for_rate(parameters['shaper'], 1.0 / RATE_HZ, parameters['discretization'],
                            zeta=parameters['zeta'], omega_n=parameters['omega_n'],
                            vtol=parameters['vtol'], humps=parameters['humps'],
                            method=parameters['design'], uncertainty=parameters['uncertainty'])
    train, taps = rated.train, rated.discrete
    return (train.times, train.amplitudes, np.asarray(taps.delays, dtype=float),
            np.asarray(taps.weights))


def _table(msg):
    # Rows and columns; a shaper auto adds a third dimension (size 1) saying why its choice.
    rows, columns = msg.layout.dim[:2]
    return np.array(msg.data).reshape(rows.size, columns.size)


def _tables_match(node, expected):
    times, amplitudes, delays, weights = expected
    train, taps = _table(node.trains[-1]), _table(node.taps[-1])
    return (train.shape[1] == times.size and taps.shape[1] == delays.size
            and np.allclose(train[0], times, rtol=0, atol=1e-12)
            and np.allclose(train[1], amplitudes, rtol=0, atol=1e-12)
            and np.array_equal(taps[0], delays)
            and np.allclose(taps[2], weights, rtol=0, atol=1e-12))


def _check_train(node, parameters):
    """Check that the latched ~/impulse_train and ~/discrete_taps are the core's."""
    key = tuple(sorted((k, parameters[k]) for k in SHAPER_PARAMETER_NAMES))
    expected = _core_tables(key)
    # An applied change is published at once; wait only for its delivery.
    node.graph.spin_until(lambda: _tables_match(node, expected), 5.0,
                          f'the core shaper and taps of {parameters} on the latched topics')


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large, HealthCheck.filter_too_much])
@given(case=_CASES)
def test_random_parameter_sets(node, case):
    pairs, atomic = case
    parameters = _parameter_objects(pairs)
    # The node answers each design within its timeout (then refuses it); set one by one, each
    # parameter can be a design. Correctness is checked here, the time in bench/bench_load.py.
    if atomic:
        results = [node.graph.call(node.client.set_parameters_atomically(parameters),
                                   DESIGN_TIMEOUT_S + 10.0).result]
    else:
        results = list(node.graph.call(node.client.set_parameters(parameters),
                                       len(parameters) * DESIGN_TIMEOUT_S + 10.0).results)
        assert len(results) == len(parameters)
    assert node.process.running(), f'the node died on {pairs}:\n{node.process.output()}'
    for result in results:
        assert result.successful or result.reason.strip(), (pairs, result)
    # What the node reports is what it accepted, nothing else.
    if atomic:
        accepted = pairs if results[0].successful else []
    else:
        accepted = [pair for pair, result in zip(pairs, results) if result.successful]
    for name, value in accepted:
        if name in node.expected:
            node.expected[name] = _coerced(name, value)
    node.answers['accepted'] += sum(r.successful for r in results)
    node.answers['refused'] += sum(not r.successful for r in results)
    reported = node.read()
    for name, value in reported.items():
        expected = node.expected[name]
        assert value == expected or (isinstance(value, float) and math.isnan(value) and
                                     math.isnan(expected)), (name, value, expected, pairs)
    # The node runs a shaper the core can build from what it reports.
    # The shaper parameters the fuzz writes (the others keep their defaults).
    config = ShaperConfig(**{k: reported[k] for k in ShaperConfig._fields if k in reported})
    assert _buildable(config), (config, pairs)
    node.cases += 1
    _check_train(node, reported)


def test_shaping_works_after_the_fuzzing(node):
    assert node.cases >= EXAMPLES, node.cases
    diagnostics = node.graph.subscribe(DiagnosticArray, '/diagnostics')
    node.graph.spin_until(lambda: diagnostics, 5.0, '/diagnostics')
    shaper = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
    print(f'{node.cases} cases: {node.answers["accepted"]} parameters accepted, '
          f'{node.answers["refused"]} refused; {shaper["designs_in_worker"]} shapers designed '
          f'in the worker, longest retune {float(shaper["longest_retune_s"]) * 1e3:.0f} ms')
    assert node.answers['accepted'] > 0.1 * node.cases and \
        node.answers['refused'] > 0.1 * node.cases, node.answers
    result = node.graph.call(node.client.set_parameters_atomically(
        [Parameter(n, value=v) for n, v in node.initial.items()])).result
    assert result.successful, result.reason
    parameters = node.graph.shaper_parameters()
    _check_train(node, parameters)
    shaper, _ = oracle_shaper(parameters)
    step = np.vstack([np.zeros((1, N_AXES)), np.ones((shaper.span + 3, N_AXES))])
    outputs = node.channel.drive(step)
    np.testing.assert_allclose(outputs, oracle(parameters, step, initial=np.zeros(N_AXES)),
                               rtol=0, atol=1e-9)
    np.testing.assert_array_equal(outputs[-1], step[-1])
    assert node.process.running()
