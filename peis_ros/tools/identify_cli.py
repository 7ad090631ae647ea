"""
``peis_identify``: find the lightly damped modes in a recorded CSV, and the shaper YAML for them.

    peis_identify FILE.csv [--rate-hz R] [--column NAME ...] [--command-column NAME]
                  [--max-modes N] [--json] [--yaml [--channel C [--joint J | --index I]
                  [--params-file NODE.yaml | --joints J ...]]] [--plot OUT.png]
    peis_identify A.csv B.csv ... --at L=2.0 --at L=0.5 ... --applies-to TARGET ...
                  [--schedule NAME]
    peis_identify A.csv B.csv ... --robust [--vtol V]

The CSV has a header row. Its ``time`` (or ``t``) column gives the sample times in seconds
(uniform), or ``--rate-hz`` gives the rate. Each ``--column`` (default: every column but the
time and the command) is identified on its own: output only (a free decay or the vibration
after a move), or input-output with ``--command-column`` (the command the machine was given,
which also works while it moves). Prints a table of the modes; ``--json`` the modes as JSON
sorted by frequency; ``--yaml`` a parameter file for the peis_shaper node tuned to the strongest
mode; ``--plot`` the record, the fit and the spectrum with the modes marked. Errors are one
line on stderr and exit status 2.

Per-axis targets: ``--yaml --channel arm`` writes the channel's ``arm.omega_n`` /
``arm.zeta`` (one value, every axis) instead of the node-wide ``omega_n`` / ``zeta``, which
per-axis values shadow; with ``--joint elbow`` (or ``--index 1``, from 0 in the channel's axis
order, as the node's ``arm[1] (elbow)`` labels) only that joint's entry of the per-axis lists
is the identified one. ``--params-file NODE.yaml`` (the node's parameter file) gives the
channel's joints and the other joints' current values, which the lists keep; without it,
``--joints`` names the joints and the others get the node's defaults (said in the file and on
stderr). The output is an overlay to give after the node's file (the later file wins).

A table schedule: several records, each tagged with its value of the scheduling variable
(``--at L=0.5``, one per file in order), give the node YAML of a ``table`` schedule (``law:
table``, ``table.x`` the values sorted, ``table.omega_n`` and ``table.zeta`` the strongest mode
of each record) moving ``--applies-to``'s channels or extra modes; checked as the node checks
it (two records at one value are refused). The variable's topic and type are the user's to add.

One robust shaper: several records without a tag (the mode measured where it goes, e.g. at
several payloads) and ``--robust`` give the node YAML of ``shaper: auto`` whose band covers
them all: each record's strongest mode widened by ``COVER_STANDARD_ERRORS`` of its frequency
estimate, the band from the lowest to the highest of these, ``omega_n`` its centre and
``uncertainty`` its half width relative to it (auto's band is ``omega_n (1 -+ u)``), and
``zeta`` the smallest record's: the lightly damped end, where the vibration lasts longest, and
the choice whose design leaves the smallest worst V over the records' damping range (a design
for the largest zeta can exceed vtol on the lightly damped records). The shaper auto picks is
designed here too (continuous time; the node designs it at its rate) and its V at every
record's frequency and zeta is in the comments; a record above vtol at its own zeta is said on
stderr. A spread wider than the largest uncertainty of auto is refused (a table schedule then, with
``--at``). ``--robust`` and ``--at`` together are refused: one shaper, or a table.
"""

import csv
import json
import math
import sys
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from peis_ros.config.params_files import flatten
from peis_ros.config.plan import design_train, ShapingPlan
from peis_ros.config.schedules import build_schedule
from peis_ros.config.schema import ConfigError, defaults, range_error, SHAPER_SPECS
from peis_ros.core.checks import UNCERTAINTY_MAX, UNCERTAINTY_MIN
from peis_ros.core.sensitivity import residual_vibration
from peis_ros.identification.identify import DEFAULT_MIN_SIGNIFICANCE, DEFAULT_TREND_ORDER
from peis_ros.identification.identify import identify, MAX_MODES
from peis_ros.tools import cli
from peis_ros.tools.report import yaml_float
import yaml

PROG = 'peis_identify'
TIME_COLUMNS = ('time', 't')
# Sample intervals may differ from their median by this fraction (logging jitter).
INTERVAL_TOLERANCE = 0.01
# --robust covers each record's frequency estimate +- this many of its standard errors.
COVER_STANDARD_ERRORS = 2.0


class CliError(cli.CommandLineError):
    """A failure of ``peis_identify`` reported on one line with exit status 2."""


