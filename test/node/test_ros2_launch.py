"""
``ros2 launch peis_ros ...`` with every shipped config, as a user runs it.

After ``colcon build``: peis_shaper.launch.py with ``config:=`` each installed shaper config,
``namespace:=`` and ``node_name:=``; the node must come up under that name and namespace with
every parameter the file gives it, read as rcl reads a parameter file (the keys that match
the node's fully qualified name, ``/**`` wildcards included: a file keyed by one node name is
silently ignored under another), its topics moved into the namespace, shape a setpoint
published there, and a Ctrl-C through the process group (the terminal's SIGINT reaching
launch and the node, then launch's forwarded one) must end everything with exit code 0,
launch reporting ``process has finished cleanly``, no traceback, no ``process has died``.
peis_adaptive.launch.py runs the identifier's config the same way, and a double Ctrl-C ends
both nodes cleanly. Every file in config/ is one of these cases. Skipped, with the reason,
where the ros2 CLI and launch are not installed.
"""

import os
import signal
import subprocess
import time

import numpy as np
from peis_ros.config.params_files import parameters_for
import pytest
from ros_helpers import build_message, CONFIG_DIR, Graph, MESSAGE_TYPES, NodeProcess
from ros_helpers import oracle, read_message, ros2cli_missing, VENV_BIN, wait_for_output
from ros_helpers import workspace_env

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(ros2cli_missing() is not None,
                                 reason=str(ros2cli_missing()))]

