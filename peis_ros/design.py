"""
peis_design: design an input shaper, print or export it, plot it, make the paper's figures.

``peis_design --zeta 0.1 --omega-n 62.83 --vtol 0.05 --shaper pei --humps 2`` prints the impulse
table, the perturbations, the duration and the insensitivity; ``--rate-hz`` adds the discrete
taps the node would run and their residual vibration at the design notches; ``--json`` and
``--yaml`` (a parameter file for the ``peis_shaper`` node) are for machines; ``--plot`` and
``--step-plot`` draw the sensitivity curve and step responses. ``peis_design figures OUTDIR``
regenerates the comparison figures in the style of Rew, Ha and Kim (Automatica 2013);
``peis_design shapers`` lists the registered shapers (:data:`peis_ros.shapers.SHAPERS`);
``peis_design auto-table`` prints the table of what ``shaper: auto`` picks (README).
``peis_design design ...`` is the same as ``peis_design ...``.

Also runnable as ``python -m peis_ros.design``. Pure numpy/scipy/matplotlib: no ROS needed.
"""

import json
import math
import sys
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from peis_ros import cli
from peis_ros.auto import auto_table, choose_shaper, format_auto_table
from peis_ros.discrete import DISCRETIZATION_METHODS, discretize, min_sample_rate
# The paper-style figures and the comparisons (peis_ros.figures), re-exported.
from peis_ros.figures import COMPARED_FAMILIES, comparison_shapers, FIGURES, make_figures
from peis_ros.sensitivity import residual_vibration, tolerable_band
from peis_ros.shapers import DEFAULT_UNCERTAINTY, DESIGN_METHODS, HUMP_COUNTS, ImpulseTrain
from peis_ros.shapers import make_shaper
from peis_ros.shapers import shaper_kind
from peis_ros.shapers import shaper_label as _label_of_name
from peis_ros.shapers import SHAPERS
from scipy import optimize

__all__ = ['DESIGN_SHAPERS', 'COMPARED_FAMILIES', 'shaper_label', 'hump_count',
           'comparison_shapers', 'design_notches', 'hump_peaks_between', 'report', 'format_text',
           'format_yaml', 'write_sensitivity_plot', 'write_step_plot', 'make_figures', 'FIGURES',
           'shaper_table', 'main']

PROG = 'peis_design'
# The registered shapers there is something to design (all but the identity).
DESIGN_SHAPERS = tuple(kind.name for kind in SHAPERS if kind.humps != 0)
# Frequency errors of --step-plot: actual / modeled natural frequency.
STEP_PLOT_RATIOS = (0.7, 1.0, 1.3)
# A local minimum of a non-product shaper's V below this counts as a design notch.
NOTCH_THRESHOLD = 1e-2


class DesignError(cli.CommandLineError):
    """A user error: bad arguments or a design the core refuses. Reported on one line."""


def shaper_label(train: ImpulseTrain) -> str:
    """Return the display name of a designed shaper: 'PEI-IS2', 'ZVDD', '2H-EI'..."""
    return _label_of_name(train.name)


def hump_count(shaper: str, humps: int, train: Optional[ImpulseTrain] = None) -> int:
    """
    Return the hump count a shaper is compared at: ``humps`` for pei, fixed for the others.

    ``si`` and ``auto`` take that of the designed ``train`` (SI: its hump peaks on the band).
    """
    return shaper_kind(shaper).hump_count(humps, train)


def design_notches(train: ImpulseTrain, zeta: float, omega_n: float) -> np.ndarray:
    """
    Return the normalized frequencies omega / omega_n where the design has V = 0, sorted.

    Product shapers (ZVD^k, PEI): the frequencies their ZV factors cancel, exactly. Others
    (EI family): the local minima of V on [0.2, 4] that reach below ``NOTCH_THRESHOLD``.
    """
    if train.factors is not None:
        return np.array(sorted({round(f.omega_n / omega_n, 12) for f in train.factors}))
    ratios = np.linspace(0.2, 4.0, 7601)
    values = residual_vibration(train, zeta, omega_n * ratios)
    minima = np.flatnonzero((values[1:-1] < values[:-2]) & (values[1:-1] <= values[2:])) + 1
    notches = []
    for i in minima:
        found = optimize.minimize_scalar(
            lambda r: residual_vibration(train, zeta, omega_n * r),
            bounds=(ratios[i - 1], ratios[i + 1]), method='bounded',
            options={'xatol': 1e-10})
        if found.fun < NOTCH_THRESHOLD:
            notches.append(float(found.x))
    return np.array(notches)