def _parser() -> cli.ArgumentParser:
    parser = cli.ArgumentParser(
        prog=PROG,
        description='Identify the lightly damped modes (natural frequency, damping ratio, '
                    'amplitude, uncertainty) of a recorded vibration and write the peis_shaper '
                    'parameters for them.',
        epilog='example: peis_identify ringdown.csv --column accel_x --yaml > tuned.yaml')
    parser.add_argument('files', nargs='+', metavar='FILE.csv',
                        help='CSV with a header row; several with --at: a table schedule')
    parser.add_argument('--rate-hz', type=cli.positive_float, metavar='R',
                        help='sample rate, Hz (when the CSV has no time/t column)')
    parser.add_argument('--column', action='append', metavar='NAME',
                        help='measured column(s) to identify (repeatable; default: all but '
                             'time and command)')
    parser.add_argument('--command-column', metavar='NAME',
                        help='the command column: input-output identification')
    parser.add_argument('--max-modes', type=int, default=MAX_MODES, choices=range(1, 4),
                        metavar='N', help=f'most modes per column, 1..3 (default {MAX_MODES})')
    parser.add_argument('--trend-order', type=int, default=DEFAULT_TREND_ORDER,
                        choices=range(-1, 6), metavar='K',
                        help=f'degree of the co-fitted polynomial trend, -1 (none) .. 5 '
                             f'(default {DEFAULT_TREND_ORDER}: offset and drift)')
    parser.add_argument('--min-significance', type=cli.positive_float,
                        default=DEFAULT_MIN_SIGNIFICANCE, metavar='S',
                        help='least residual drop (noise variances) a mode must explain '
                             f'(default {DEFAULT_MIN_SIGNIFICANCE:g})')
    output = parser.add_mutually_exclusive_group()
    output.add_argument('--json', action='store_true', help='print the modes as JSON')
    output.add_argument('--yaml', action='store_true',
                        help='print a peis_shaper parameter file for the strongest mode')
    axis = parser.add_argument_group(
        'per-axis target (with --yaml)',
        'write <channel>.omega_n / <channel>.zeta (which shadow the node-wide values) instead '
        'of omega_n / zeta; with --joint or --index for one joint only, the others kept')
    axis.add_argument('--channel', metavar='NAME',
                      help='the shaper channel to tune (e.g. arm): every axis of it, or the '
                           'one of --joint / --index')
    joint = axis.add_mutually_exclusive_group()
    joint.add_argument('--joint', metavar='JOINT', help='tune this joint of the channel only')
    joint.add_argument('--index', type=int, metavar='I',
                       help="tune this axis only, from 0 in the channel's axis order (the "
                            "node's arm[1] (elbow) labels)")
    axis.add_argument('--params-file', metavar='NODE.yaml',
                      help="the node's parameter file: the channel's joints, and the other "
                           "joints' values, which are kept")
    axis.add_argument('--joints', nargs='+', metavar='JOINT',
                      help="the channel's joints in order, without --params-file (the other "
                           "joints then get the node's default omega_n and zeta)")
    schedule = parser.add_argument_group(
        'a table schedule from several records (each at its value of the variable)')
    schedule.add_argument('--at', action='append', metavar='NAME=VALUE',
                          help='the scheduling variable of the record (one per FILE, in order, '
                               'e.g. --at L=2.0); writes the node YAML of a table schedule '
                               'of the strongest mode of each record')
    schedule.add_argument('--schedule', metavar='NAME',
                          help='the schedule name (default: the variable NAME of --at)')
    schedule.add_argument('--applies-to', nargs='+', metavar='TARGET',
                          help='channels or extra modes the schedule moves (required with --at)')
    robust = parser.add_argument_group(
        'one robust shaper from several records (without --at)')
    robust.add_argument('--robust', action='store_true',
                        help='write shaper: auto with the omega_n and uncertainty whose band '
                             'covers every record (and the smallest zeta)')
    vtol = SHAPER_SPECS['vtol']
    robust.add_argument('--vtol', type=cli.positive_float, metavar='V',
                        help=f'tolerable residual vibration of the robust shaper, '
                             f'{vtol.minimum:g}..{vtol.maximum:g} (default {vtol.default:g})')
    parser.add_argument('--plot', metavar='OUT.png',
                        help='write the record, the fit and the spectrum to OUT.png')
    return parser


