"""
Live demo (``make demo``): the peis_shaper node shaping a move sequence for a flexible plant.

One ROS graph on localhost: the ``peis_shaper`` node runs as a subprocess with the installed
``config/peis_shaper.yaml`` (the package's share directory, or the source tree's when run
from a checkout; ``--config`` names another), plus the shaper chosen on the command line, as a
parameter file made by :func:`peis_ros.tools.report.format_yaml`; the demo designs the same
shaper
through the node's configuration layer (:mod:`peis_ros.config.plan`); this process is the
setpoint source, publishing a
sequence of moves on the node's input topic, and the simulated plant: second-order modes at the
design frequency and off it by the chosen frequency errors, exactly discretized
(:mod:`peis_ros.core.plant`), driven once by the raw and once by the shaped setpoints the node
publishes.

The source is clocked by the node: it publishes the next raw sample as soon as a shaped sample
arrives, so every tick of the node's timer normally sees exactly one new input, and both plants
take one sample period per shaped message whatever the wall-clock jitter. A sample that arrives
after the tick (under load) is recognized from the node's output (:class:`Lockstep`), so the
raw plant is always driven by the setpoints the node's ticks really used. The demo checks the
node against the core: its output must equal ``shape_signal`` of those setpoints.

It prints a table of the residual vibration per mode (the oscillation amplitude about the final
position once each command has come to rest, raw vs shaped) next to the design's prediction
(the discrete shaper's residual vibration at the mode's frequency), and writes a plot of the
commands and the plant responses. ``--short`` is the CI mode.

``--two-modes`` gives the node an extra mode (``modes: [second]``, a ZVD at
SECOND_MODE_FACTOR times the design frequency, as the node's ``<mode>.*`` parameters) and
the plant a second mode there (at the same frequency errors): the shaper is the design
convolved with the second mode's, and a table per mode shows both are left quiet.
"""

import argparse
import math
import os
import sys
import tempfile
from typing import Dict, List, NamedTuple, Optional, Sequence

import numpy as np
from peis_ros.config.plan import build_shaper, design_plan, ModeConfig, ShaperConfig, ShapingPlan
from peis_ros.config.schema import channel_parameters, ConfigError, defaults
from peis_ros.core.plant import Mode, vibration_amplitude
from peis_ros.core.sensitivity import residual_vibration
from peis_ros.core.shapers import HUMP_COUNTS, SHAPER_NAMES
from peis_ros.core.streaming import shape_signal
# The ROS graph of the demo (peis_ros.demo.graph); DemoError and Lockstep re-exported.
from peis_ros.demo.graph import CHECKOUT, DemoError, domain_id, Lockstep, LOCKSTEP_TOLERANCE
from peis_ros.demo.graph import PROG, run_graph
from peis_ros.node.parameters import NODE_PARAMETERS
from peis_ros.tools import cli
from peis_ros.tools.report import format_modes_yaml, format_yaml, modes_report, report
from peis_ros.tools.report import shaper_label

__all__ = ['main', 'DemoError', 'Lockstep', 'build_schedule', 'load_config', 'residual_table',
           'default_config']

PACKAGE = 'peis_ros'
CONFIG_NAME = os.path.join('config', 'peis_shaper.yaml')
DEFAULT_OUTPUT = os.path.join('out', 'demo.png')
DEFAULT_FREQ_ERRORS = (-30.0, -20.0, 0.0, 20.0, 30.0)
# Run lengths (s of simulated time = s of wall time at the node's rate).
DEFAULT_DURATION_S = 12.0
SHORT_DURATION_S = 4.0
# Positions the moves go to, in turn; every other move is a short ramp instead of a step.
MOVE_TARGETS = (1.0, 0.4, 1.2, -0.2, 0.6, 0.0)
RAMP_S = 0.2
# Two command samples closer than this (position units) are equal: the command is at rest.
REST_TOLERANCE = 1e-9
# --two-modes: the second mode, relative to the design's (frequency), and its damping.
SECOND_MODE_FACTOR = 4.0
SECOND_MODE_ZETA = 0.02


# --------------------------------------------------------------------------------------------
# Configuration.