def hump_peaks_between(shaper, zeta: float, omega_n: float, notches: Sequence[float],
                       samples: int = 2001) -> List[Tuple[float, float]]:
    """Return ``(peak V, omega / omega_n at it)`` of V on each interval between notches."""
    peaks = []
    for lo, hi in zip(notches[:-1], notches[1:]):
        ratios = np.linspace(lo, hi, samples)
        values = residual_vibration(shaper, zeta, omega_n * ratios)
        i = int(np.argmax(values))
        if 0 < i < samples - 1:
            found = optimize.minimize_scalar(
                lambda r: -residual_vibration(shaper, zeta, omega_n * r),
                bounds=(ratios[i - 1], ratios[i + 1]), method='bounded',
                options={'xatol': 1e-10})
            peaks.append((float(-found.fun), float(found.x)))
        else:
            peaks.append((float(values[i]), float(ratios[i])))
    return peaks


def _band_summary(shaper, zeta, omega_n, vtol):
    """Return the contiguous band around omega_n with V <= vtol (as a list) and its width."""
    band = tolerable_band(shaper, zeta, omega_n, vtol)
    if band is None:
        return [], 0.0
    return [[float(band[0]), float(band[1])]], float(band[1] - band[0])


def report(train: ImpulseTrain, *, shaper: str, zeta: float, omega_n: float, vtol: float,
           humps: int, method: str, rate_hz: Optional[float] = None,
           discretization: str = 'exact', uncertainty: Optional[float] = None,
           choice=None) -> Dict:
    """
    Return every number the CLI shows about a design, as plain JSON-ready values.

    Keys: the inputs, ``label``, ``eps``/``delta`` (PEI), ``duration_s``, ``tau_d_s``,
    ``bands`` and ``insensitivity`` (at ``vtol``), ``notches`` and ``humps_peaks`` of the
    continuous design, ``impulses`` and ``min_rate_hz``; with ``rate_hz``, ``discrete``: the
    taps and the discrete design's V at every notch, its humps and insensitivity. With
    ``choice`` (an :class:`peis_ros.auto.AutoChoice`), ``auto``: the chosen shaper, its
    duration and worst V over the band, the runners up and the candidates refused (and why).
    """
    tau_d = math.pi / (omega_n * math.sqrt(1.0 - zeta * zeta))
    bands, width = _band_summary(train, zeta, omega_n, vtol)
    notches = design_notches(train, zeta, omega_n)
    out = {
        'shaper': shaper, 'label': shaper_label(train), 'name': train.name,
        'zeta': zeta, 'omega_n': omega_n, 'frequency_hz': omega_n / (2.0 * math.pi),
        'vtol': vtol, 'design': method, 'discretization': discretization,
        'humps': hump_count(shaper, humps, train), 'uncertainty': uncertainty,
        'eps': train.design.get('eps'), 'delta': train.design.get('delta'),
        'duration_s': train.duration, 'tau_d_s': tau_d,
        'duration_tau_d': train.duration / tau_d,
        'insensitivity': width, 'bands': bands,
        'notches': [float(r) for r in notches],
        'hump_peaks': [{'peak': p, 'ratio': r}
                       for p, r in hump_peaks_between(train, zeta, omega_n, notches)],
        'impulses': [{'time_s': float(t), 'amplitude': float(a)}
                     for t, a in zip(train.times, train.amplitudes)],
        'min_rate_hz': min_sample_rate(train),
    }
    if choice is not None:
        out['auto'] = {
            'choice': choice.chosen.name, 'label': choice.chosen.label,
            'band': list(choice.band), 'duration_s': choice.chosen.duration,
            'worst_v': choice.chosen.worst,
            'runners_up': [{'name': e.name, 'label': e.label, 'duration_s': e.duration,
                            'worst_v': e.worst} for e in choice.runners_up],
            'not_meeting': [{'name': e.name, 'label': e.label, 'reason': e.reason}
                            for e in choice.evaluations if not e.meets],
        }
    if rate_hz is not None:
        discrete = discretize(train, 1.0 / rate_hz, method=discretization)
        d_bands, d_width = _band_summary(discrete, zeta, omega_n, vtol)
        out['discrete'] = {
            'rate_hz': rate_hz, 'sample_period_s': 1.0 / rate_hz,
            'discretization': discretization,
            'span_samples': discrete.span, 'duration_s': discrete.span / rate_hz,
            'taps': [{'sample': int(n), 'time_s': float(t), 'weight': float(w)}
                     for n, t, w in zip(discrete.delays, discrete.times, discrete.weights)],
            'notches': [{'ratio': float(r), 'omega': float(r * omega_n),
                         'continuous': float(residual_vibration(train, zeta, r * omega_n)),
                         'discrete': float(residual_vibration(discrete, zeta, r * omega_n))}
                        for r in notches],
            'hump_peaks': [{'peak': p, 'ratio': r}
                           for p, r in hump_peaks_between(discrete, zeta, omega_n, notches)],
            'insensitivity': d_width, 'bands': d_bands,
        }
    return out


