"""
Test of the crane demo: the hoisting crane in MuJoCo, fixed vs scheduled shapers.

The table's order relations are the physics the demo shows: every fixed shaper beats none,
the mean length beats the start and end lengths, and the shaper phase-spaced on the hoist's
plan beats the best fixed one five times over.
"""

import builtins
import re

from peis_ros.demo import crane
from peis_ros.demo import main as demo
import pytest

ROW = re.compile(r'^\| (.+?)\s+\|\s+([\d.]+) mm \|\s+([\d.]+) % \|\s+([\d.]+) s \|\s+(\d+) \|$')


def test_short_crane_demo_prints_the_table_in_its_order_and_writes_the_plot(tmp_path, capsys):
    """``peis_demo --crane --short``: exit 0, the six rows, their order, a non-empty plot."""
    output = tmp_path / 'crane.png'
    assert demo.main(['--crane', '--short', '--output', str(output)]) == 0
    captured = capsys.readouterr()
    assert 'case 6/6: scheduled: phase-spaced on the hoist plan' in captured.err
    rows = {match.group(1): (float(match.group(2)), int(match.group(5)))
            for match in map(ROW.match, captured.out.splitlines()) if match}
    labels = [case.label for case in crane.standard_cases()]
    assert list(rows) == labels, captured.out
    (unshaped, _), (start, _), (mean, _), (end, _), (measured, measured_updates), (
        planned, planned_updates) = (rows[label] for label in labels)
    assert unshaped > max(start, mean, end, measured)
    assert mean < min(start, end)
    assert planned < 0.2 * mean
    assert measured_updates > 10 and planned_updates > 10
    assert f'wrote {output}' in captured.out
    assert output.stat().st_size > 10_000


def test_crane_demo_without_mujoco_says_so_in_one_line(monkeypatch, capsys):
    """No mujoco: exit 1 and one line naming what to install."""
    real_import = builtins.__import__

    def without_mujoco(name, *args, **kwargs):
        if name == 'mujoco':
            raise ImportError('No module named mujoco')
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, '__import__', without_mujoco)
    assert demo.main(['--crane', '--short']) == 1
    error = capsys.readouterr().err.strip()
    assert error.count('\n') == 0
    assert 'pip install mujoco' in error


@pytest.mark.parametrize('tau', [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
def test_hoist_plan_is_the_smoothstep_and_its_second_derivative(tau):
    """The plan's L'' is the second difference of its L (the demo's frequency uses it)."""
    step = 1e-4
    lengths, accel = crane.hoist_plan('travelling', [tau - step, tau, tau + step])
    if 0.0 < tau < crane.HOIST_S:
        assert accel[1] == pytest.approx((lengths[0] - 2 * lengths[1] + lengths[2])
                                         / step ** 2, rel=1e-4, abs=1e-6)
    else:
        assert accel[1] == 0.0
    assert crane.L_END <= lengths[1] <= crane.L_START