def default_config() -> str:
    """
    Return the node's parameter file the demo runs with: the installed package's.

    The share directory of ``peis_ros`` in the ament index (a colcon or apt install); run from
    a source checkout without one, the checkout's ``config/peis_shaper.yaml``.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = os.path.join(get_package_share_directory(PACKAGE), CONFIG_NAME)
    except (ImportError, LookupError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        installed = None
    if installed is not None and os.path.isfile(installed):
        return installed
    if CHECKOUT is not None:
        return os.path.join(CHECKOUT, CONFIG_NAME)
    raise DemoError(f'{PACKAGE} is not installed in the ament index (source your workspace) '
                    'and this is no source checkout: name the node config with --config')


class DemoConfig(NamedTuple):
    """The node's shaper configuration, rate and the topics of the channel the demo drives."""

    shaper_config: ShaperConfig
    rate_hz: float
    input_topic: str
    output_topic: str

    def __getattr__(self, name):
        """Read the shaper parameters (``config.zeta``...) through to the ShaperConfig."""
        if name in ShaperConfig._fields:
            return getattr(self.shaper_config, name)
        raise AttributeError(name)


def load_config(path: str, overrides: Dict) -> DemoConfig:
    """
    Read the node's parameter file (``/**`` or ``peis_shaper`` section) and apply overrides.

    Values the file does not set take the node's defaults (:mod:`peis_ros.config.schema`); the
    shaper, zeta, omega_n and rate_hz must be set (the default config sets them all).
    """
    import yaml
    try:
        with open(path) as stream:
            document = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as error:
        raise DemoError(f'cannot read the node config {path}: {error}') from None
    parameters = None
    for key in ('/**', 'peis_shaper', '/peis_shaper'):
        section = (document or {}).get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            parameters = dict(section['ros__parameters'])
            break
    if parameters is None:
        raise DemoError(f'{path} has no "/**: ros__parameters:" section for peis_shaper')
    parameters.update({k: v for k, v in overrides.items() if v is not None})
    missing = [k for k in ('shaper', 'zeta', 'omega_n', 'rate_hz') if k not in parameters]
    if missing:
        raise DemoError(f'{path} does not set {", ".join(missing)}')
    values = {**defaults(NODE_PARAMETERS), **parameters}
    if values['mode'] != 'timer':
        raise DemoError(f'{path}: the demo needs mode timer (the node clocks the source)')
    name = values['channels'][0]
    channel = {spec.name.split('.', 1)[1]: spec.default
               for spec in channel_parameters(name, int(values['max_axes']))}
    channel.update(parameters.get(name) or {})
    if channel['type'] != 'float64_multi_array':
        raise DemoError(f'{path}: the demo drives a float64_multi_array channel; channel '
                        f'{name!r} is {channel["type"]}')
    try:
        shaper = ShaperConfig.from_mapping(values).check()
    except (ConfigError, TypeError) as error:
        raise DemoError(f'{path}: {error}') from None
    return DemoConfig(shaper_config=shaper, rate_hz=float(values['rate_hz']),
                      input_topic=str(channel['input_topic']),
                      output_topic=str(channel['output_topic']))


def build_schedule(duration_s: float, rate_hz: float, span_s: float, short: bool) -> Dict:
    """
    Return the raw setpoint samples and the moves of a run of about ``duration_s`` seconds.

    The run holds still, makes moves every ``dwell`` seconds (alternating steps and short
    ramps through ``MOVE_TARGETS``), and ends with a tail long enough for the shaped command
    (``span_s`` longer than the raw one) to come to rest and its residual vibration to show.
    """
    hold = 0.3 if short else 0.5
    dwell = 1.0 if short else 1.5
    tail = span_s + (1.0 if short else 2.5)
    moves = max(1, int(math.floor((duration_s - hold - tail - RAMP_S) / dwell)) + 1)
    moves = min(moves, 50)
    total = max(duration_s, hold + (moves - 1) * dwell + RAMP_S + tail)
    samples = int(math.ceil(total * rate_hz))
    t = np.arange(samples) / rate_hz
    raw = np.zeros(samples)
    start_position = 0.0
    listing = []
    for index in range(moves):
        target = MOVE_TARGETS[index % len(MOVE_TARGETS)]
        begin = hold + index * dwell
        ramp = RAMP_S if index % 2 else 0.0
        if ramp > 0.0:
            fraction = np.clip((t - begin) / ramp, 0.0, 1.0)
        else:
            fraction = (t >= begin).astype(float)
        active = t >= begin
        # Exactly the target at the end of a ramp (start + (target - start) * 1 may round off).
        raw[active] = np.where(fraction[active] >= 1.0, target,
                               start_position + (target - start_position) * fraction[active])
        listing.append({'start_s': begin, 'ramp_s': ramp, 'from': start_position,
                        'to': target})
        start_position = target
    return {'raw': raw, 'moves': listing, 'duration_s': samples / rate_hz}