def _percent(value: float) -> str:
    return f'{100.0 * value:.4g} %'


def _bands_text(bands) -> str:
    if not bands:
        return 'none'
    return ', '.join(f'[{lo:.4f}, {hi:.4f}]' for lo, hi in bands)


def _uses(shaper: str, argument: str) -> bool:
    """Return True if the design of ``shaper`` reads ``argument`` (registry row)."""
    return argument in shaper_kind(shaper).uses


def format_text(data: Dict) -> str:
    """Return the human-readable design report the CLI prints."""
    lines = [
        f"{data['label']} ({data['shaper']}, {data['humps']} hump"
        f"{'s' if data['humps'] > 1 else ''}"
        f"{', design ' + data['design'] if _uses(data['shaper'], 'method') else ''})",
        f"mode: zeta = {data['zeta']:g}, omega_n = {data['omega_n']:.6g} rad/s "
        f"({data['frequency_hz']:.6g} Hz), tau_d = {data['tau_d_s']:.9f} s",
    ]
    auto = data.get('auto')
    if auto is not None:
        lo, hi = auto['band']
        lines.append(f"auto: {auto['label']} is the shortest shaper with V <= "
                     f"{_percent(data['vtol'])} on omega/omega_n in [{lo:.4g}, {hi:.4g}] "
                     f"(uncertainty {data['uncertainty']:g}): {auto['duration_s']:.6g} s, "
                     f"worst V {_percent(auto['worst_v'])}")
        for e in auto['runners_up']:
            lines.append(f"  runner up: {e['label']}, {e['duration_s']:.6g} s, worst V "
                         f"{_percent(e['worst_v'])}")
        for e in auto['not_meeting']:
            lines.append(f"  not meeting the band: {e['label']}: {e['reason']}")
    if data['eps'] is not None:
        lines.append(f"eps = {data['eps']:.9f}")
    if data['delta'] is not None:
        lines.append(f"delta = {data['delta']:.9f}")
    lines += [
        f"duration = {data['duration_s']:.9f} s ({data['duration_tau_d']:.4g} tau_d)",
        f"insensitivity at vtol = {_percent(data['vtol'])}: {data['insensitivity']:.6f} "
        f"(omega/omega_n in {_bands_text(data['bands'])})",
        'notches (omega/omega_n): ' + (', '.join(f'{r:.6f}' for r in data['notches'])
                                       or 'none'),
    ]
    if data['hump_peaks']:
        lines.append('hump peaks: ' + ', '.join(
            f"{_percent(h['peak'])} at {h['ratio']:.4f}" for h in data['hump_peaks']))
    lines.append(f"lowest usable sample rate: {data['min_rate_hz']:.6g} Hz")
    lines.append(f"impulses ({len(data['impulses'])}):")
    lines.append('      #       time (s)       amplitude')
    for index, impulse in enumerate(data['impulses'], start=1):
        lines.append(f"  {index:5d}  {impulse['time_s']:13.9f}  {impulse['amplitude']:14.10f}")
    discrete = data.get('discrete')
    if discrete is not None:
        lines += [
            f"discrete taps at {discrete['rate_hz']:g} Hz (Ts = {discrete['sample_period_s']:g}"
            f" s, discretization {discrete['discretization']}): {len(discrete['taps'])} taps "
            f"over {discrete['span_samples']} samples ({discrete['duration_s']:.6g} s)",
            '      #   sample       time (s)          weight',
        ]
        for index, tap in enumerate(discrete['taps'], start=1):
            lines.append(f"  {index:5d}  {tap['sample']:7d}  {tap['time_s']:13.9f}  "
                         f"{tap['weight']:14.10f}")
        lines.append('residual vibration at the design notches (continuous vs discrete):')
        lines.append('   omega/omega_n   omega (rad/s)    continuous V      discrete V')
        for notch in discrete['notches']:
            lines.append(f"  {notch['ratio']:14.6f}  {notch['omega']:14.6g}  "
                         f"{notch['continuous']:14.3e}  {notch['discrete']:14.3e}")
        if discrete['hump_peaks']:
            lines.append('discrete hump peaks: ' + ', '.join(
                f"{_percent(h['peak'])} at {h['ratio']:.4f}" for h in discrete['hump_peaks']))
        lines.append(
            f"discrete insensitivity at vtol = {_percent(data['vtol'])}: "
            f"{discrete['insensitivity']:.6f} (omega/omega_n in "
            f"{_bands_text(discrete['bands'])})")
    return '\n'.join(lines) + '\n'


