"""
The node driven with the real ``ros2`` command, after ``colcon build``, as a user drives it.

``ros2 run peis_ros peis_shaper`` on each shipped config; ``ros2 param get/set/describe/list/
dump/load`` against it (``--no-daemon``: no ros2 daemon is left behind); the dumped file
restarts the node with the same tuning (``--params-file``) and ``ros2 param load`` applies
its live values to a running node (the read-only ones are refused by name, as rclpy refuses
them); Ctrl-C through the process group ends ``ros2 run`` and the node with exit code 0.
Skipped, with the reason, where the ros2 CLI is not installed (../shared/ros2cli/install.sh).
"""

import concurrent.futures
import os

from peis_ros.config.params_files import flatten
import pytest
from ros_helpers import NodeProcess, ros2, ros2cli_missing, wait_for_output, workspace_env

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(ros2cli_missing() is not None,
                                 reason=str(ros2cli_missing()))]

CONFIGS = ('peis_shaper.yaml', 'arm_joint_state.yaml', 'crane_twist_stamped.yaml')
# --timeout: how long ros2 waits for the node to appear (it polls the graph). The discovery
# spin (--spin-time, waited in full twice by each command: once to find the node, once more
# before the service call, which then waits for the services by itself) is the CLI's default
# 0.5 s, as a user types the command; `param list` has no wait for the node, so its spin is
# longer.
NO_DAEMON = ['--no-daemon', '--timeout', '20']
LIST = ['--no-daemon', '--spin-time', '3']


def _config(install, name):
    return str(install / 'peis_ros' / 'share' / 'peis_ros' / 'config' / name)


def _run(install, domain_id, ros_args):
    """Return ``ros2 run peis_ros peis_shaper --ros-args ros_args`` as a NodeProcess."""
    env = workspace_env(install, domain_id)
    return NodeProcess(domain_id, ros_args, command=[os.path.join(
        os.path.dirname(env['PATH'].split(os.pathsep)[0]), 'bin', 'ros2'),
        'run', 'peis_ros', 'peis_shaper'], env=env)


def _dump(env, node='/peis_shaper'):
    """Return ``ros2 param dump node`` parsed: {name: value} of ros__parameters."""
    return _parsed_dump(ros2(['param', 'dump', node] + NO_DAEMON, env).stdout, node)


def _parsed_dump(text, node='/peis_shaper'):
    """Return {name: value} of the ros__parameters of ``node`` in the dump ``text``."""
    import yaml  # PyYAML comes with the ros2 CLI (ros2param needs it)
    document = yaml.safe_load(text)
    [(key, body)] = document.items()
    assert key == node, text
    return flatten(body['ros__parameters'])


def _listed(env, node='/peis_shaper', tries=5):
    """
    Return the names ``ros2 param list node`` prints.

    ``param list`` has no --timeout: it gives up with "Node not found" when discovery has not
    shown the node within its spin time, so it is asked again, as a user would, a few times.
    """
    for _ in range(tries - 1):
        done = ros2(['param', 'list', node] + LIST, env, check=False)
        if done.returncode == 0 or 'Node not found' not in done.stdout + done.stderr:
            break
    else:
        done = ros2(['param', 'list', node] + LIST, env)
    assert done.returncode == 0, f'param list {node}: exit {done.returncode}\n{done.stderr}'
    return {line.strip() for line in done.stdout.splitlines() if line.strip()}


def _stop(process):
    code = process.stop()
    output = process.output()
    assert code == 0, f'exit {code}:\n{output}'
    assert 'Traceback' not in output, output
    return output


@pytest.mark.parametrize('config', CONFIGS)
def test_param_dump_gives_every_parameter_and_restarts_the_same(colcon_install, config,
                                                                ros_domain_id, tmp_path):
    env = workspace_env(colcon_install, ros_domain_id)
    with _run(colcon_install, ros_domain_id, ['--params-file',
                                              _config(colcon_install, config)]) as node:
        wait_for_output(node, 'shaping ')
        listed = _listed(env)
        # A live retune first, so that the dump holds more than the file.
        done = ros2(['param', 'set', '/peis_shaper', 'vtol', '0.04'] + NO_DAEMON, env)
        assert 'Set parameter successful' in done.stdout, done.stdout
        # One dump, checked and written to the file the node restarts on.
        text = ros2(['param', 'dump', '/peis_shaper'] + NO_DAEMON, env).stdout
        dumped = _parsed_dump(text)
        assert set(dumped) == listed, (sorted(set(dumped) ^ listed), dumped)
        assert dumped['vtol'] == 0.04
        for name in ('shaper', 'humps', 'zeta', 'omega_n', 'rate_hz', 'channels'):
            assert name in dumped
        _stop(node)
    path = tmp_path / 'dumped.yaml'
    path.write_text(text)
    with _run(colcon_install, ros_domain_id, ['--params-file', str(path)]) as node:
        wait_for_output(node, 'shaping ')
        assert _dump(env) == dumped
        _stop(node)