# shaper config: (channel type, input topic, output topic, a setpoint)
CONFIGS = {
    'peis_shaper.yaml': ('float64_multi_array', 'setpoint', 'setpoint_shaped', [0.5, -1.0]),
    'arm_joint_state.yaml': ('joint_state', 'joint_command', 'joint_command_shaped',
                             [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
    'crane_twist_stamped.yaml': ('twist_stamped', 'cmd_vel', 'cmd_vel_shaped',
                                 [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]),
    'arm_per_joint_modes.yaml': ('joint_state', 'arm', 'arm_shaped', [0.1, -0.2, 0.3]),
}
# The identifier's config: the default identifier_config of peis_adaptive.launch.py.
IDENTIFIER_CONFIG = 'peis_identifier.yaml'


def test_every_shipped_config_is_launched():
    """A new file in config/ must get a launch case (a config nobody ran can be ignored)."""
    shipped = {name for name in os.listdir(CONFIG_DIR) if name.endswith('.yaml')}
    assert shipped == set(CONFIGS) | {IDENTIFIER_CONFIG}, shipped


class LaunchProcess(NodeProcess):
    """``ros2 launch peis_ros peis_shaper.launch.py arguments`` in its own process group."""

    def __init__(self, domain_id, arguments, env):
        super().__init__(domain_id, command=[], env=env)
        self.args = [f'{VENV_BIN}/ros2', 'launch', 'peis_ros', 'peis_shaper.launch.py'] + \
            list(arguments)


def _config_values(name, fully_qualified_name):
    """Return the parameters config/``name`` gives the node of that name, as rcl reads them."""
    import yaml  # PyYAML comes with the ros2 CLI (launch needs it)
    with open(f'{CONFIG_DIR}/{name}') as config:
        return parameters_for(yaml.safe_load(config), fully_qualified_name)


def _assert_parameters(graph, node, values):
    """Assert that ``node`` holds every parameter of ``values`` at its value."""
    assert values, f'the config gives {node} no parameter'
    held = graph.get_parameters(list(values), node)
    for name, value in values.items():
        if isinstance(value, list):
            held[name] = list(held[name])
        assert held[name] == value, (name, held[name], value)


@pytest.mark.parametrize('config', list(CONFIGS))
def test_launch_each_config_with_namespace_and_name_then_ctrl_c(
        colcon_install, config, ros_domain_id):
    channel_type, input_topic, output_topic, setpoint = CONFIGS[config]
    installed = colcon_install / 'peis_ros' / 'share' / 'peis_ros' / 'config' / config
    env = workspace_env(colcon_install, ros_domain_id)
    arguments = [f'config:={installed}', 'namespace:=cell_1', 'node_name:=shaper_a']
    with LaunchProcess(ros_domain_id, arguments, env) as launch:
        wait_for_output(launch, 'shaping ', timeout=60.0)
        graph = Graph(ros_domain_id)
        try:
            values = _config_values(config, '/cell_1/shaper_a')
            _assert_parameters(graph, '/cell_1/shaper_a', values)
            parameters = graph.shaper_parameters('/cell_1/shaper_a')
            msg_type = MESSAGE_TYPES[channel_type]
            outputs = graph.subscribe(msg_type, f'/cell_1/{output_topic}')
            graph.wait_for_publisher(f'/cell_1/{output_topic}')
            publisher = graph.publisher(msg_type, f'/cell_1/{input_topic}')
            joints = values.get(f"{values['channels'][0]}.joints")
            n = len(setpoint)
            publisher.publish(build_message(channel_type, setpoint, joints=joints))
            graph.spin_until(lambda: len(outputs) >= 20, 15.0, 'shaped setpoints')
            shaped = np.array([read_message(channel_type, m) for m in outputs[:20]])
            if channel_type == 'twist_stamped':  # a velocity: shaped from 0
                expected = oracle(parameters, np.repeat([setpoint], 20, axis=0),
                                  initial=np.zeros(n))
                np.testing.assert_allclose(shaped, expected, rtol=0, atol=1e-12)
            else:  # a position: at rest at the first setpoint
                np.testing.assert_array_equal(shaped, np.repeat([setpoint], 20, axis=0))
        finally:
            graph.close()
        code = launch.stop(timeout=30.0)
        output = launch.output()
    assert code == 0, f'exit {code}:\n{output}'
    assert 'process has finished cleanly' in output, output
    assert 'process has died' not in output, output
    assert 'Traceback' not in output, output
    assert 'sets nothing' not in output, output


def _group_processes(pgid):
    """Return [(pid, command line)] of the live processes in process group ``pgid``."""
    found = []
    for entry in os.listdir('/proc'):
        try:
            with open(f'/proc/{entry}/stat', 'rb') as stat:
                fields = stat.read().rsplit(b')', 1)[1].split()
            with open(f'/proc/{entry}/cmdline', 'rb') as cmdline:
                command = cmdline.read().replace(b'\0', b' ').decode(errors='replace').strip()
        except (OSError, ValueError):
            continue
        # pgrp: field 5 of proc(5), the third after the command.
        if int(fields[2]) == pgid and fields[0] != b'Z':
            found.append((int(entry), command))
    return found


def _wait_or_report(launch, timeout_s):
    """
    Return the launch's exit code; fail with what still runs and where, if it does not end.

    On a timeout every process left in the group gets SIGABRT: with PYTHONFAULTHANDLER set
    (the test's environment), each Python process prints every thread's stack into the
    launch's output first, so an intermittent hang says where it hangs.
    """
    try:
        return launch.wait(timeout_s)
    except subprocess.TimeoutExpired:
        alive = _group_processes(launch.process.pid)
        for pid, _ in alive:
            try:
                os.kill(pid, signal.SIGABRT)
            except ProcessLookupError:
                pass
        time.sleep(3.0)
        pytest.fail(f'still running {timeout_s:g} s after the signals; left in its group: '
                    f'{alive}\n{launch.output()}')


class AdaptiveLaunch(NodeProcess):
    """``ros2 launch peis_ros peis_adaptive.launch.py arguments`` in its own process group."""

    def __init__(self, domain_id, arguments, env):
        super().__init__(domain_id, command=[], env=env)
        self.args = [f'{VENV_BIN}/ros2', 'launch', 'peis_ros', 'peis_adaptive.launch.py'] + \
            list(arguments)


def test_adaptive_launch_runs_the_identifier_config_and_a_double_ctrl_c_ends_it_cleanly(
        colcon_install, ros_domain_id):
    """Both nodes start on their configs; Ctrl-C twice 0.3 s apart (issue 26): exit 0."""
    env = dict(workspace_env(colcon_install, ros_domain_id), PYTHONFAULTHANDLER='1')
    with AdaptiveLaunch(ros_domain_id, ['namespace:=cell_2'], env) as launch:
        wait_for_output(launch, 'shaping ', timeout=60.0)
        wait_for_output(launch, 'identifying ', timeout=60.0)
        graph = Graph(ros_domain_id)
        try:
            _assert_parameters(graph, '/cell_2/peis_identifier',
                               _config_values(IDENTIFIER_CONFIG, '/cell_2/peis_identifier'))
            _assert_parameters(graph, '/cell_2/peis_shaper',
                               _config_values('peis_shaper.yaml', '/cell_2/peis_shaper'))
        finally:
            graph.close()
        for _ in range(2):
            os.killpg(launch.process.pid, signal.SIGINT)
            time.sleep(0.3)
        code = _wait_or_report(launch, 30.0)
        output = launch.output()
    # When both nodes have ended within the 0.3 s, launch itself may be past its own signal
    # handling when the second SIGINT lands and die of it (-2, launch's exit, not a node's):
    # accepted only with both nodes finished cleanly, checked below.
    assert code in (0, -signal.SIGINT), f'exit {code}:\n{output}'
    assert output.count('process has finished cleanly') == 2, output
    assert 'process has died' not in output, output
    assert 'Traceback' not in output, output
    assert 'sets nothing' not in output, output