def _yaml_float(value: float) -> str:
    """Format a float so every YAML loader (PyYAML, rcl) reads a double: it has a '.'."""
    text = repr(float(value))
    mantissa, _, exponent = text.partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return mantissa + ('e' + exponent if exponent else '')


def format_yaml(data: Dict) -> str:
    """
    Return a parameter file for the peis_shaper node with this design.

    Only the shaper parameters (and ``rate_hz`` when given), under ``/**`` as in
    config/peis_shaper.yaml: the other parameters keep the node's defaults, or those of a
    parameter file given before this one on the command line.
    """
    summary = f"{data['label']}"
    if data['eps'] is not None:
        summary += f" (eps = {data['eps']:.6g}"
        summary += f", delta = {data['delta']:.6g})" if data['delta'] is not None else ')'
    discrete = data.get('discrete')
    lines = [
        f'# peis_shaper parameters designed by peis_design: {summary}',
        f"# for zeta = {data['zeta']:g}, omega_n = {data['omega_n']:.6g} rad/s "
        f"({data['frequency_hz']:.6g} Hz): insensitivity {data['insensitivity']:.4f}",
        f"# at vtol = {_percent(data['vtol'])}, duration {data['duration_s']:.6g} s, "
        f"lowest usable rate_hz {data['min_rate_hz']:.4g}.",
        '# The other parameters (channels, mode...) keep the node defaults, or those of a',
        '# parameter file given before this one (the later file wins):',
        '#   python -m peis_ros.shaper_node --ros-args --params-file config/peis_shaper.yaml \\',
        '#     --params-file THIS_FILE',
        '/**:',
        '  ros__parameters:',
        f"    shaper: {data['shaper']}",
        f"    humps: {int(data['humps'])}",
        f"    zeta: {_yaml_float(data['zeta'])}",
        f"    omega_n: {_yaml_float(data['omega_n'])}",
        f"    vtol: {_yaml_float(data['vtol'])}",
        f"    uncertainty: {_yaml_float(data['uncertainty'] or DEFAULT_UNCERTAINTY)}",
        f"    design: {data['design']}",
    ]
    lines.append(f"    discretization: {data['discretization']}")
    if discrete is not None:
        lines.append(f"    rate_hz: {_yaml_float(discrete['rate_hz'])}")
    return '\n'.join(lines) + '\n'


# --------------------------------------------------------------------------------------------
# Plots of one design.

