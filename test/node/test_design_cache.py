"""
The node's DesignCache: designs kept, refusals kept, and (schedules) omega_n changes rescaled.

No ROS and no worker process: the cache designs in this process when it has no worker.
"""

import numpy as np
from peis_ros.config.plan import build_shaper, ShaperConfig
from peis_ros.config.schema import ConfigError
from peis_ros.node.design_worker import DesignCache
import pytest

SAMPLE_PERIOD = 1e-3


def assert_designs_equal(design, expected, tolerance=1e-12):
    """Assert two ShaperDesigns have the same config, train and taps (to ``tolerance``)."""
    assert design.config == expected.config
    np.testing.assert_allclose(design.train.times, expected.train.times, rtol=0, atol=tolerance)
    np.testing.assert_allclose(design.train.amplitudes, expected.train.amplitudes, rtol=0,
                               atol=tolerance)
    assert np.array_equal(design.discrete.delays, expected.discrete.delays)
    np.testing.assert_allclose(design.discrete.weights, expected.discrete.weights, rtol=0,
                               atol=tolerance)


class CountingCache(DesignCache):
    """A DesignCache that counts its full designs (the ones a worker would do)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.built = []

    def _build(self, config):
        self.built.append(config)
        return super()._build(config)


def pei2(omega_n, **values):
    """Return the PEI-IS2 configuration of ``omega_n`` (rad/s) with ``values`` replaced."""
    return ShaperConfig.defaults(**{'shaper': 'pei', 'humps': 2, 'zeta': 0.05,
                                    'omega_n': omega_n, **values})


def test_an_omega_n_schedule_designs_once_and_rescales_from_that_design():
    cache = CountingCache(SAMPLE_PERIOD, rescale=True)
    cache.design(pei2(12.0))
    omegas = [12.0 + 0.37 * step for step in range(1, 40)]
    for omega_n in omegas:
        assert_designs_equal(cache.design(pei2(omega_n)),
                             build_shaper(pei2(omega_n), SAMPLE_PERIOD))
    assert cache.built == [pei2(12.0)] and cache.rescaled == len(omegas)
    # Every rescale is of the one designed train: no rounding piles up over the steps.
    assert_designs_equal(cache.design(pei2(12.0 + 0.37 * 40)),
                         build_shaper(pei2(12.0 + 0.37 * 40), SAMPLE_PERIOD), 1e-14)
    # A zeta change is designed, and rescaled from afterwards.
    cache.design(pei2(15.0, zeta=0.07))
    cache.design(pei2(16.0, zeta=0.07))
    assert cache.built[-1] == pei2(15.0, zeta=0.07) and len(cache.built) == 2


def test_an_added_design_is_a_source():
    cache = CountingCache(SAMPLE_PERIOD, rescale=True)
    cache.add(build_shaper(pei2(12.0, enabled=False), SAMPLE_PERIOD))
    assert cache.design(pei2(12.0)).config == pei2(12.0)
    assert_designs_equal(cache.design(pei2(13.0)), build_shaper(pei2(13.0), SAMPLE_PERIOD))
    assert cache.built == [] and cache.rescaled == 1


@pytest.mark.parametrize('values', [{'shaper': 'si'}, {'shaper': 'auto'}, {'shaper': 'ei'},
                                    {'shaper': 'ei3', 'zeta': 0.0}])
def test_rated_shapers_are_designed_at_every_omega_n(values):
    cache = CountingCache(SAMPLE_PERIOD, rescale=True)
    for omega_n in (12.0, 13.0, 14.0):
        cache.design(pei2(omega_n, **values))
    assert len(cache.built) == 3 and cache.rescaled == 0


def test_without_rescale_every_new_omega_n_is_designed():
    cache = CountingCache(SAMPLE_PERIOD)
    cache.add(build_shaper(pei2(12.0), SAMPLE_PERIOD))
    for omega_n in (13.0, 14.0, 13.0):
        cache.design(pei2(omega_n))
    assert cache.built == [pei2(13.0), pei2(14.0)] and cache.rescaled == 0


def test_a_rescale_the_rate_cannot_take_is_refused_and_remembered():
    cache = CountingCache(1e-2, rescale=True)
    cache.design(ShaperConfig.defaults(shaper='zvd', zeta=0.0, omega_n=3.0))
    fast = ShaperConfig.defaults(shaper='zvd', zeta=0.0, omega_n=400.0)
    for _ in range(2):
        with pytest.raises(ConfigError, match='too low'):
            cache.design(fast)
    assert len(cache.built) == 1 and cache.rescaled == 0