def read_csv(path: str) -> Dict[str, np.ndarray]:
    """Return the CSV's columns by header name, as floats."""
    try:
        with open(path, newline='') as stream:
            rows = list(csv.reader(stream))
    except OSError as error:
        raise CliError(f'cannot read {path}: {error.strerror or error}') from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise CliError(f'{path} is not a CSV file: {error}') from None
    rows = [row for row in rows if row and any(cell.strip() for cell in row)]
    if not rows:
        raise CliError(f'{path} is empty')
    header = [name.strip() for name in rows[0]]
    if len(set(header)) != len(header) or not all(header):
        raise CliError(f'{path}: the header row {",".join(header)!r} must name every column '
                       'once')
    data = rows[1:]
    if not data:
        raise CliError(f'{path} has a header but no data rows')
    values = np.empty((len(data), len(header)))
    for line, row in enumerate(data, start=2):
        if len(row) != len(header):
            raise CliError(f'{path}:{line}: {len(row)} values, the header has {len(header)}')
        for column, cell in enumerate(row):
            try:
                values[line - 2, column] = float(cell)
            except ValueError:
                raise CliError(f'{path}:{line}: {header[column]}={cell.strip()!r} is not a '
                               'number') from None
    if not np.all(np.isfinite(values)):
        line = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0]) + 2
        raise CliError(f'{path}:{line}: NaN or infinite value')
    return {name: values[:, i] for i, name in enumerate(header)}


def sample_rate(columns: Dict[str, np.ndarray], rate_hz: Optional[float], path: str):
    """Return (rate Hz, name of the time column or None)."""
    time_name = next((name for name in columns if name.lower() in TIME_COLUMNS), None)
    if rate_hz is not None:
        return rate_hz, time_name
    if time_name is None:
        raise CliError(f'{path} has no time (or t) column: give --rate-hz')
    t = columns[time_name]
    if t.size < 2:
        raise CliError(f'{path}: one sample is not a record')
    intervals = np.diff(t)
    median = float(np.median(intervals))
    if not median > 0:
        raise CliError(f'{path}: column {time_name} does not increase')
    worst = float(np.max(np.abs(intervals - median)))
    if worst > INTERVAL_TOLERANCE * median:
        raise CliError(f'{path}: column {time_name} is not uniformly sampled (an interval '
                       f'differs from the median {median:.6g} s by {worst:.3g} s); resample it')
    return 1.0 / median, time_name


def _mode_rows(results) -> List[Dict]:
    rows = []
    for column, result in results:
        for mode in result.modes:
            row = {'column': column}
            row.update(mode.as_dict())
            rows.append(row)
    return sorted(rows, key=lambda row: row['frequency_hz'])


def format_table(results, rate: float) -> str:
    """Return the modes of every column as a text table."""
    lines = [f'{"column":<14} {"f (Hz)":>10} {"+-":>8} {"omega_n":>10} {"zeta":>8} {"+-":>8} '
             f'{"amplitude":>11} {"signif.":>9} {"conf.":>6}']
    for column, result in results:
        if not result.modes:
            lines.append(f'{column:<14} no mode found ({result.samples} samples at '
                         f'{rate:g} Hz, residual rms {result.noise_rms:.4g})')
            continue
        for mode in result.modes:
            flag = '  near Nyquist: may be aliased' if mode.near_nyquist else ''
            lines.append(
                f'{column:<14} {mode.frequency_hz:10.5g} {mode.frequency_se_hz:8.2g} '
                f'{mode.omega_n:10.5g} {mode.zeta:8.4f} {mode.zeta_se:8.2g} '
                f'{mode.amplitude:11.4g} {mode.significance:9.3g} {mode.confidence:6.3f}{flag}')
    return '\n'.join(lines)


def _strongest(results, path: str):
    """Return (column, mode) of the strongest mode, every (column, mode) and its shaper zeta."""
    modes = [(column, mode) for column, result in results for mode in result.modes]
    if not modes:
        raise CliError(f'no mode found in {path}: no parameter file to write')
    column, primary = max(modes, key=lambda item: item[1].amplitude)
    return column, primary, modes, min(max(primary.zeta, 0.0), 0.99)


def format_yaml(results, path: str) -> str:
    """Return a peis_shaper parameter file for the strongest mode (others as comments)."""
    column, primary, modes, zeta = _strongest(results, path)
    lines = [
        f'# peis_shaper parameters from {PROG} {path}: the strongest mode ({column}).',
        f'# f = {primary.frequency_hz:.6g} Hz +- {primary.frequency_se_hz:.2g}, zeta = '
        f'{primary.zeta:.4g} +- {primary.zeta_se:.2g}, confidence {primary.confidence:.3f} '
        '(true f within 1 %)',
    ]
    others = [(c, m) for c, m in modes if m is not primary]
    if others:
        lines.append('# Other modes (the node shapes one mode; a product shaper per axis is '
                     'future work):')
        lines += [f'#   {c}: f = {m.frequency_hz:.6g} Hz (omega_n {m.omega_n:.6g} rad/s), '
                  f'zeta = {m.zeta:.4g}, amplitude {m.amplitude:.4g}' for c, m in others]
    lines += ['/**:', '  ros__parameters:', f'    omega_n: {primary.omega_n!r}',
              f'    zeta: {float(zeta)!r}']
    return '\n'.join(lines) + '\n'


