"""The layers: the core, the configuration layer and the design worker import no ROS module."""

import json
import subprocess
import sys

# Modules of ROS (rclpy and the message packages); none may be imported by the pure layers.
ROS_PREFIXES = ('rclpy', 'rcl_interfaces', 'rpyutils', 'builtin_interfaces', 'std_msgs',
                'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs')
PURE_MODULES = ('peis_ros.impulse_train', 'peis_ros.pei', 'peis_ros.shapers',
                'peis_ros.discrete', 'peis_ros.sensitivity', 'peis_ros.streaming',
                'peis_ros.plant', 'peis_ros.config', 'peis_ros.design_worker',
                'peis_ros.runtime', 'peis_ros.compat', 'peis_ros.cli', 'peis_ros.design',
                'peis_ros.figures')


def _ros_modules_after(code):
    """Run ``code`` in a fresh interpreter; return the ROS modules it left in sys.modules."""
    probe = (f'{code}\nimport json, sys\n'
             f'print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in '
             f'{ROS_PREFIXES!r})))')
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_pure_layers_import_no_ros():
    for module in PURE_MODULES:
        assert _ros_modules_after(f'import {module}') == [], module


def test_the_design_worker_designs_without_ros():
    """A design through the worker process: neither this process nor the worker loads ROS."""
    code = """
from peis_ros.config import ShaperConfig
from peis_ros.design_worker import DesignWorker
worker = DesignWorker()
worker.start()
train = worker.design(ShaperConfig.defaults(humps=3))
assert train is not None and train.name == 'pei3', train
pool = worker._pool
ros = pool.submit(eval, "sorted(m for m in __import__('sys').modules "
                        "if m.split('.')[0] in %r)" % (ROS_NAMES,)).result(60)
assert ros == [], ros  # the worker's modules
worker.close()
""".replace('ROS_NAMES', repr(ROS_PREFIXES))
    assert _ros_modules_after(code) == []
