"""
Test-wide environment: ROS discovery on loopback only, strict message fields, Agg plots.

Set before anything imports rclpy: Fast DDS reads the discovery range when a context starts.
"""

import fcntl
import os
import random

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_PYTHON_CHECK_FIELDS'] = '1'
os.environ.setdefault('MPLBACKEND', 'Agg')

# Domain IDs 1..200 are safe with the default DDS port mapping.
_DOMAIN_IDS = range(1, 201)
_LOCK_DIR = '/tmp'


@pytest.fixture
def ros_domain_id(monkeypatch):
    """
    Hold a ROS_DOMAIN_ID no other test (of this or a parallel run) uses, and export it.

    The id is reserved with an exclusive lock on a file in /tmp, held for the test's duration.
    """
    ids = list(_DOMAIN_IDS)
    random.shuffle(ids)
    for domain_id in ids:
        lock = open(os.path.join(_LOCK_DIR, f'peis_ros_domain_{domain_id}.lock'), 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
        try:
            yield domain_id
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            lock.close()
        return
    pytest.fail('no free ROS_DOMAIN_ID in 1..200')