class AxisTarget(NamedTuple):
    """Where ``--channel`` puts the identified mode: a node entry's channel, one axis or all."""

    node_keys: Tuple[str, ...]  # the key path of the node entry ('/**',) or as in the file
    params_file: Optional[str]  # the node's parameter file the output overlays
    channel: str
    index: Optional[int]  # None: every axis (one value)
    joints: Tuple[str, ...]  # the axis names (joint_state), '' where unknown
    omega_n: Tuple[float, ...]  # every axis's current value (empty: every axis)
    zeta: Tuple[float, ...]
    source: str  # where the other axes' values come from, for the comments


def read_params_file(path: str) -> List[Tuple[Tuple[str, ...], Dict[str, Any]]]:
    """Return the node entries of a ROS 2 parameter file: (key path, dotted parameters)."""
    try:
        with open(path) as stream:
            data = yaml.safe_load(stream)
    except OSError as error:
        raise CliError(f'cannot read {path}: {error.strerror or error}') from None
    except yaml.YAMLError as error:
        raise CliError(f'{path} is not YAML: {" ".join(str(error).split())}') from None
    entries = []

    def walk(node, keys):
        for key, value in node.items():
            if key == 'ros__parameters' and isinstance(value, dict):
                entries.append((keys, flatten(value)))
            elif isinstance(value, dict):
                walk(value, keys + (str(key),))

    if isinstance(data, dict):
        walk(data, ())
    if not entries:
        raise CliError(f'{path} has no ros__parameters: not a ROS 2 parameter file')
    return entries


def _values(parameters: Dict[str, Any], name: str, path: str) -> Tuple[float, ...]:
    """Return the double list ``name`` of a parameter file ([] when absent)."""
    value = parameters.get(name, [])
    if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise CliError(f'{path}: {name} must be a list of numbers, got {value!r}')
    return tuple(float(v) for v in value)


def axis_target(args) -> AxisTarget:
    """Return the per-axis target of ``--channel`` (and ``--joint`` / ``--index``)."""
    channel = args.channel
    node = defaults()
    if args.params_file is None:
        if (args.joint is not None or args.index is not None) and not args.joints:
            raise CliError(f'--joint and --index need the joints of {channel}: give the '
                           "node's parameter file (--params-file NODE.yaml) or --joints")
        keys, joints = ('/**',), tuple(args.joints or ())
        omega_n, zeta = (node['omega_n'],) * len(joints), (node['zeta'],) * len(joints)
        source = (f"get the node's default omega_n {node['omega_n']:.6g} rad/s and zeta "
                  f"{node['zeta']:g} (no --params-file given)")
    else:
        path = args.params_file
        # A node entry has the channel if it lists it (or leaves the default channels).
        found = [(k, p) for k, p in read_params_file(path)
                 if channel in (p.get('channels') or node['channels'])]
        if len(found) != 1:
            named = ', '.join('/'.join(k) for k, _ in found)
            raise CliError(f'{path}: ' + (f'no node entry has a channel {channel!r}' if not found
                                          else f'several node entries have channel '
                                               f'{channel!r} ({named}): give one of them'))
        keys, parameters = found[0]
        joints = tuple(str(j) for j in parameters.get(f'{channel}.joints') or ())
        if args.joints and tuple(args.joints) != joints:
            raise CliError(f'--joints {" ".join(args.joints)} differ from {channel}.joints '
                           f'[{", ".join(joints)}] in {path}')
        lists = {name: _values(parameters, f'{channel}.{name}', path)
                 for name in ('omega_n', 'zeta')}
        count = len(joints) or max([len(v) for v in lists.values() if len(v) > 1] or [0])
        if count == 0 and (args.joint is not None or args.index is not None):
            raise CliError(f'{path} gives neither {channel}.joints nor a per-axis list: the '
                           'number of axes is unknown (give --joints)')
        current = {}
        for name, values in lists.items():
            if len(values) not in (0, 1, count):
                raise CliError(f'{path}: {channel}.{name} has {len(values)} values for '
                               f'{count} axes (0, 1 or one per axis)')
            wide = parameters.get(name, node[name])
            if not isinstance(wide, (int, float)) or isinstance(wide, bool):
                raise CliError(f'{path}: {name} must be a number, got {wide!r}')
            current[name] = values if len(values) == count else (
                float(values[0] if values else wide),) * count
        omega_n, zeta = current['omega_n'], current['zeta']
        source = f'keep their values from {path}'
    names = joints or ('',) * len(omega_n)
    index = args.index
    if args.joint is not None:
        if args.joint not in joints:
            raise CliError(f'{channel} has no joint {args.joint!r} (its joints: '
                           f'{", ".join(joints) or "none named"})')
        index = joints.index(args.joint)
    if index is not None and not 0 <= index < len(omega_n):
        raise CliError(f'--index {index} is not an axis of {channel} (0..{len(omega_n) - 1})')
    return AxisTarget(keys, args.params_file, channel, index, names, omega_n, zeta, source)