def _ratio_range(notches: Sequence[float], bands) -> Tuple[float, float]:
    """Frequency range of a sensitivity plot: every notch and band edge, with a margin."""
    edges = list(notches) + [edge for band in bands for edge in band]
    lo = min([0.5] + [0.9 * r for r in edges])
    hi = max([1.6] + [1.1 * r for r in edges])
    return max(lo, 0.2), min(hi, 3.0)


def write_sensitivity_plot(path: str, train: ImpulseTrain, data: Dict, *, log: bool = False,
                           samples: int = 1500) -> str:
    """Write the sensitivity curve of ``train`` against ZVD^k, EI and PEI of its hump count."""
    from peis_ros import plotting
    zeta, omega_n, vtol = data['zeta'], data['omega_n'], data['vtol']
    shapers = [(data['label'], train)]
    styles = [{}]
    if 'discrete' in data:
        rate = data['discrete']['rate_hz']
        discrete = discretize(train, 1.0 / rate, method=data['discrete']['discretization'])
        shapers.append((f"{data['label']} discrete, {rate:g} Hz", discrete))
        styles.append({'linestyle': '--', 'color': plotting.COLORS[0], 'linewidth': 1.4})
    for label, other, _ in comparison_shapers(data['humps'], zeta, omega_n, vtol,
                                              data['design']):
        if other is not None and label != data['label']:
            shapers.append((label, other))
            styles.append({})
    lo, hi = _ratio_range(data['notches'], data['bands'])
    figure = plotting.sensitivity_figure(
        shapers, zeta, omega_n, vtol, np.linspace(lo, hi, samples), log=log, styles=styles,
        title=(f"Sensitivity of {data['label']} vs {data['humps']}-hump shapers "
               f'(ζ = {zeta:g}, Vtol = {100 * vtol:g} %)'))
    return plotting.save(figure, path)


def write_step_plot(path: str, train: ImpulseTrain, data: Dict, samples: int = 1500) -> str:
    """Write the shaped step responses at nominal frequency and +-30 % frequency error."""
    from peis_ros import plotting
    zeta, omega_n = data['zeta'], data['omega_n']
    shapers = [(data['label'], train)]
    for label, other, _ in comparison_shapers(data['humps'], zeta, omega_n, data['vtol'],
                                              data['design']):
        if other is not None and label != data['label']:
            shapers.append((label, other))
    period = 2.0 * math.pi / omega_n
    figure = plotting.step_figure(
        shapers, zeta, omega_n, STEP_PLOT_RATIOS, duration=train.duration + 3.0 * period,
        samples=samples, title=f"Unit step shaped by {data['label']} under frequency error")
    return plotting.save(figure, path)


# --------------------------------------------------------------------------------------------
# Command line.

SUBCOMMANDS = ('design', 'figures', 'shapers', 'auto-table')


