"""
Test-wide environment: ROS discovery on loopback only, strict message fields, Agg plots.

Set before anything imports rclpy: Fast DDS reads the discovery range when a context starts.
"""

import os

from hypothesis import settings
from peis_ros.tools.domain_ids import NoFreeDomainId, reserved_domain_id
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_PYTHON_CHECK_FIELDS'] = '1'
os.environ.setdefault('MPLBACKEND', 'Agg')

# Hypothesis: in CI (CI set, as .ci/run does) every run draws the same examples and keeps no
# example database, so a failure repeats on the next run and on another machine; locally the
# draws vary (more coverage over time) and failures are saved in .hypothesis/. Both print the
# reproduction blob. HYPOTHESIS_PROFILE=ci|dev overrides the choice.
settings.register_profile('ci', derandomize=True, database=None, print_blob=True)
settings.register_profile('dev', print_blob=True)
_PROFILE = os.environ.get('HYPOTHESIS_PROFILE') or ('ci' if os.environ.get('CI') else 'dev')
settings.load_profile(_PROFILE)


@pytest.fixture
def ros_domain_id(monkeypatch):
    """Hold a ROS_DOMAIN_ID no other test (of this or a parallel run) uses, and export it."""
    try:
        with reserved_domain_id() as domain_id:
            monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
            yield domain_id
    except NoFreeDomainId as error:
        pytest.fail(str(error))


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """
    Build the package with colcon once per run in a scratch workspace; return install/.

    Under pytest-xdist the workers of a run share one build: the first to need it builds it
    in their common temporary directory under a file lock, the others wait and reuse it (a
    build that failed is tried again, so each worker reports the failure).
    """
    from ros_helpers import colcon_build
    run = os.environ.get('PYTEST_XDIST_TESTRUNUID')
    if run is None:
        return colcon_build(tmp_path_factory.mktemp('colcon_ws'))
    import fcntl
    shared = tmp_path_factory.getbasetemp().parent
    workspace = shared / f'colcon_ws_{run}'
    built = shared / f'colcon_ws_{run}.built'
    with open(shared / f'colcon_ws_{run}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not built.exists():
                if workspace.exists():
                    import shutil
                    shutil.rmtree(workspace)
                workspace.mkdir()
                colcon_build(workspace)
                built.touch()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return workspace / 'install'


@pytest.fixture
def context(ros_domain_id):
    """Yield an rclpy context of its own, initialized on the test's domain; shut it down."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def cold_evaluations(monkeypatch):
    """Count the cold PEI solver's evaluations of the hump conditions (the list of calls)."""
    from peis_ros.core.pei import exact
    calls = []
    conditions = exact._conditions

    def counted(*args, **kwargs):
        calls.append(args)
        return conditions(*args, **kwargs)
    monkeypatch.setattr(exact, '_conditions', counted)
    return calls


def pytest_collection_modifyitems(items):
    """
    Run the linters (and the layer rule) first, the rest in their usual order.

    flake8 forks its workers; forked from a process in which threads of earlier ROS tests
    still run, a worker can deadlock on a lock such a thread held (seen: the whole suite stuck
    in test_flake8 after test/node/).
    """
    first = [item for item in items
             if item.get_closest_marker('linter') or item.path.name == 'test_layers.py']
    items[:] = first + [item for item in items if item not in first]