def _axis_label(target: AxisTarget, index: int) -> str:
    name = target.joints[index]
    return f'{target.channel}[{index}]' + (f' ({name})' if name else '')


def format_axis_yaml(results, path: str, target: AxisTarget) -> str:
    """Return the overlay that sets ``<channel>.omega_n`` / ``.zeta`` to the strongest mode."""
    column, primary, _, zeta = _strongest(results, path)
    where = (f'{target.channel} (every axis)' if target.index is None
             else _axis_label(target, target.index))
    lines = [
        f'# peis_shaper parameters from {PROG} {path}: the strongest mode ({column}) for '
        f'{where}.',
        f'# f = {primary.frequency_hz:.6g} Hz +- {primary.frequency_se_hz:.2g}, zeta = '
        f'{primary.zeta:.4g} +- {primary.zeta_se:.2g}, confidence {primary.confidence:.3f} '
        '(true f within 1 %)',
    ]
    if target.index is None:
        omega_n, zetas = [primary.omega_n], [zeta]
    else:
        omega_n, zetas = list(target.omega_n), list(target.zeta)
        omega_n[target.index], zetas[target.index] = primary.omega_n, zeta
        others = [i for i in range(len(omega_n)) if i != target.index]
        if others:
            lines.append(f'# The other axes {target.source}:')
            lines += [f'#   {_axis_label(target, i)}: omega_n {omega_n[i]:.6g} rad/s, zeta '
                      f'{zetas[i]:g}' for i in others]
    lines += ["# Give it after the node's parameter file (the later file wins):",
              '#   ros2 run peis_ros peis_shaper --ros-args --params-file '
              f'{target.params_file or "NODE.yaml"} --params-file THIS_FILE']
    indent = ''
    for key in target.node_keys:
        lines.append(f'{indent}{key}:')
        indent += '  '
    lines += [f'{indent}ros__parameters:', f'{indent}  {target.channel}:',
              f'{indent}    omega_n: [{", ".join(yaml_float(v) for v in omega_n)}]',
              f'{indent}    zeta: [{", ".join(yaml_float(v) for v in zetas)}]']
    return '\n'.join(lines) + '\n'


def write_plot(out: str, results, columns: Dict[str, np.ndarray], rate: float) -> str:
    """Write the record and fit (top) and the spectrum with the modes marked (bottom)."""
    from peis_ros.tools import plotting
    figure = plotting.new_figure(9.0, 6.0)
    record_axis, spectrum_axis = figure.subplots(2, 1)
    for column, result in results:
        y = columns[column]
        t = np.arange(y.size) / rate
        line, = record_axis.plot(t, y, lw=0.8, alpha=0.6, label=f'{column} (record)')
        record_axis.plot(t, result.fit, lw=1.2, color=line.get_color(), ls='--',
                         label=f'{column} (fit, {len(result.modes)} modes)')
        detrended = y - result.trend
        n = y.size
        nfft = 1 << int(math.ceil(math.log2(4 * n)))
        spectrum = np.abs(np.fft.rfft(detrended * np.hanning(n), nfft)) / (np.sum(
            np.hanning(n)) / 2)
        freqs = np.fft.rfftfreq(nfft, 1.0 / rate)
        spectrum_axis.semilogy(freqs[1:], spectrum[1:], lw=0.8, color=line.get_color(),
                               label=column)
        for mode in result.modes:
            spectrum_axis.axvline(mode.damped_frequency_hz, color=line.get_color(), ls=':',
                                  lw=1.0)
            spectrum_axis.annotate(f'{mode.frequency_hz:.4g} Hz, ζ={mode.zeta:.3g}',
                                   (mode.damped_frequency_hz, 1.0),
                                   xycoords=('data', 'axes fraction'), rotation=90, va='top',
                                   ha='right', fontsize=8)
    record_axis.set_xlabel('time (s)')
    record_axis.set_ylabel('record')
    record_axis.legend(fontsize=8, loc='upper right')
    record_axis.set_title('peis_identify: record and fitted model (modes + trend)')
    spectrum_axis.set_xlabel('frequency (Hz)')
    spectrum_axis.set_ylabel('amplitude spectrum (trend removed)')
    highest = max([m.frequency_hz for _, r in results for m in r.modes] or [rate / 10])
    spectrum_axis.set_xlim(0, min(rate / 2, 3 * highest))
    spectrum_axis.legend(fontsize=8, loc='upper right')
    try:
        return plotting.save(figure, out)
    except OSError as error:
        raise CliError(f'cannot write {out}: {error.strerror or error}') from None