def _add_design_arguments(parser) -> None:
    mode = parser.add_argument_group('mode (required)')
    mode.add_argument('--zeta', type=cli.finite_float, required=True,
                      help='damping ratio of the mode, 0 <= zeta < 1')
    frequency = mode.add_mutually_exclusive_group(required=True)
    frequency.add_argument('--omega-n', type=cli.positive_float, metavar='RAD_S',
                           help='natural frequency of the mode in rad/s')
    frequency.add_argument('--freq-hz', type=cli.positive_float, metavar='HZ',
                           help='natural frequency of the mode in Hz (instead of --omega-n)')
    shaping = parser.add_argument_group('shaper')
    shaping.add_argument('--shaper', choices=DESIGN_SHAPERS, default='pei',
                         help='shaper (default: pei): ' + '; '.join(
                             f'{kind.name} {kind.summary}' for kind in SHAPERS
                             if kind.name in DESIGN_SHAPERS).replace('%', '%%'))
    shaping.add_argument('--humps', type=int, choices=HUMP_COUNTS, default=2,
                         help=f'humps of a {_users("humps")} shaper (default: 2); the other '
                              'shapers have theirs fixed and are compared at their own count')
    shaping.add_argument('--vtol', type=cli.finite_float, default=0.05,
                         help='tolerable residual vibration as a fraction (default 0.05 = 5 %%):'
                              f' the hump height of {_users("vtol")}, and the level '
                              'insensitivity is measured at for all')
    shaping.add_argument('--design', choices=DESIGN_METHODS, default='exact',
                         help=f'{_users("method")} design: exact (hump peaks solved to vtol, '
                              "default) or fit (the published formulas: the paper's for pei, "
                              "on their region only; Singhose's for ei, ei2, ei3 at 5 %%)")
    shaping.add_argument('--uncertainty', type=cli.finite_float, default=DEFAULT_UNCERTAINTY,
                         help=f'{_users("uncertainty")}: fractional uncertainty u of omega_n '
                              f'(default {DEFAULT_UNCERTAINTY:g} = +-{100 * DEFAULT_UNCERTAINTY:g}'
                              ' %%): V <= vtol on omega_n (1 -+ u)')
    digital = parser.add_argument_group('digital implementation')
    digital.add_argument('--rate-hz', type=cli.positive_float, metavar='HZ',
                         help='sample rate: print the discrete taps and their residual '
                              'vibration at the design notches')
    digital.add_argument('--discretization', choices=DISCRETIZATION_METHODS, default='exact',
                         help='how impulses between samples are realized (default: exact)')
    output = parser.add_argument_group('output')
    formats = output.add_mutually_exclusive_group()
    formats.add_argument('--json', action='store_true', help='print the design as JSON')
    formats.add_argument('--yaml', action='store_true',
                         help='print a parameter file for the peis_shaper node')
    output.add_argument('--plot', metavar='FILE.png',
                        help='write the sensitivity curve vs ZVD^k and EI of the same hump '
                             'count, with the vtol line and the insensitivity band')
    output.add_argument('--log', action='store_true',
                        help='log-scale residual vibration axis for --plot')
    output.add_argument('--step-plot', metavar='FILE.png',
                        help='write step responses at nominal and +-30 %% frequency error')


def _users(argument: str) -> str:
    """Return the names of the designable shapers that read ``argument``, e.g. 'pei, ei'."""
    return ', '.join(k.name for k in SHAPERS if argument in k.uses and k.name in DESIGN_SHAPERS)


def _parser() -> cli.ArgumentParser:
    parser = cli.ArgumentParser(
        prog=PROG,
        description='Design an input shaper for a second-order mode and show it: impulse '
                    'table, perturbations, duration, insensitivity, discrete taps, plots. '
                    f'Without a subcommand, "{PROG} ARGS" is "{PROG} design ARGS".',
        epilog=f'example: {PROG} --zeta 0.1 --omega-n 62.83 --vtol 0.05 --shaper pei '
               '--humps 2 --rate-hz 200 --plot pei2.png')
    commands = parser.add_subparsers(dest='command', metavar='{' + ','.join(SUBCOMMANDS) + '}')
    design = commands.add_parser(
        'design', help='design one shaper and show it (the default)',
        description='Design an input shaper for a second-order mode and show it: impulse '
                    'table, perturbations, duration, insensitivity, discrete taps, plots.',
        epilog=f'example: {PROG} --zeta 0.1 --omega-n 62.83 --vtol 0.05 --shaper pei '
               '--humps 2 --rate-hz 200 --plot pei2.png')
    _add_design_arguments(design)
    design.set_defaults(run=_run_design)
    figures = commands.add_parser(
        'figures', help='write the paper-style comparison figures',
        description='Write the paper-style figures (sensitivity curves for several '
                    'perturbations, insensitivity vs damping, step responses under frequency '
                    'error, discretization methods) as PNG files.')
    figures.add_argument('outdir', help='directory to write the PNG files to')
    figures.add_argument('--quick', action='store_true',
                         help='lower resolution (for tests): same figures, fewer points')
    figures.set_defaults(run=_run_figures)
    shapers = commands.add_parser(
        'shapers', help='list the registered shapers',
        description='List the registered shapers: name, label, hump count, the design values '
                    'each reads, the region its curve fits were made for.')
    shapers.add_argument('--markdown', action='store_true', help='as a Markdown table')
    shapers.set_defaults(run=_run_shapers)
    table = commands.add_parser(
        'auto-table', help='print the table of what shaper: auto picks (README)',
        description='Print, as Markdown, the shaper "shaper: auto" picks over a grid of damping '
                    'ratios and frequency uncertainties at vtol = 5 %, with and without SI '
                    '(the table in the README, reproducible from here).')
    table.set_defaults(run=_run_auto_table)
    return parser