# --------------------------------------------------------------------------------------------
# Residual vibration.

def _rest_index(command: np.ndarray) -> int:
    """Index of the sample at which the command last changed (0 if it never did)."""
    changes = np.flatnonzero(np.abs(np.diff(command)) > REST_TOLERANCE)
    return int(changes[-1] + 1) if changes.size else 0


def residual_table(modes: Sequence[Mode], raw: np.ndarray, shaped: np.ndarray,
                   raw_states, shaped_states) -> List[Dict]:
    """
    Residual vibration per mode: amplitude of the free oscillation once each command rests.

    ``*_states`` are (positions, velocities), samples x modes, after each sample; the rows
    also hold the sample indices the amplitudes were taken at (``raw_rest``,
    ``shaped_rest``). The raw
    plant is measured one sample after the raw command's last change, the shaped plant one
    sample after the shaped command's (the shaper's span later): their ratio is the shaper's
    residual vibration V at the mode's frequency, as the paper defines it.
    """
    raw_rest, shaped_rest = _rest_index(raw), _rest_index(shaped)
    rows = []
    for m, mode in enumerate(modes):
        raw_amplitude = float(vibration_amplitude(
            mode, raw_states[0][raw_rest, m] - raw[raw_rest], raw_states[1][raw_rest, m]))
        shaped_amplitude = float(vibration_amplitude(
            mode, shaped_states[0][shaped_rest, m] - shaped[shaped_rest],
            shaped_states[1][shaped_rest, m]))
        rows.append({'raw': raw_amplitude, 'shaped': shaped_amplitude,
                     'ratio': shaped_amplitude / raw_amplitude if raw_amplitude > 0 else math.nan,
                     'raw_rest': raw_rest, 'shaped_rest': shaped_rest})
    return rows


# --------------------------------------------------------------------------------------------
# Command line.

