"""
Live retunes of every shaper parameter, compared sample by sample with the core.

One node process (the default config, message mode). For each shaper parameter a move is in
progress when the parameter changes through SetParameters (what ``ros2 param set`` calls);
then a second move follows. The node's outputs must equal a core StreamingShaper that swaps
to the new parameters' shaper at the same sample, and the signal is chosen so that the swap
matters (a node that ignored the change would differ by far more than the tolerance). The
latched ~/discrete_taps must be the core's discretization of the new parameters.
"""

from diagnostic_msgs.msg import DiagnosticArray
from node_harness import DefaultNode, drive_with_switch, message_mode_args, shaper_table
import numpy as np
from peis_ros.core.shapers import ImpulseTrain
import pytest
from ros_helpers import oracle_shaper, running_node

pytestmark = pytest.mark.ros

# (parameter, new value, parameters set first): every shaper parameter of the node.
RETUNES = [
    ('zeta', 0.12, {}),
    ('omega_n', 15.0, {}),
    ('vtol', 0.1, {}),
    ('humps', 1, {}),
    ('humps', 3, {}),
    ('shaper', 'zvd', {}),
    ('shaper', 'ei', {}),
    ('design', 'fit', {}),
    ('discretization', 'round', {}),
    ('discretization', 'linear', {}),
    ('enabled', False, {}),
    ('enabled', True, {'enabled': False}),
    ('shaper', 'pei', {'shaper': 'none'}),
]


@pytest.fixture(scope='module')
def node():
    """Start the node on the default config in message mode, a deep queue for bursts."""
    with running_node(message_mode_args(), DefaultNode) as harness:
        yield harness


def _expected_taps(parameters):
    shaper, sample_period = oracle_shaper(parameters)
    if isinstance(shaper, ImpulseTrain):  # no shaping: one tap
        return np.array([0.0]), np.array([1.0])
    return np.asarray(shaper.delays, dtype=float), np.asarray(shaper.weights)


def _taps_are(node, parameters):
    if not node.taps:
        return False
    table = shaper_table(node.taps[-1])
    delays, weights = _expected_taps(parameters)
    return (table['delay_samples'].shape == delays.shape
            and np.array_equal(table['delay_samples'], delays)
            and np.allclose(table['weight'], weights, rtol=0, atol=1e-12))


@pytest.mark.parametrize('name, value, first', RETUNES,
                         ids=[f'{n}={v}' + ('-from-' + ','.join(f) if f else '')
                              for n, v, f in RETUNES])
def test_live_retune_equals_the_core(node, name, value, first):
    try:
        for other, other_value in first.items():
            assert node.set_parameter(other, other_value).successful
        rest = node.channel.rest if node.channel.rest is not None else np.zeros(DefaultNode.axes)
        target = rest + np.array([1.0, -0.5, 2.0])
        second = target + np.array([-2.0, 1.5, 0.5])
        # A move in progress at the switch, then a second move after it.
        before = np.vstack([np.repeat(rest[None], 2, axis=0),
                            np.repeat(target[None], 6, axis=0)])
        after = np.vstack([np.repeat(target[None], 2, axis=0),
                           np.repeat(second[None], 4, axis=0)])
        results = []
        outputs, expected, unchanged, at = drive_with_switch(
            node, before, after, lambda: results.append(node.set_parameter(name, value)))
        assert results[0].successful, results[0].reason
        assert node.graph.get_parameters([name])[name] == value
        # The change matters on this signal: ignoring it would be seen.
        assert np.max(np.abs(expected - unchanged)) > 1e-4, 'the retune changes nothing here'
        np.testing.assert_allclose(outputs, expected, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(outputs[-1], second)
        parameters = node.graph.shaper_parameters()
        node.graph.spin_until(lambda: _taps_are(node, parameters), 5.0,
                              f'the core discrete taps on ~/discrete_taps after {name}={value}')
    finally:
        node.restore()


def test_a_retune_that_changes_no_shaper_republishes_nothing(node):
    """A value set again (rqt_reconfigure sends them) swaps nothing and republishes nothing."""
    try:
        parameters = node.graph.shaper_parameters()
        trains, taps = len(node.trains), len(node.taps)
        rest = node.channel.rest if node.channel.rest is not None else np.zeros(DefaultNode.axes)
        target = rest + np.array([1.0, -0.5, 2.0])
        before = np.vstack([np.repeat(rest[None], 2, axis=0), np.repeat(target[None], 6, axis=0)])
        after = np.repeat(target[None], 4, axis=0)
        results = []
        outputs, expected, _, _ = drive_with_switch(
            node, before, after,
            lambda: results.append(node.set_parameter('omega_n', parameters['omega_n'])))
        assert results[0].successful, results[0].reason
        # The move in progress goes on exactly as without the call.
        np.testing.assert_allclose(outputs, expected, rtol=0, atol=1e-9)
        node.graph.spin(0.5)
        assert (len(node.trains), len(node.taps)) == (trains, taps), \
            'the latched shaper tables were republished though no shaper changed'
        # A change that does change the shaper still publishes its tables.
        assert node.set_parameter('omega_n', parameters['omega_n'] + 1.0).successful
        node.graph.spin_until(lambda: len(node.trains) > trains and len(node.taps) > taps, 5.0,
                              'the tables of the new shaper')
        assert _taps_are(node, node.graph.shaper_parameters())
    finally:
        node.restore()


def _shaper_status(node, diagnostics):
    """Return the values of the next shaper status the node publishes on /diagnostics."""
    count = len(diagnostics)
    node.graph.spin_until(lambda: len(diagnostics) > count, 10.0, '/diagnostics')
    [status] = [s for s in diagnostics[-1].status if s.name.endswith(': shaper')]
    return {kv.key: kv.value for kv in status.values}


def test_an_omega_n_retune_is_retimed_and_a_zeta_retune_designed(node):
    """omega_n alone retimes the design at another omega_n: no design in the worker."""
    diagnostics = node.graph.subscribe(DiagnosticArray, '/diagnostics')
    try:
        parameters = node.graph.shaper_parameters()
        before = _shaper_status(node, diagnostics)
        assert node.set_parameter('omega_n', parameters['omega_n'] * 1.37).successful
        assert _taps_are(node, node.graph.shaper_parameters())
        rescaled = _shaper_status(node, diagnostics)
        assert int(rescaled['designs_rescaled']) == int(before['designs_rescaled']) + 1
        assert rescaled['designs_in_worker'] == before['designs_in_worker']
        assert node.set_parameter('zeta', parameters['zeta'] * 1.37).successful
        assert _taps_are(node, node.graph.shaper_parameters())
        designed = _shaper_status(node, diagnostics)
        assert designed['designs_rescaled'] == rescaled['designs_rescaled']
        # Sent to the worker (and designed there, or by the node if the worker was starved).
        assert int(designed['designs_in_worker']) == int(rescaled['designs_in_worker']) + 1
    finally:
        node.restore()