def test_param_get_set_describe_and_load(colcon_install, ros_domain_id, tmp_path):
    env = workspace_env(colcon_install, ros_domain_id)
    default = _config(colcon_install, 'peis_shaper.yaml')
    with _run(colcon_install, ros_domain_id, ['--params-file', default]) as node:
        wait_for_output(node, 'shaping ')
        get = ros2(['param', 'get', '/peis_shaper', 'zeta'] + NO_DAEMON, env)
        assert get.stdout.strip() == 'Double value is: 0.05', get.stdout
        done = ros2(['param', 'set', '/peis_shaper', 'zeta', '0.1'] + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout
        get = ros2(['param', 'get', '/peis_shaper', 'zeta'] + NO_DAEMON, env)
        assert get.stdout.strip() == 'Double value is: 0.1', get.stdout
        # A refusal carries the reason and changes nothing (ros2 param set still exits 0).
        done = ros2(['param', 'set', '/peis_shaper', 'vtol', '0.45'] + NO_DAEMON, env)
        refusal = done.stdout + done.stderr
        assert refusal.startswith('Setting parameter failed: vtol=0.45'), refusal
        assert 'the node keeps running' in refusal, refusal
        get = ros2(['param', 'get', '/peis_shaper', 'vtol'] + NO_DAEMON, env)
        assert get.stdout.strip() == 'Double value is: 0.05', get.stdout
        done = ros2(['param', 'set', '/peis_shaper', 'rate_hz', '50.0'] + NO_DAEMON, env)
        refusal = done.stdout + done.stderr
        assert refusal.startswith('Setting parameter failed'), refusal
        assert 'read-only' in refusal, refusal

        describe = ros2(['param', 'describe', '/peis_shaper', 'omega_n', 'setpoint.interface']
                        + NO_DAEMON, env).stdout
        assert 'Parameter name: omega_n' in describe and 'Type: double' in describe
        assert 'Natural frequency of the mode to cancel, rad/s' in describe, describe
        assert 'Min value: 0.001' in describe and 'Max value: 100000.0' in describe, describe
        assert 'Parameter name: setpoint.interface' in describe, describe
        assert 'Read only: true' in describe.split('setpoint.interface')[1], describe
        assert 'one of: position, velocity' in describe, describe

        # A file of another tuning (e.g. a dump of a tuned node) loaded live: its live values
        # are applied, read-only ones refused by name (rclpy refuses any change to those).
        tuned = tmp_path / 'tuned.yaml'
        tuned.write_text('/peis_shaper:\n  ros__parameters:\n    zeta: 0.02\n'
                         '    omega_n: 20.0\n    humps: 3\n    enabled: false\n'
                         '    rate_hz: 100.0\n')
        done = ros2(['param', 'load', '/peis_shaper', str(tuned)] + NO_DAEMON, env)
        load = done.stdout + done.stderr
        for name in ('zeta', 'omega_n', 'humps', 'enabled'):
            assert f'Set parameter {name} successful' in load, load
        assert 'Set parameter rate_hz failed' in load, load
        dumped = _dump(env)
        assert (dumped['zeta'], dumped['omega_n'], dumped['humps'], dumped['enabled']) == \
            (0.02, 20.0, 3, False), dumped
        output = _stop(node)
    assert 'now shaping with' in output, output


def test_ctrl_c_of_ros2_run_exits_cleanly(colcon_install, ros_domain_id):
    with _run(colcon_install, ros_domain_id, []) as node:
        wait_for_output(node, 'shaping ')
        # NodeProcess.stop: SIGINT to the process group (ros2 run and the node), as Ctrl-C.
        _stop(node)


def test_per_axis_and_mode_parameters_with_ros2_param(colcon_install, ros_domain_id):
    """config/arm_per_joint_modes.yaml: ros2 param set of a per-joint list and a mode."""
    env = workspace_env(colcon_install, ros_domain_id)
    config = _config(colcon_install, 'arm_per_joint_modes.yaml')
    with _run(colcon_install, ros_domain_id, ['--params-file', config]) as node:
        wait_for_output(node, 'shaping ')
        done = ros2(['param', 'set', '/peis_shaper', 'arm.omega_n', '[18.8, 26.0, 31.4]']
                    + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout + done.stderr
        # Integers for a double list, and the empty list (the node-wide zeta again).
        done = ros2(['param', 'set', '/peis_shaper', 'arm.zeta', '[0]'] + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout + done.stderr
        done = ros2(['param', 'set', '/peis_shaper', 'arm.zeta', '[]'] + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout + done.stderr
        done = ros2(['param', 'set', '/peis_shaper', 'base.omega_n', '60.0'] + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout + done.stderr
        done = ros2(['param', 'set', '/peis_shaper', 'arm.omega_n', '[18.0, 25.0]']
                    + NO_DAEMON, env)
        refusal = done.stdout + done.stderr
        assert refusal.startswith('Setting parameter failed: arm.omega_n=[18.0, 25.0]: '
                                  'arm.omega_n has 2 values but channel arm has 3 axes'), refusal
        dumped = _dump(env)
        assert dumped['arm.omega_n'] == [18.8, 26.0, 31.4], dumped
        assert dumped['arm.zeta'] == [] and dumped['base.omega_n'] == 60.0, dumped
        assert dumped['modes'] == ['base'], dumped
        _stop(node)


def test_a_params_file_that_sets_nothing_on_the_node_is_a_start_up_warning(
        colcon_install, ros_domain_id, tmp_path):
    """A file keyed by another node name is ignored by rcl: the node says so (issue 26)."""
    keyed = tmp_path / 'keyed_by_name.yaml'
    keyed.write_text('peis_shaper:\n  ros__parameters:\n    rate_hz: 500.0\n'
                     'other_node:\n  ros__parameters:\n    zeta: 0.1\n')
    applies = _config(colcon_install, 'peis_shaper.yaml')
    with _run(colcon_install, ros_domain_id, ['--params-file', str(keyed), '--params-file',
                                              applies, '-r', '__node:=arm_shaper']) as node:
        wait_for_output(node, 'shaping ')
        output = _stop(node)
    [warning] = [line for line in output.splitlines() if 'sets nothing' in line]
    assert f'--params-file {keyed} sets nothing on this node (/arm_shaper)' in warning, warning
    assert "node keys are 'peis_shaper', 'other_node'" in warning, warning
    assert 'WARN' in warning and "'/**' matches any name" in warning, warning
    assert 'at 100 Hz' in output, output  # the shipped file applied, the other one not


def test_run_time_refusals_say_what_to_write(colcon_install, ros_domain_id):
    """``ros2 param set`` of a misspelled name or a value of the wrong type (issue 26)."""
    env = workspace_env(colcon_install, ros_domain_id)
    with _run(colcon_install, ros_domain_id, []) as node:
        wait_for_output(node, 'shaping ')
        expected = {
            ('omegan_n', '20.0'): "Setting parameter failed: unknown parameter 'omegan_n' (did "
                                  "you mean 'omega_n'?): the node has no such parameter",
            ('omega_n', '1e3'): "Setting parameter failed: omega_n='1e3' is a string; it must "
                                'be a double (write 1000.0 or 1.0e+3',
            ('humps', '2.0'): 'Setting parameter failed: humps=2.0 is a double; it must be an '
                              'integer (write 2)',
        }
        # The refused sets change nothing, so they run side by side (each a ros2 process).
        with concurrent.futures.ThreadPoolExecutor(max_workers=len(expected)) as pool:
            done = {key: pool.submit(ros2, ['param', 'set', '/peis_shaper', *key] + NO_DAEMON,
                                     env) for key in expected}
        wrong = []
        for (name, value), refusal in expected.items():
            printed = done[name, value].result().stdout + done[name, value].result().stderr
            if not printed.startswith(refusal):
                wrong.append((name, value, printed))
        assert not wrong, wrong
        # A double written as the refusal says (YAML 1.1: a '.' and a signed exponent) is taken.
        done = ros2(['param', 'set', '/peis_shaper', 'omega_n', '1.5e+1'] + NO_DAEMON, env)
        assert done.stdout.strip() == 'Set parameter successful', done.stdout + done.stderr
        assert _dump(env)['omega_n'] == 15.0
        _stop(node)