def _identify_file(args, path: str):
    """Return (results, rate, columns) of every measured column of the CSV ``path``."""
    columns = read_csv(path)
    rate, time_name = sample_rate(columns, args.rate_hz, path)
    command = None
    if args.command_column is not None:
        if args.command_column not in columns:
            raise CliError(f'{path} has no column {args.command_column!r} (it has '
                           f'{", ".join(columns)})')
        command = columns[args.command_column]
    names = args.column or [name for name in columns
                            if name not in (time_name, args.command_column)]
    if not names:
        raise CliError(f'{path} has no measured column to identify')
    for name in names:
        if name not in columns:
            raise CliError(f'{path} has no column {name!r} (it has {", ".join(columns)})')
    results = []
    for name in names:
        try:
            results.append((name, identify(columns[name], rate, command=command,
                                           max_modes=args.max_modes,
                                           trend_order=args.trend_order,
                                           min_significance=args.min_significance)))
        except ValueError as error:
            raise CliError(f'{name}: {error}') from None
    return results, rate, columns


def _at_values(args) -> Tuple[str, List[float]]:
    """Return the variable name and value of each file from ``--at NAME=VALUE``."""
    if len(args.at) != len(args.files):
        raise CliError(f'{len(args.files)} files and {len(args.at)} --at: give one --at '
                       'NAME=VALUE per file, in order')
    names, values = set(), []
    for at in args.at:
        name, equals, value = at.partition('=')
        try:
            values.append(float(value))
        except ValueError:
            values.append(math.nan)
        if not equals or not name or not math.isfinite(values[-1]):
            raise CliError(f'--at {at!r}: write NAME=VALUE with a finite number, e.g. L=0.5')
        names.add(name)
    if len(names) > 1:
        raise CliError(f'--at names {", ".join(sorted(names))}: a table is over one variable')
    return names.pop(), values


def format_schedule_yaml(args) -> str:
    """Return the node YAML of the table schedule of the strongest mode of each file."""
    if not args.applies_to:
        raise CliError('--at writes a schedule: give --applies-to with the channels or extra '
                       'modes it moves')
    variable, values = _at_values(args)
    name = args.schedule or variable
    rows = []
    for path, value in zip(args.files, values):
        results, _, _ = _identify_file(args, path)
        column, mode, _, zeta = _strongest(results, path)
        rows.append((value, mode.omega_n, float(zeta), path, column, mode))
    rows.sort(key=lambda row: row[0])
    x = [row[0] for row in rows]
    omega_n = [float(row[1]) for row in rows]
    zeta = [row[2] for row in rows]
    parameters = {f'{name}.law': 'table', f'{name}.applies_to': list(args.applies_to),
                  f'{name}.table.x': x, f'{name}.table.omega_n': omega_n,
                  f'{name}.table.zeta': zeta}
    try:  # the node's own checks: a value given twice, a frequency out of range...
        build_schedule(name, parameters, args.applies_to, ())
    except ConfigError as error:
        raise CliError(str(error)) from None
    lines = [f'# peis_shaper schedule {name} from {PROG}: the strongest mode of each record, '
             f'at its {variable}.']
    lines += [f'#   {variable} = {value:g}: {path} ({column}): f = {mode.frequency_hz:.6g} Hz '
              f'+- {mode.frequency_se_hz:.2g}, zeta = {mode.zeta:.4g}, confidence '
              f'{mode.confidence:.3f}' for value, _, _, path, column, mode in rows]
    lines += ['# Give the topic and type of the variable (see docs/node.md "Modes that move").',
              '/**:', '  ros__parameters:', f'    schedules: [{name}]', f'    {name}:',
              '      law: table', f'      applies_to: [{", ".join(args.applies_to)}]',
              '      table:', f'        x: [{", ".join(repr(v) for v in x)}]',
              f'        omega_n: [{", ".join(repr(v) for v in omega_n)}]',
              f'        zeta: [{", ".join(repr(v) for v in zeta)}]']
    return '\n'.join(lines) + '\n'


