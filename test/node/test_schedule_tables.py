"""
The latched shaper tables after schedule updates: at most every SHAPER_PUBLISH_PERIOD_S.

The first update's at once, the shaper in force always within the period; no ROS graph (the
node's ``_publish_shaper`` is counted).
"""

from peis_ros.node.schedules import Schedules, SHAPER_PUBLISH_PERIOD_S, STALE_CHECK_S
import pytest

PERIOD_NS = round(SHAPER_PUBLISH_PERIOD_S * 1e9)


class CountingNode:
    """Stands in for the node: counts its publications of the shaper tables."""

    def __init__(self):
        self.published = 0

    def _publish_shaper(self):
        self.published += 1


@pytest.fixture
def schedules():
    """Return Schedules' table state alone (built without a node: only that is used)."""
    schedules = Schedules.__new__(Schedules)
    schedules.node = CountingNode()
    schedules._tables_behind = False
    schedules._tables_published_ns = -(1 << 62)
    return schedules


def test_the_tables_follow_updates_at_most_every_period(schedules):
    node = schedules.node
    assert schedules._publish_tables(0) == STALE_CHECK_S and node.published == 0
    schedules._tables_behind = True  # an update
    assert schedules._publish_tables(10) == STALE_CHECK_S and node.published == 1
    # Updates within the period: held, the thread told when to publish them.
    schedules._tables_behind = True
    wait_s = schedules._publish_tables(10 + PERIOD_NS // 2)
    assert node.published == 1 and wait_s == pytest.approx(SHAPER_PUBLISH_PERIOD_S / 2)
    schedules._tables_behind = True
    assert schedules._publish_tables(10 + PERIOD_NS - 1) == pytest.approx(1e-9)
    assert node.published == 1
    # The period over: the shaper in force is published, once.
    schedules._publish_tables(10 + PERIOD_NS)
    assert node.published == 2 and not schedules._tables_behind
    schedules._publish_tables(10 + 3 * PERIOD_NS)
    assert node.published == 2
