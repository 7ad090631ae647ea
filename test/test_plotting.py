"""Tests of the plotting helpers: figures have the curves asked for and save as PNG."""

import math
import subprocess
import sys

import numpy as np
from peis_ros import plotting
from peis_ros.discrete import discretize
from peis_ros.sensitivity import sensitivity_curve
from peis_ros.shapers import make_shaper
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
ZETA, OMEGA_N = 0.05, 2.0 * math.pi


def shapers():
    """PEI-IS2 with its discrete realization and ZVDD, labelled."""
    pei = make_shaper('pei', zeta=ZETA, omega_n=OMEGA_N, humps=2)
    return [('PEI-IS2', pei), ('discrete', discretize(pei, 0.02)),
            ('ZVDD', make_shaper('zvdd', zeta=ZETA, omega_n=OMEGA_N))]


def test_sensitivity_figure_draws_every_curve_the_vtol_line_and_the_band(tmp_path):
    """One line per shaper with the core's values, the vtol line, the shaded band."""
    ratios = np.linspace(0.5, 1.6, 200)
    figure = plotting.sensitivity_figure(shapers(), ZETA, OMEGA_N, 0.05, ratios,
                                         title='test')
    axis = figure.axes[0]
    labels = [line.get_label() for line in axis.get_lines()]
    assert labels[:3] == ['PEI-IS2', 'discrete', 'ZVDD']
    assert 'Vtol = 5 %' in labels
    np.testing.assert_allclose(axis.get_lines()[0].get_ydata(),
                               sensitivity_curve(shapers()[0][1], ZETA, OMEGA_N, ratios))
    assert any('insensitivity' in text.get_text() for text in axis.get_legend().get_texts())
    assert 'rad/s' in axis.get_xlabel()
    with pytest.raises(FileNotFoundError):
        plotting.save(figure, str(tmp_path / 'a' / 'sensitivity.png'))
    path = plotting.save(figure, str(tmp_path / 'a' / 'sensitivity.png'), make_dirs=True)
    assert open(path, 'rb').read(8) == PNG_SIGNATURE


def test_log_scale_clips_notches_to_the_floor():
    """On a log axis a notch (V = 0) is drawn at LOG_FLOOR, not dropped."""
    figure = plotting.sensitivity_figure(shapers()[:1], ZETA, OMEGA_N, 0.05,
                                         np.array([0.9, 1.0, 1.1]), log=True)
    axis = figure.axes[0]
    assert axis.get_yscale() == 'log'
    assert np.min(axis.get_lines()[0].get_ydata()) == plotting.LOG_FLOOR


def test_step_figure_has_a_row_per_frequency_ratio(tmp_path):
    """Step responses: one row (response, zoom) per ratio, time axis in s."""
    figure = plotting.step_figure(shapers(), ZETA, OMEGA_N, (0.7, 1.0, 1.3), duration=4.0,
                                  samples=200)
    assert len(figure.axes) == 6
    assert figure.axes[-2].get_xlabel().startswith('time (s)')
    labels = [line.get_label() for line in figure.axes[0].get_lines()]
    assert labels[:2] == ['unshaped', 'PEI-IS2']
    plotting.save(figure, str(tmp_path / 'steps.png'))
    assert (tmp_path / 'steps.png').stat().st_size > 10_000


def test_insensitivity_and_demo_figures_save(tmp_path):
    """The insensitivity sweep (NaN allowed) and the demo figure save as PNG."""
    figure = plotting.insensitivity_figure([0.0, 0.05, 0.1], [('a', [0.5, 0.6, math.nan])],
                                           vtol=0.05, title='sweep')
    plotting.save(figure, str(tmp_path / 'sweep.png'))
    t = np.arange(100) / 100.0
    raw = (t > 0.2).astype(float)
    figure = plotting.demo_figure(t, raw, raw, [('mode', np.sin(t), 0.1 * np.sin(t))],
                                  marks=[(0.2, 'rest')])
    assert len(figure.axes) == 2
    plotting.save(figure, str(tmp_path / 'demo.png'))
    for name in ('sweep.png', 'demo.png'):
        assert (tmp_path / name).read_bytes().startswith(PNG_SIGNATURE)


def test_plotting_never_imports_pyplot():
    """No pyplot (no display backend, no global figure state) when the module is used."""
    code = ('import sys, peis_ros.plotting as p; p.new_figure(); '
            "print('matplotlib.pyplot' in sys.modules)")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip() == 'False', done.stderr