class RobustRecord(NamedTuple):
    """One record of ``--robust``: its strongest mode and the band its estimate covers."""

    path: str
    column: str
    mode: Any  # the IdentifiedMode
    zeta: float  # its zeta, clipped to the shaper's range
    low: float  # omega_n - COVER_STANDARD_ERRORS standard errors, rad/s
    high: float


class RobustDesign(NamedTuple):
    """What ``--robust`` writes: the centre, the uncertainty, the zeta and the shaper."""

    records: Tuple[RobustRecord, ...]
    omega_n: float  # the band's centre, rad/s
    uncertainty: float  # its half width / omega_n
    zeta: float
    vtol: float
    train: Any  # the ImpulseTrain auto chose (continuous time)
    vibration: Tuple[float, ...]  # V of each record (at its omega_n and zeta), a fraction
    widened: bool  # the spread was below UNCERTAINTY_MIN: the band is auto's narrowest


def robust_design(records: Sequence[RobustRecord], vtol: float) -> RobustDesign:
    """
    Return the ``shaper: auto`` design whose band covers every record's frequency estimate.

    The band runs from the lowest ``low`` to the highest ``high``; ``omega_n`` is its centre
    and ``uncertainty`` its half width over ``omega_n`` (raised to ``UNCERTAINTY_MIN`` if
    below); zeta is the smallest record's. Raises CliError for a spread no auto band covers.
    """
    spec = SHAPER_SPECS['vtol']
    if range_error(spec, vtol):
        raise CliError(f'--vtol {vtol:g}: {range_error(spec, vtol)}')
    low = min(record.low for record in records)
    high = max(record.high for record in records)
    omega_n = 0.5 * (low + high)
    uncertainty = (high - low) / (high + low) if low > 0.0 else math.inf
    if not uncertainty <= UNCERTAINTY_MAX:
        spread = ', '.join(f'{r.mode.omega_n:.4g}' for r in records)
        raise CliError(f'the modes of the records ({spread} rad/s, each +- '
                       f'{COVER_STANDARD_ERRORS:g} standard errors) span more than the '
                       f'largest uncertainty +-{100 * UNCERTAINTY_MAX:g} %: tag each record '
                       'with --at NAME=VALUE for a table schedule instead')
    widened = uncertainty < UNCERTAINTY_MIN
    uncertainty = max(uncertainty, UNCERTAINTY_MIN)
    zeta = min(record.zeta for record in records)
    values = {'shaper': 'auto', 'omega_n': omega_n, 'zeta': zeta, 'uncertainty': uncertainty,
              'vtol': vtol}
    try:  # the node's own plan and design (continuous: the node designs at its rate)
        train = design_train(ShapingPlan.from_values(values).primary)
    except ConfigError as error:
        raise CliError(f'no robust shaper: {error}') from None
    vibration = tuple(float(residual_vibration(train, r.zeta, r.mode.omega_n)) for r in records)
    return RobustDesign(tuple(records), omega_n, uncertainty, zeta, vtol, train, vibration,
                        widened)