def shaper_table(markdown: bool = False) -> str:
    """Return the shaper registry as a text (or Markdown) table, one row per shaper."""
    header = ('shaper', 'label', 'humps', 'uses', 'fit region (zeta; vtol)', 'what it is')
    rows = []
    for kind in SHAPERS:
        humps = '1-3 (humps)' if kind.humps is None else str(kind.humps)
        if kind.by_design:
            humps = 'by design'
        label = kind.label if kind.humps is not None else kind.label.replace('{humps}', 'k')
        region = '; '.join(
            f'{h}: [{z[0]:g}, {z[1]:g}]; [{v[0]:g}, {v[1]:g}]'
            for h, (z, v) in sorted((kind.fit_region or {}).items())) or '-'
        rows.append((kind.name, label, humps, ', '.join(kind.uses) or '-', region,
                     kind.summary))
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        lines += ['| ' + ' | '.join(f'`{r[0]}`' if i == 0 else r[i] for i in range(len(r)))
                  + ' |' for r in rows]
        return '\n'.join(lines) + '\n'
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
                     for r in [header] + rows) + '\n'


def _run_shapers(args) -> int:
    sys.stdout.write(shaper_table(markdown=args.markdown))
    return 0


def _run_auto_table(args) -> int:
    sys.stdout.write(format_auto_table(auto_table()))
    return 0


def _run_figures(args) -> int:
    for path in make_figures(args.outdir, quick=args.quick):
        print(f'wrote {path}')
    return 0


def _run_design(args) -> int:
    omega_n = args.omega_n if args.omega_n is not None else 2.0 * math.pi * args.freq_hz
    if not _uses(args.shaper, 'method') and args.design != 'exact':
        raise DesignError(f'--design applies to --shaper {_users("method")} only (got '
                          f'--shaper {args.shaper})')
    choice = None
    if args.shaper == 'auto':
        # The report shows the whole choice, not only the train make_shaper returns.
        choice = choose_shaper(args.zeta, omega_n, args.vtol, args.uncertainty)
        train = choice.train
    else:
        train = make_shaper(args.shaper, zeta=args.zeta, omega_n=omega_n, vtol=args.vtol,
                            humps=args.humps, method=args.design, uncertainty=args.uncertainty)
    data = report(train, shaper=args.shaper, zeta=args.zeta, omega_n=omega_n, vtol=args.vtol,
                  humps=args.humps, method=args.design, rate_hz=args.rate_hz,
                  discretization=args.discretization,
                  uncertainty=args.uncertainty if _uses(args.shaper, 'uncertainty') else None,
                  choice=choice)
    if args.json:
        sys.stdout.write(json.dumps(data, indent=2) + '\n')
    elif args.yaml:
        sys.stdout.write(format_yaml(data))
    else:
        sys.stdout.write(format_text(data))
    if args.plot:
        print(f'wrote {write_sensitivity_plot(args.plot, train, data, log=args.log)}',
              file=sys.stderr)
    if args.step_plot:
        print(f'wrote {write_step_plot(args.step_plot, train, data)}', file=sys.stderr)
    return 0


def _run(argv: Optional[Sequence[str]]) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in SUBCOMMANDS and argv[0] not in ('-h', '--help'):
        argv.insert(0, 'design')  # the default subcommand
    args = _parser().parse_args(argv)
    if args.command is None:
        raise DesignError(f'name a subcommand ({", ".join(SUBCOMMANDS)}) or the design '
                          'arguments')
    return args.run(args)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the CLI on ``argv`` (default: sys.argv[1:]); return the exit status (2: error)."""
    return cli.run_main(PROG, _run, argv, errors=(ValueError, OSError))


if __name__ == '__main__':
    sys.exit(main())
