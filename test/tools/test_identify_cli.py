"""Tests of ``peis_identify``: CSV in, table / JSON / YAML / plot out, one-line errors."""

import json
import math
import os
import subprocess
import sys

from figure_checks import assert_curves_drawn
import numpy as np
from peis_ros.core.plant import Mode, simulate
from peis_ros.identification.identify import identify
from peis_ros.identification.records import damped_sinusoids
from peis_ros.tools import identify_cli
import pytest
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def write_csv(path, columns):
    names = list(columns)
    rows = np.column_stack([columns[name] for name in names])
    with open(path, 'w') as stream:
        stream.write(','.join(names) + '\n')
        for row in rows:
            stream.write(','.join(repr(float(v)) for v in row) + '\n')
    return str(path)


@pytest.fixture
def two_mode_csv(tmp_path):
    rng = np.random.default_rng(4)
    rate, samples = 200.0, 2000
    clean = damped_sinusoids([(3.0, 0.02, 1.0, 0.3), (7.5, 0.01, 0.3, 1.0)], rate, samples)
    accel = clean + 0.01 * rng.standard_normal(samples) + 9.81
    return write_csv(tmp_path / 'ring.csv', {'time': np.arange(samples) / rate,
                                             'accel_x': accel})


def run_cli(*args):
    return subprocess.run([sys.executable, '-m', 'peis_ros.tools.identify_cli', *args],
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def test_json_sorted_by_frequency_and_table(two_mode_csv):
    done = run_cli(two_mode_csv, '--json')
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    frequencies = [mode['frequency_hz'] for mode in data['modes']]
    assert frequencies == sorted(frequencies) and len(frequencies) == 2
    assert frequencies[0] == pytest.approx(3.0, rel=0.005)
    assert frequencies[1] == pytest.approx(7.5, rel=0.01)
    for key in ('omega_n', 'zeta', 'amplitude', 'frequency_se_hz', 'zeta_se', 'confidence'):
        assert key in data['modes'][0]
    assert data['modes'][0]['omega_n'] == pytest.approx(2 * math.pi * frequencies[0])
    assert identify_cli.main([two_mode_csv]) == 0


def test_yaml_is_a_shaper_parameter_file_for_the_strongest_mode(two_mode_csv, tmp_path):
    done = run_cli(two_mode_csv, '--yaml', '--plot', str(tmp_path / 'fit.png'))
    assert done.returncode == 0, done.stderr
    parameters = yaml.safe_load(done.stdout)['/**']['ros__parameters']
    assert parameters['omega_n'] == pytest.approx(2 * math.pi * 3.0, rel=0.005)
    assert parameters['zeta'] == pytest.approx(0.02, rel=0.15)
    assert '7.5' in done.stdout  # the other mode, as a comment
    # The fitted model (dashed, matplotlib's first colour) is drawn, not only a PNG header.
    assert_curves_drawn(tmp_path / 'fit.png', ['C0'], 150)
    from peis_ros.config.schema import check_value, SHAPER_PARAMETERS
    specs = {spec.name: spec for spec in SHAPER_PARAMETERS}
    for name, value in parameters.items():
        check_value(specs[name], value)


def test_input_output_with_rate_and_command_column(tmp_path):
    rng = np.random.default_rng(6)
    rate = 100.0
    t = np.arange(600) / rate
    command = np.clip((t - 0.5) / 0.3, 0, 1)
    position = simulate([Mode(2 * math.pi * 2.5, 0.05)], command, 1 / rate, initial=0.0)[:, 0]
    measured = position + 0.001 * rng.standard_normal(600)
    path = write_csv(tmp_path / 'move.csv', {'cmd': command, 'pos': measured})
    done = run_cli(path, '--rate-hz', '100', '--command-column', 'cmd', '--column', 'pos',
                   '--json', '--max-modes', '1')
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data['method'] == 'input_output'
    assert data['modes'][0]['frequency_hz'] == pytest.approx(2.5, rel=0.005)


def test_no_mode_is_an_answer(tmp_path, capsys):
    rng = np.random.default_rng(0)
    path = write_csv(tmp_path / 'noise.csv',
                     {'t': np.arange(500) / 50.0, 'y': rng.standard_normal(500)})
    assert identify_cli.main([path, '--json']) == 0
    assert json.loads(capsys.readouterr().out)['modes'] == []
    assert identify_cli.main([path]) == 0
    assert 'no mode found' in capsys.readouterr().out
    assert identify_cli.main([path, '--yaml']) == 2
    assert 'no mode found' in capsys.readouterr().err


@pytest.mark.parametrize('content, args, message', [
    ('a,b\n1,2\n', [], 'no time'),
    ('time,y\n0,1\n0.1,x\n', [], 'not a number'),
    ('time,y\n0,1\n0.1\n', [], 'values, the header'),
    ('time,y\n0,1\n0.1,2\n0.3,1\n', [], 'not uniformly'),
    ('time,y\n', [], 'no data'),
    ('', [], 'empty'),
    ('time,y\n0,1\n0.1,2\n', ['--column', 'z'], "no column 'z'"),
    ('time,y\n0,1\n0.1,2\n', [], 'samples'),
    ('time,y\n0,1\n0.1,2\n', ['--max-modes', '4'], 'invalid choice'),
    ('time,y\n0,1\n0.1,2\n', ['--rate-hz', '-1'], 'must be a finite number > 0'),
])
def test_errors_are_one_line_exit_2(tmp_path, capsys, content, args, message):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    assert identify_cli.main([str(path), *args]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.err.count('\n') == 1, captured.err
    assert captured.err.startswith('peis_identify: error: ') and captured.out == ''


def test_missing_file_from_the_command_line(tmp_path):
    missing = run_cli(str(tmp_path / 'nope.csv'))
    assert missing.returncode == 2 and 'cannot read' in missing.stderr
    assert missing.stderr.count('\n') == 1


# Per-axis targets (issue 26): --channel writes <channel>.omega_n / .zeta, which shadow the
# node-wide values; --joint / --index retune one joint and keep the others.

ARM_CONFIG = os.path.join(REPO, 'config', 'arm_per_joint_modes.yaml')


@pytest.fixture
def one_mode_csv(tmp_path):
    rng = np.random.default_rng(8)
    rate, samples = 200.0, 2000
    record = damped_sinusoids([(3.0, 0.02, 1.0, 0.3)], rate, samples)
    return write_csv(tmp_path / 'elbow.csv', {'time': np.arange(samples) / rate,
                                              'y': record + 0.01 * rng.standard_normal(samples)})


def node_entry(path):
    """Return (key, dotted ros__parameters) of the one node entry of a parameter file."""
    entries = identify_cli.read_params_file(path)
    assert len(entries) == 1, entries
    keys, parameters = entries[0]
    return '/'.join(keys), parameters


def test_joint_of_a_channel_retunes_that_joint_and_keeps_the_others(one_mode_csv, tmp_path):
    done = run_cli(one_mode_csv, '--yaml', '--channel', 'arm', '--joint', 'elbow',
                   '--params-file', ARM_CONFIG)
    assert done.returncode == 0, done.stderr
    overlay = tmp_path / 'elbow.yaml'
    overlay.write_text(done.stdout)
    key, original = node_entry(ARM_CONFIG)
    overlay_key, written = node_entry(str(overlay))
    assert overlay_key == key  # the same node entry as the file it overlays
    assert set(written) == {'arm.omega_n', 'arm.zeta'}  # node-wide omega_n/zeta untouched
    omega_n, zeta = written['arm.omega_n'], written['arm.zeta']
    assert omega_n[1] == pytest.approx(2 * math.pi * 3.0, rel=0.005)
    assert zeta[1] == pytest.approx(0.02, rel=0.15)
    # shoulder and wrist keep theirs; the file's one zeta for every joint is spelled out.
    assert [omega_n[0], omega_n[2]] == [original['arm.omega_n'][0], original['arm.omega_n'][2]]
    assert [zeta[0], zeta[2]] == original['arm.zeta'] * 2
    assert 'arm[0] (shoulder)' in done.stdout and 'arm[2] (wrist)' in done.stdout
    # What the node would run: the file, then the overlay (the later file wins).
    from peis_ros.config.plan import ShapingPlan
    plan = ShapingPlan.from_values({**original, **written}, original['channels'],
                                   original['modes'])
    axes = plan.axis_configs('arm', 3)
    assert [axis[0].omega_n for axis in axes] == omega_n
    assert [axis[0].zeta for axis in axes] == zeta
    assert all(axis[1].omega_n == original['base.omega_n'] for axis in axes)


def test_index_is_the_same_joint_as_its_name(one_mode_csv, capsys):
    assert identify_cli.main([one_mode_csv, '--yaml', '--channel', 'arm', '--joint', 'elbow',
                              '--params-file', ARM_CONFIG]) == 0
    by_name = capsys.readouterr().out
    assert identify_cli.main([one_mode_csv, '--yaml', '--channel', 'arm', '--index', '1',
                              '--params-file', ARM_CONFIG]) == 0
    assert capsys.readouterr().out == by_name


def test_channel_alone_is_one_value_for_every_axis(one_mode_csv, capsys):
    assert identify_cli.main([one_mode_csv, '--yaml', '--channel', 'arm']) == 0
    captured = capsys.readouterr()
    parameters = yaml.safe_load(captured.out)['/**']['ros__parameters']
    assert list(parameters) == ['arm']
    assert len(parameters['arm']['omega_n']) == 1 and len(parameters['arm']['zeta']) == 1
    assert parameters['arm']['omega_n'][0] == pytest.approx(2 * math.pi * 3.0, rel=0.005)
    assert 'arm (every axis)' in captured.out and captured.err == ''


def test_without_the_node_file_the_other_joints_get_the_node_defaults(one_mode_csv, capsys):
    from peis_ros.config.schema import defaults
    node = defaults()
    assert identify_cli.main([one_mode_csv, '--yaml', '--channel', 'arm', '--index', '2',
                              '--joints', 'shoulder', 'elbow', 'wrist']) == 0
    captured = capsys.readouterr()
    arm = yaml.safe_load(captured.out)['/**']['ros__parameters']['arm']
    assert arm['omega_n'][:2] == [node['omega_n']] * 2 and arm['zeta'][:2] == [node['zeta']] * 2
    assert arm['omega_n'][2] == pytest.approx(2 * math.pi * 3.0, rel=0.005)
    # Said on stderr (one line) and in the file.
    assert captured.err.count('\n') == 1 and "node's default omega_n" in captured.err
    assert "get the node's default omega_n" in captured.out


@pytest.mark.parametrize('args, message', [
    (['--channel', 'arm'], 'give --yaml'),
    (['--yaml', '--joint', 'elbow'], '--joint needs --channel'),
    (['--yaml', '--channel', 'arm', '--joint', 'elbow'], '--params-file NODE.yaml'),
    (['--yaml', '--channel', 'arm', '--joint', 'knee', '--params-file', ARM_CONFIG],
     "no joint 'knee' (its joints: shoulder, elbow, wrist)"),
    (['--yaml', '--channel', 'arm', '--index', '3', '--params-file', ARM_CONFIG],
     '--index 3 is not an axis of arm (0..2)'),
    (['--yaml', '--channel', 'base', '--params-file', ARM_CONFIG], 'no node entry has a channel'),
    (['--yaml', '--channel', 'arm', '--joint', 'elbow', '--params-file', ARM_CONFIG,
      '--joints', 'a', 'b', 'c'], 'differ from arm.joints'),
])
def test_per_axis_errors_are_one_line(one_mode_csv, capsys, args, message):
    assert identify_cli.main([one_mode_csv, *args]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.err.count('\n') == 1, captured.err
    assert captured.out == ''


@pytest.mark.parametrize('content, message', [
    ('peis_shaper:\n  ros__parameters:\n    channels: [arm]\n    arm:\n'
     '      joints: [a, b, c]\n      omega_n: [1.0, 2.0]\n', 'arm.omega_n has 2 values for 3'),
    ('peis_shaper:\n  ros__parameters:\n    channels: [arm]\n    arm:\n      zeta: 0.1\n',
     'arm.zeta must be a list of numbers'),
    ('peis_shaper: [1, 2\n', 'is not YAML'),
    ('omega_n: 3.0\n', 'has no ros__parameters'),
    ('/**:\n  ros__parameters:\n    channels: [arm]\n', 'neither arm.joints nor a per-axis'),
])
def test_a_bad_node_file_is_one_line(one_mode_csv, tmp_path, capsys, content, message):
    path = tmp_path / 'node.yaml'
    path.write_text(content)
    assert identify_cli.main([one_mode_csv, '--yaml', '--channel', 'arm', '--index', '0',
                              '--params-file', str(path)]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.err.count('\n') == 1, captured.err


def _ringdown_csv(path, omega_n, zeta, seed):
    rng = np.random.default_rng(seed)
    rate, samples = 100.0, 3000
    clean = damped_sinusoids([(omega_n / (2 * math.pi), zeta, 1.0, 0.2)], rate, samples)
    return write_csv(path, {'time': np.arange(samples) / rate,
                            'sway': clean + 0.005 * rng.standard_normal(samples)})


def test_records_tagged_at_their_length_write_a_table_schedule(tmp_path, capsys):
    from peis_ros.config.schedules import build_schedule
    lengths = (2.0, 0.5, 1.0)
    files = [_ringdown_csv(tmp_path / f'rope_{length}.csv', math.sqrt(9.81 / length),
                           0.01 + 0.01 * length, seed)
             for seed, length in enumerate(lengths)]
    argv = files + [arg for length in lengths for arg in ('--at', f'L={length}')]
    assert identify_cli.main(argv + ['--schedule', 'rope', '--applies-to', 'trolley']) == 0
    text = capsys.readouterr().out
    parameters = yaml.safe_load(text)['/**']['ros__parameters']
    assert parameters['schedules'] == ['rope']
    rope = parameters['rope']
    assert rope['law'] == 'table' and rope['applies_to'] == ['trolley']
    assert rope['table']['x'] == [0.5, 1.0, 2.0]  # sorted, each record's value
    for x, omega_n, zeta in zip(rope['table']['x'], rope['table']['omega_n'],
                                rope['table']['zeta']):
        assert omega_n == pytest.approx(math.sqrt(9.81 / x), rel=2e-3)
        assert zeta == pytest.approx(0.01 + 0.01 * x, rel=0.2)
    # The node reads it back into the same table: interpolated between the records.
    flat = {f'rope.{key}': value for key, value in
            (('law', rope['law']), ('applies_to', rope['applies_to']),
             ('table.x', rope['table']['x']), ('table.omega_n', rope['table']['omega_n']),
             ('table.zeta', rope['table']['zeta']))}
    schedule = build_schedule('rope', flat, ['trolley'], []).schedule
    middle = schedule.evaluate(1.5).omega_n
    assert middle == pytest.approx(0.5 * (rope['table']['omega_n'][1]
                                          + rope['table']['omega_n'][2]), rel=1e-12)
    assert 'L = 0.5' in text and 'rope_0.5.csv' in text


@pytest.mark.parametrize('extra, message', [
    (['--at', 'L=1.0', '--applies-to', 'trolley'], '2 files and 1 --at'),
    (['--at', 'L=1.0', '--at', 'L=1.0', '--applies-to', 'trolley'], 'strictly increasing'),
    (['--at', 'L=1.0', '--at', 'M=2.0', '--applies-to', 'trolley'], 'one variable'),
    (['--at', 'L=1.0', '--at', 'L=long', '--applies-to', 'trolley'], 'NAME=VALUE'),
    (['--at', 'L=1.0', '--at', 'L=2.0'], '--applies-to'),
    ([], 'tag each with --at'),
])
def test_table_schedule_refusals(tmp_path, capsys, extra, message):
    files = [_ringdown_csv(tmp_path / f'r{i}.csv', 3.0 + i, 0.02, i) for i in range(2)]
    assert identify_cli.main(files + extra) == 2
    assert message in capsys.readouterr().err


ROBUST_MODES = ((11.3, 0.03), (12.6, 0.02), (14.4, 0.05))  # omega_n rad/s, zeta: 3 payloads


def test_robust_covers_every_record_and_the_node_designs_it(tmp_path, capsys):
    from peis_ros.config.params_files import flatten
    from peis_ros.config.plan import design_train, ShapingPlan
    from peis_ros.core.sensitivity import residual_vibration
    files = [_ringdown_csv(tmp_path / f'payload{i}.csv', omega_n, zeta, 10 + i)
             for i, (omega_n, zeta) in enumerate(ROBUST_MODES)]
    assert identify_cli.main(files + ['--robust', '--vtol', '0.05']) == 0
    captured = capsys.readouterr()
    text = captured.out
    parameters = flatten(yaml.safe_load(text)['/**']['ros__parameters'])
    assert parameters['shaper'] == 'auto' and parameters['vtol'] == 0.05
    centre, u = parameters['omega_n'], parameters['uncertainty']
    # Covered: every record's estimate +- 2 standard errors, the lowest and highest exactly.
    estimates = []
    for path in files:
        columns = identify_cli.read_csv(path)
        mode, = identify(columns['sway'], 100.0).modes
        estimates.append((mode.omega_n, 2 * 2 * math.pi * mode.frequency_se_hz))
        assert abs(mode.omega_n / ROBUST_MODES[len(estimates) - 1][0] - 1) < 1e-3
    low = min(omega_n - margin for omega_n, margin in estimates)
    high = max(omega_n + margin for omega_n, margin in estimates)
    assert centre * (1 - u) == pytest.approx(low, rel=1e-12)
    assert centre * (1 + u) == pytest.approx(high, rel=1e-12)
    assert u == pytest.approx((14.4 - 11.3) / (14.4 + 11.3), rel=0.01)  # not much wider
    assert parameters['zeta'] == pytest.approx(0.02, abs=0.002)  # the smallest record's
    # The node's own plan reads the file and designs a shaper meeting vtol at every record.
    train = design_train(ShapingPlan.from_values(parameters).primary)
    for omega_n, zeta in ROBUST_MODES:
        assert residual_vibration(train, parameters['zeta'], omega_n) <= 0.05 * (1 + 1e-6)
        assert residual_vibration(train, zeta, omega_n) <= 0.05
    assert all(f'payload{i}.csv' in text for i in range(3)) and 'V = ' in text
    assert captured.err == ''


@pytest.mark.parametrize('u', [0.125, 0.3])
def test_robust_zeta_is_the_conservative_choice(u):
    # Designed for the mean or the largest zeta of the records, the same band leaves more
    # vibration somewhere over the records' damping than the design for the smallest (the
    # CLI's choice) leaves anywhere.
    from peis_ros.core.sensitivity import residual_vibration
    from peis_ros.core.shapers import make_shaper
    centre = 12.85
    worst = {}
    for name, design_zeta in (('smallest', 0.02), ('mean', 0.035), ('largest', 0.05)):
        train = make_shaper('auto', zeta=design_zeta, omega_n=centre, vtol=0.05, uncertainty=u)
        band = np.linspace(centre * (1 - u), centre * (1 + u), 401)
        worst[name] = max(float(np.max(residual_vibration(train, zeta, band)))
                          for zeta in (0.02, 0.03, 0.05))
    assert worst['smallest'] < worst['mean'] < worst['largest']


def test_robust_from_the_command_line(tmp_path):
    files = [_ringdown_csv(tmp_path / f'p{i}.csv', omega_n, zeta, 20 + i)
             for i, (omega_n, zeta) in enumerate(ROBUST_MODES[:2])]
    done = run_cli(*files, '--robust')
    assert done.returncode == 0, done.stderr
    parameters = yaml.safe_load(done.stdout)['/**']['ros__parameters']
    assert parameters['shaper'] == 'auto' and parameters['vtol'] == 0.05  # the node's default
    assert parameters['omega_n'] * (1 - parameters['uncertainty']) < 11.3
    assert parameters['omega_n'] * (1 + parameters['uncertainty']) > 12.6


@pytest.mark.parametrize('modes, extra, message', [
    (ROBUST_MODES[:2], ['--at', 'L=1', '--at', 'L=2'], '--robust and --at'),
    (ROBUST_MODES[:1], [], 'two or more files'),
    (((3.0, 0.02), (30.0, 0.02)), [], 'largest uncertainty'),
    (ROBUST_MODES[:2], ['--channel', 'arm'], '--channel does not go with --robust'),
    (ROBUST_MODES[:2], ['--applies-to', 'trolley'], '--applies-to does not go with'),
    (ROBUST_MODES[:2], ['--vtol', '0.9'], '--vtol 0.9: 0.9 is outside'),
])
def test_robust_refusals(tmp_path, capsys, modes, extra, message):
    files = [_ringdown_csv(tmp_path / f'r{i}.csv', omega_n, zeta, i)
             for i, (omega_n, zeta) in enumerate(modes)]
    assert identify_cli.main(files + ['--robust'] + extra) == 2
    err = capsys.readouterr().err
    assert message in err and err.count('\n') == 1, err


def test_vtol_without_robust_is_refused(tmp_path, capsys):
    path = _ringdown_csv(tmp_path / 'one.csv', 12.0, 0.02, 1)
    assert identify_cli.main([path, '--yaml', '--vtol', '0.1']) == 2
    assert '--vtol' in capsys.readouterr().err


def test_the_robust_example_of_the_docs(tmp_path, monkeypatch, capsys):
    """docs/identify.md's --robust example is this output (three payloads, 1.8 to 2.3 Hz)."""
    with open(os.path.join(REPO, 'docs', 'identify.md')) as stream:
        docs = stream.read()
    start = docs.index('  # peis_shaper parameters from peis_identify --robust')
    documented = [line[2:] for line in docs[start:docs.index('  ```', start)].splitlines()]
    monkeypatch.chdir(tmp_path)
    files = [os.path.basename(_ringdown_csv(tmp_path / f'payload{seed}.csv', 2 * math.pi * f,
                                            zeta, seed))
             for seed, (f, zeta) in enumerate(((1.8, 0.03), (2.0, 0.02), (2.3, 0.05)))]
    assert identify_cli.main(files + ['--robust']) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line for line in out if line.startswith('#')] == \
        [line for line in documented if line.startswith('#')]
    given = yaml.safe_load('\n'.join(documented))['/**']['ros__parameters']
    for name, value in yaml.safe_load('\n'.join(out))['/**']['ros__parameters'].items():
        assert value == (pytest.approx(given[name], rel=1e-9) if isinstance(value, float)
                         else given[name]), name


def test_robust_says_a_record_above_vtol_at_its_own_zeta(tmp_path, capsys):
    # Damping far apart: the shaper for the smallest zeta meets vtol at every frequency for
    # that zeta, but not on the heavily damped record at its own zeta, which is said.
    from peis_ros.core.sensitivity import residual_vibration
    files = [_ringdown_csv(tmp_path / f'z{i}.csv', omega_n, zeta, 30 + i)
             for i, (omega_n, zeta) in enumerate(((12.0, 0.01), (12.6, 0.3)))]
    assert identify_cli.main(files + ['--robust']) == 0
    captured = capsys.readouterr()
    assert 'z1.csv: V = ' in captured.err and '> vtol 5 % at its own zeta' in captured.err
    assert captured.err.count('\n') == 1, captured.err
    parameters = yaml.safe_load(captured.out)['/**']['ros__parameters']
    assert parameters['zeta'] == pytest.approx(0.01, abs=0.003)
    from peis_ros.config.plan import design_train, ShapingPlan
    train = design_train(ShapingPlan.from_values(parameters).primary)
    assert residual_vibration(train, 0.3, 12.6) > 0.05  # what the note says