def _errors(text: str) -> List[float]:
    try:
        values = [float(part) for part in text.split(',') if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: frequency errors are numbers in %') from None
    if not values or any(not math.isfinite(v) or v <= -100.0 for v in values):
        raise argparse.ArgumentTypeError(f'{text!r}: frequency errors must be > -100 %')
    return values


def _parser() -> argparse.ArgumentParser:
    parser = cli.ArgumentParser(
        prog=PROG,
        description='Run the peis_shaper node on a simulated flexible plant: a move sequence, '
                    'raw vs shaped, on modes at the design frequency and off it. Prints the '
                    'residual vibration per mode and writes a plot.',
        epilog='example: make demo ARGS="--shaper zvd --freq-errors -20 0 20"')
    parser.add_argument('--shaper', choices=SHAPER_NAMES,
                        help="shaper (default: the config's, pei)")
    parser.add_argument('--humps', type=int, choices=HUMP_COUNTS,
                        help="humps of a pei shaper (default: the config's, 2)")
    parser.add_argument('--vtol', type=float,
                        help="tolerable residual vibration, fraction (default: the config's)")
    parser.add_argument('--freq-errors', type=_errors, nargs='+', metavar='PERCENT',
                        help='frequency errors of the plant modes vs the design, in %% '
                             '(default: -30 -20 0 20 30)')
    length = parser.add_mutually_exclusive_group()
    length.add_argument('--duration', type=float, metavar='S',
                        help=f'simulated (= wall-clock) run time, s (default '
                             f'{DEFAULT_DURATION_S:g})')
    length.add_argument('--short', action='store_true',
                        help=f'CI mode: {SHORT_DURATION_S:g} s, two moves')
    parser.add_argument('--output', default=DEFAULT_OUTPUT, metavar='FILE.png',
                        help=f'plot of commands and plant responses (default {DEFAULT_OUTPUT})')
    parser.add_argument('--no-plot', action='store_true', help='do not write the plot')
    parser.add_argument('--adapt', action='store_true',
                        help='the adaptive demo instead: peis_identifier retunes the shaper '
                             'live (plant at 2.5 Hz, shaper starting at 2.0 Hz; see '
                             'peis_ros.demo.adapt --help)')
    parser.add_argument('--crane', action='store_true',
                        help='the hoisting crane instead: MuJoCo, the rope 2.0 -> 0.5 m while '
                             'the trolley travels 3 m, fixed vs scheduled shapers (see '
                             'peis_ros.demo.crane --help)')
    parser.add_argument('--two-modes', action='store_true',
                        help=f'a second plant mode at {SECOND_MODE_FACTOR:g}x the design '
                             "frequency, cancelled by the node's extra mode (modes: [second], "
                             'a ZVD): one table per mode')
    parser.add_argument('--config',
                        help="the node's parameter file (default: the installed package's "
                             "config/peis_shaper.yaml, or the checkout's)")
    return parser


def _format_table(label, config, rows, errors, predicted, moves, mode=None) -> str:
    zeta, omega_n = (config.zeta, config.omega_n) if mode is None else (mode.zeta,
                                                                        mode.omega_n)
    which = '' if mode is None else f'{mode.name} mode: '
    lines = [
        f'Residual vibration after {moves} moves, {which}{label} for zeta = {zeta:g}, '
        f'omega_n = {omega_n:.4g} rad/s ({omega_n / (2 * math.pi):.4g} Hz), '
        f'{config.rate_hz:g} Hz',
        '(oscillation amplitude about the final position once the command rests, in position '
        "units; predicted = the discrete design's V)",
        '  freq error   mode (Hz)   raw amplitude   shaped amplitude   shaped/raw   predicted',
    ]
    for error, row, prediction in zip(errors, rows, predicted):
        frequency = omega_n * (1.0 + error / 100.0) / (2.0 * math.pi)
        lines.append(f'  {error:+8.1f} %  {frequency:9.4f}   {row["raw"]:13.6f}   '
                     f'{row["shaped"]:16.6f}   {100 * row["ratio"]:8.3f} %   '
                     f'{100 * prediction:7.3f} %')
    return '\n'.join(lines)


def run(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo; return the exit status. Raises DemoError for reportable failures."""
    args = _parser().parse_args(argv)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise DemoError(f'--duration {args.duration:g}: must be > 0 s')
    errors = [e for group in (args.freq_errors or [DEFAULT_FREQ_ERRORS]) for e in group]
    config_path = os.path.abspath(args.config or default_config())
    config = load_config(config_path, {'shaper': args.shaper, 'humps': args.humps,
                                       'vtol': args.vtol})
    sample_period = 1.0 / config.rate_hz
    extra = []
    if args.two_modes:
        extra = [ModeConfig('second', 'zvd', 2, SECOND_MODE_ZETA,
                            SECOND_MODE_FACTOR * config.omega_n, 0.05)]
    try:
        # The shaper of the node's channel, as the node designs it (per mode, combined).
        plan = ShapingPlan(config.shaper_config, modes=tuple(extra))
        [design] = design_plan(
            plan, {'demo': 1}, lambda c: build_shaper(c, sample_period),
            sample_period).axis_designs('demo')
    except ConfigError as error:
        raise DemoError(str(error)) from None
    primary_train = design.designs[0].train
    discrete = design.active_discrete
    label = shaper_label(primary_train) + ''.join(
        f' x {shaper_label(d.train)}' for d in design.designs[1:])
    duration = SHORT_DURATION_S if args.short else (args.duration or DEFAULT_DURATION_S)
    schedule = build_schedule(duration, config.rate_hz, discrete.duration, args.short)
    # Plant modes: each mode at every frequency error (the primary's first).
    tables = [ModeConfig('primary', config.shaper, config.humps, config.zeta,
                         config.omega_n, config.vtol)] + extra
    modes = [Mode(m.omega_n * (1.0 + e / 100.0), m.zeta) for m in tables for e in errors]
    predicted = [float(residual_vibration(discrete, mode.zeta, mode.omega_n))
                 for mode in modes]

    taps = f'{len(discrete)} tap' + ('s' if len(discrete) != 1 else '')
    print(f'[{PROG}] {label} ({taps}, {discrete.duration:.3f} s) for a '
          f'{config.omega_n / (2 * math.pi):.4g} Hz mode (zeta = {config.zeta:g})'
          + ''.join(f' and a {m.omega_n / (2 * math.pi):.4g} Hz mode (zeta = {m.zeta:g})'
                    for m in extra) + '; plant modes '
          f'at {", ".join(f"{e:+g} %" for e in errors)}; {len(schedule["moves"])} moves over '
          f'{schedule["duration_s"]:.1f} s', file=sys.stderr)
    # Before rclpy is imported (in _run_graph) and for the node's process: DDS discovery
    # stays on loopback.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    with domain_id() as ros_domain, tempfile.TemporaryDirectory(prefix='peis_demo_') as tmp:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(ros_domain), PYTHONUNBUFFERED='1')
        # The chosen shaper as peis_design writes it for the node: the later file wins.
        overrides = os.path.join(tmp, 'design.yaml')
        data = report(primary_train, shaper=config.shaper, zeta=config.zeta,
                      omega_n=config.omega_n, vtol=config.vtol, humps=config.humps,
                      method=config.design, discretization=config.discretization)
        text = format_yaml(data)
        if extra:
            text += format_modes_yaml(modes_report(
                primary_train, data, extra, [d.train for d in design.designs[1:]]))
        with open(overrides, 'w') as stream:
            stream.write(text)
        node_args = [sys.executable, '-m', 'peis_ros.node.shaper_node', '--ros-args',
                     '--params-file', config_path, '--params-file', overrides,
                     '-p', 'publish_when_settled:=true']
        record = run_graph(config, schedule, modes, discrete, node_args, env)

    # The raw setpoints as the node's ticks sampled them (see Lockstep) and its outputs.
    raw, shaped = record['raw'], record['shaped']
    expected = shape_signal(discrete, raw, 1.0 / config.rate_hz, initial=raw[0])
    deviation = float(np.max(np.abs(np.asarray(expected).ravel() - shaped)))
    rows = residual_table(modes, raw, shaped, (record['raw_position'], record['raw_velocity']),
                          (record['shaped_position'], record['shaped_velocity']))
    for index, mode in enumerate(tables):
        part = slice(index * len(errors), (index + 1) * len(errors))
        if index:
            print()
        print(_format_table(label, config, rows[part], errors, predicted[part],
                            len(schedule['moves']), mode if extra else None))
    verdict = 'equal' if deviation <= LOCKSTEP_TOLERANCE else 'NOT EQUAL'
    print(f'node output vs core shape_signal of the raw setpoints its ticks used: max '
          f'|difference| = {deviation:.2e} ({verdict}); {record["held_over"]} of {raw.size} '
          f'ticks held the previous setpoint (it arrived after the tick), '
          f'{record["unmatched"]} unmatched')
    if not args.no_plot:
        from peis_ros.tools import plotting
        t = np.arange(raw.size) / config.rate_hz
        cases = [(f'mode at {mode.omega_n / (2 * math.pi):.3g} Hz '
                  f'(frequency error {e:+g} %): residual {100 * row["ratio"]:.2f} % of raw',
                  record['raw_position'][:, m] - raw, record['shaped_position'][:, m] - shaped)
                 for m, (e, row, mode) in enumerate(zip(errors * len(tables), rows, modes))
                 if not extra or e == 0.0]
        rest = [(t[rows[0]['raw_rest']], 'raw command at rest'),
                (t[rows[0]['shaped_rest']], 'shaped command at rest')]
        figure = plotting.demo_figure(
            t, raw, shaped, cases, marks=rest,
            title=f'peis_shaper demo: {label} at {config.rate_hz:g} Hz, design mode '
                  f'{config.omega_n / (2 * math.pi):.3g} Hz, ζ = {config.zeta:g}')
        print(f'wrote {plotting.save(figure, args.output, make_dirs=True)}')
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo on ``argv``; errors on one line: 2 for bad arguments/config, 1 else."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    if '--adapt' in arguments:
        # The adaptive demo (identifier retuning the shaper live): peis_ros/demo/adapt.py.
        from peis_ros.demo import adapt as adapt_demo
        return adapt_demo.main([a for a in arguments if a != '--adapt'])
    if '--trajectory' in arguments:
        # A FollowJointTrajectory goal through the proxy: peis_ros/demo/trajectory.py.
        from peis_ros.demo import trajectory as trajectory_demo
        return trajectory_demo.main([a for a in arguments if a != '--trajectory'])
    if '--crane' in arguments:
        # The hoisting crane in MuJoCo, fixed vs scheduled: peis_ros/demo/crane.py.
        from peis_ros.demo import crane as crane_demo
        return crane_demo.main([a for a in arguments if a != '--crane'])
    return cli.run_main(PROG, run, argv)


if __name__ == '__main__':
    sys.exit(main())