def format_robust_yaml(args) -> Tuple[str, List[str]]:
    """Return the node YAML of the robust ``shaper: auto`` for every file, and the notes."""
    if len(args.files) < 2:
        raise CliError('--robust covers several records: give two or more files (one record: '
                       '--yaml)')
    records = []
    for path in args.files:
        results, _, _ = _identify_file(args, path)
        column, mode, _, zeta = _strongest(results, path)
        margin = COVER_STANDARD_ERRORS * 2.0 * math.pi * mode.frequency_se_hz
        records.append(RobustRecord(path, column, mode, float(zeta), mode.omega_n - margin,
                                    mode.omega_n + margin))
    design = robust_design(records, SHAPER_SPECS['vtol'].default if args.vtol is None
                           else args.vtol)
    label = design.train.design.get('auto_report') or \
        f'{design.train.name}, {design.train.duration:.6g} s'
    low = design.omega_n * (1 - design.uncertainty)
    high = design.omega_n * (1 + design.uncertainty)
    lines = [f'# peis_shaper parameters from {PROG} --robust: one shaper: auto for '
             f'{len(records)} records, V <= vtol on omega_n (1 -+ uncertainty).']
    lines += [f'#   {r.path} ({r.column}): f = {r.mode.frequency_hz:.6g} Hz +- '
              f'{r.mode.frequency_se_hz:.2g} (omega_n {r.mode.omega_n:.6g} rad/s), zeta = '
              f'{r.mode.zeta:.4g}, confidence {r.mode.confidence:.3f}: V = {100 * v:.3g} %'
              for r, v in zip(records, design.vibration)]
    lines += [f'# The band {low:.6g} .. {high:.6g} rad/s covers the omega_n of each record +- '
              f'{COVER_STANDARD_ERRORS:g} standard errors'
              + (f' (widened to the narrowest of auto, +-{100 * UNCERTAINTY_MIN:g} %)'
                 if design.widened else '') + '.',
              '# zeta: the smallest of the records (the lightly damped end; a design for a '
              'larger zeta leaves more vibration there).',
              f'# Designed here in continuous time (the node designs at its rate): {label}',
              '#   ros2 run peis_ros peis_shaper --ros-args --params-file THIS_FILE',
              '/**:', '  ros__parameters:', '    shaper: auto',
              f'    omega_n: {yaml_float(design.omega_n)}', f'    zeta: {yaml_float(design.zeta)}',
              f'    uncertainty: {yaml_float(design.uncertainty)}',
              f'    vtol: {yaml_float(design.vtol)}']
    notes = [f'{r.path}: V = {100 * v:.3g} % > vtol {100 * design.vtol:g} % at its own zeta '
             f'{r.zeta:.4g} (the shaper is designed for zeta {design.zeta:.4g})'
             for r, v in zip(records, design.vibration) if v > design.vtol * (1 + 1e-6)]
    return '\n'.join(lines) + '\n', notes


def run(argv: Optional[Sequence[str]] = None) -> int:
    """Run the CLI; raises CliError for a reportable failure."""
    args = _parser().parse_args(argv)
    if args.robust:
        if args.at:
            raise CliError('--robust and --at: one robust shaper for untagged records '
                           '(--robust) or a table schedule over tagged ones (--at), not both')
        for name in ('channel', 'plot', 'json', 'schedule', 'applies_to'):
            if getattr(args, name):
                raise CliError(f'--{name.replace("_", "-")} does not go with --robust (it '
                               'writes the node-wide shaper: auto)')
        text, notes = format_robust_yaml(args)
        for note in notes:
            print(f'{PROG}: note: {note}', file=sys.stderr)
        print(text.rstrip('\n'))
        return 0
    if args.vtol is not None:
        raise CliError('--vtol is for the robust shaper: it goes with --robust')
    if args.at or len(args.files) > 1:
        if not args.at:
            raise CliError(f'{len(args.files)} files: tag each with --at NAME=VALUE (its value '
                           'of the scheduling variable) to write a table schedule, or give '
                           '--robust for one shaper covering them all')
        for name in ('channel', 'plot', 'json'):
            if getattr(args, name):
                raise CliError(f'--{name} is for one record; --at writes a table schedule')
        print(format_schedule_yaml(args).rstrip('\n'))
        return 0
    args.file = args.files[0]
    if args.channel is None:
        for name in ('joint', 'index', 'params_file', 'joints'):
            if getattr(args, name) is not None:
                raise CliError(f'--{name.replace("_", "-")} needs --channel (see {PROG} --help)')
    elif not args.yaml:
        raise CliError(f'--channel writes a parameter file: give --yaml (see {PROG} --help)')
    target = axis_target(args) if args.channel is not None else None
    results, rate, columns = _identify_file(args, args.file)
    if target is not None:
        text = format_axis_yaml(results, args.file, target)
        if args.params_file is None and target.index is not None and len(target.joints) > 1:
            print(f'{PROG}: note: the other axes of {target.channel} {target.source}',
                  file=sys.stderr)
    elif args.yaml:
        text = format_yaml(results, args.file)
    elif args.json:
        text = json.dumps({'modes': _mode_rows(results), 'sample_rate_hz': rate,
                           'method': results[0][1].method,
                           'samples': results[0][1].samples}, indent=2)
    else:
        text = format_table(results, rate)
    if args.plot:
        written = write_plot(args.plot, results, columns, rate)
        print(f'wrote {written}', file=sys.stderr)
    print(text.rstrip('\n'))
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``peis_identify``: exit 0, or 2 with a one-line error."""
    return cli.run_main(PROG, run, argv)


if __name__ == '__main__':
    sys.exit(main())
