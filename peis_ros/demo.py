"""
Live demo (``make demo``): the peis_shaper node shaping a move sequence for a flexible plant.

One ROS graph on localhost: the ``peis_shaper`` node runs as a subprocess with
``config/peis_shaper.yaml`` (plus the shaper chosen on the command line, as a parameter file
made by :func:`peis_ros.design.format_yaml`); this process is the setpoint source, publishing a
sequence of moves on the node's input topic, and the simulated plant: second-order modes at the
design frequency and off it by the chosen frequency errors, exactly discretized
(:mod:`peis_ros.plant`), driven once by the raw and once by the shaped setpoints the node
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
"""

import argparse
import contextlib
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, NamedTuple, Optional, Sequence

import numpy as np
from peis_ros.design import format_yaml, report, shaper_label
from peis_ros.discrete import DiscreteShaper, discretize
from peis_ros.domain_ids import NoFreeDomainId, reserved_domain_id
from peis_ros.plant import ModalPlant, Mode, vibration_amplitude
from peis_ros.sensitivity import residual_vibration
from peis_ros.shapers import make_shaper
from peis_ros.streaming import shape_signal

# Before rclpy is imported (lazily, in _run_graph) and before the node subprocess inherits the
# environment: DDS discovery stays on loopback.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

__all__ = ['main', 'DemoError', 'Lockstep', 'build_schedule', 'load_config', 'residual_table']

PROG = 'peis_demo'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_CONFIG = os.path.join(REPO, 'config', 'peis_shaper.yaml')
DEFAULT_OUTPUT = os.path.join('out', 'demo.png')
DEFAULT_FREQ_ERRORS = (-30.0, -20.0, 0.0, 20.0, 30.0)
DEMO_SHAPERS = ('pei', 'zv', 'zvd', 'zvdd', 'zvddd', 'ei', 'ei2', 'ei3', 'none')
# Run lengths (s of simulated time = s of wall time at the node's rate).
DEFAULT_DURATION_S = 12.0
SHORT_DURATION_S = 4.0
# Positions the moves go to, in turn; every other move is a short ramp instead of a step.
MOVE_TARGETS = (1.0, 0.4, 1.2, -0.2, 0.6, 0.0)
RAMP_S = 0.2
# Waiting for the node: its start-up (imports, design, discovery), then each shaped sample.
STARTUP_TIMEOUT_S = 30.0
STALL_TIMEOUT_S = 3.0
# Until the first shaped sample arrives the initial setpoint is re-sent at this period (s):
# messages published before the subscription is matched are lost.
PRIME_PERIOD_S = 0.1
# Two command samples closer than this (position units) are equal: the command is at rest.
REST_TOLERANCE = 1e-9
# Largest |node output - core prediction| taken as equal (float rounding only), position units.
LOCKSTEP_TOLERANCE = 1e-9


class DemoError(Exception):
    """
    A failure the demo reports on one line, with its exit status.

    Status 2: bad arguments, config or design (nothing was started); 1: the run failed.
    """

    def __init__(self, message: str, status: int = 2):
        super().__init__(message)
        self.status = status


# --------------------------------------------------------------------------------------------
# Configuration.

class DemoConfig(NamedTuple):
    """What the demo needs from the node's parameter file plus the command-line overrides."""

    shaper: str
    humps: int
    zeta: float
    omega_n: float
    vtol: float
    design: str
    discretization: str
    rate_hz: float
    input_topic: str
    output_topic: str


def load_config(path: str, overrides: Dict) -> DemoConfig:
    """
    Read the node's parameter file (``/**`` or ``peis_shaper`` section) and apply overrides.

    Values the file does not set take the node's defaults for the demo's purposes: the
    shaper parameters must be present (the default config has them all).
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
    if parameters.get('mode', 'timer') != 'timer':
        raise DemoError(f'{path}: the demo needs mode timer (the node clocks the source)')
    channels = parameters.get('channels', ['setpoint'])
    name = channels[0]
    channel = parameters.get(name, {}) or {}
    if channel.get('type', 'float64_multi_array') != 'float64_multi_array':
        raise DemoError(f'{path}: the demo drives a float64_multi_array channel; channel '
                        f'{name!r} is {channel.get("type")}')
    return DemoConfig(
        shaper=str(parameters['shaper']), humps=int(parameters.get('humps', 2)),
        zeta=float(parameters['zeta']), omega_n=float(parameters['omega_n']),
        vtol=float(parameters.get('vtol', 0.05)), design=str(parameters.get('design', 'exact')),
        discretization=str(parameters.get('discretization', 'exact')),
        rate_hz=float(parameters['rate_hz']),
        input_topic=str(channel.get('input_topic', name)),
        output_topic=str(channel.get('output_topic', f'{name}_shaped')))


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
# Processes and ROS.

@contextlib.contextmanager
def _domain_id():
    """
    Yield the ROS_DOMAIN_ID to use: the environment's, else a free one in 1..200.

    A free id is reserved with a lock file in /tmp for the run (the same convention as the
    tests' ``ros_domain_id`` fixture), so parallel demos and tests never share a graph.
    """
    given = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if given:
        if not given.isdigit() or not 0 <= int(given) <= 232:
            raise DemoError(f'ROS_DOMAIN_ID={given!r} is not a domain id (0..232)')
        yield int(given)
        return
    try:
        with reserved_domain_id() as domain_id:
            yield domain_id
    except NoFreeDomainId as error:
        raise DemoError(f'{error} (set ROS_DOMAIN_ID)') from None


class _NodeProcess:
    """The peis_shaper node in its own process group; its output goes to a log file."""

    def __init__(self, args: Sequence[str], env: Dict[str, str]):
        self.log = tempfile.NamedTemporaryFile(prefix='peis_demo_node_', suffix='.log')
        self.process = subprocess.Popen(
            list(args), stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT,
            env=env, cwd=REPO, start_new_session=True)

    def running(self) -> bool:
        return self.process.poll() is None

    def tail(self, lines: int = 8) -> str:
        """Return the last lines of the node's output."""
        self.log.flush()
        with open(self.log.name, errors='replace') as stream:
            return ''.join(stream.readlines()[-lines:]).rstrip()

    def stop(self, timeout: float = 10.0) -> None:
        """SIGINT to the node (by its PID: it leads its own group), SIGKILL if it hangs."""
        if self.process.poll() is None:
            try:
                os.kill(self.process.pid, signal.SIGINT)
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout)
            except ProcessLookupError:
                pass
        self.log.close()


class _Progress:
    """One live status line: rewritten in place on a terminal, a line now and then otherwise."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.tty = stream.isatty()
        self.last_print = 0.0
        self.last_key = None
        self.width = 0

    def update(self, text: str, key=None, force: bool = False) -> None:
        now = time.monotonic()
        if self.tty:
            if force or now - self.last_print >= 0.1:
                self.stream.write('\r' + text.ljust(self.width))
                self.stream.flush()
                self.width = len(text)
                self.last_print = now
        elif key != self.last_key or now - self.last_print >= 5.0:
            self.stream.write(text + '\n')
            self.stream.flush()
            self.last_print = now
        self.last_key = key

    def done(self) -> None:
        if self.tty and self.width:
            self.stream.write('\n')
            self.stream.flush()


class Lockstep:
    """
    Which raw setpoint each tick of the node used, told from the node's output.

    The source publishes the next raw sample (``pending``) as soon as a shaped sample arrives,
    so the node's next tick normally uses it. Under load it can arrive after that tick, which
    then holds the previous setpoint. The two cases give outputs that differ by the first
    tap's weight times the change, so each output is matched against both: ``observe`` returns
    the setpoint the tick really used, and the raw plant is driven by exactly the stream the
    node shaped (the raw setpoints sampled at the node's ticks).

    Parameters
    ----------
    raw : array_like
        The raw setpoints, in order.
    shaper : DiscreteShaper
        The node's discrete shaper.
    tolerance : float
        Largest |output - prediction| (position units) that counts as a match.

    """

    def __init__(self, raw, shaper: DiscreteShaper, tolerance: float = LOCKSTEP_TOLERANCE):
        self.raw = np.asarray(raw, dtype=float)
        self.delays = np.asarray(shaper.delays)
        self.weights = np.asarray(shaper.weights)
        self.tolerance = tolerance
        self.used: List[float] = []
        self.next_index = 0
        self.held_over = 0
        self.unmatched = 0

    @property
    def pending(self) -> float:
        """Return the raw setpoint the source has published for the next tick."""
        return float(self.raw[min(self.next_index, self.raw.size - 1)])

    @property
    def done(self) -> bool:
        """Return True once the node has used every raw setpoint."""
        return self.next_index >= self.raw.size

    def _predict(self, value: float) -> float:
        """Output of the node's shaper at the next tick if that tick uses ``value``."""
        k = len(self.used)
        total = self.weights[0] * value
        for delay, weight in zip(self.delays[1:], self.weights[1:]):
            # Before the first tick the node rests at the first setpoint.
            total += weight * (self.used[k - delay] if k - delay >= 0 else self.raw[0])
        return float(total)

    def observe(self, output: float):
        """Return (setpoint the tick used, whether it was the pending one) for one output."""
        held = self.used[-1] if self.used else float(self.raw[0])
        pending = self.pending
        if abs(output - self._predict(pending)) <= self.tolerance:
            used, consumed = pending, True
        elif abs(output - self._predict(held)) <= self.tolerance:
            used, consumed = held, False
            self.held_over += 1
        else:
            # Neither: not this shaper (reported); assume the tick used what was sent.
            used, consumed = pending, True
            self.unmatched += 1
        self.used.append(used)
        if consumed:
            self.next_index += 1
        return used, consumed


def _run_graph(config: DemoConfig, schedule: Dict, modes: Sequence[Mode],
               discrete: DiscreteShaper, node_args: List[str], env: Dict[str, str]) -> Dict:
    """Start the node, drive it in lockstep, simulate both plants; return the recordings."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64MultiArray

    raw = schedule['raw']
    n = raw.size
    period = 1.0 / config.rate_hz
    raw_plant = ModalPlant(modes, period, float(raw[0]))
    shaped_plant = ModalPlant(modes, period, float(raw[0]))
    record = {name: [] for name in ('shaped', 'raw_position', 'raw_velocity',
                                    'shaped_position', 'shaped_velocity')}
    lockstep = Lockstep(raw, discrete)
    state = {'last_arrival': None, 'waiting': 0}
    moves = schedule['moves']
    progress = _Progress()

    node_process = _NodeProcess(node_args, env)
    context = rclpy.Context()
    try:
        rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']),
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('peis_demo', context=context)
        qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        publisher = node.create_publisher(Float64MultiArray, config.input_topic, qos)

        def send():
            publisher.publish(Float64MultiArray(data=[lockstep.pending]))

        def on_shaped(msg):
            if lockstep.done or len(msg.data) != 1:
                return
            output = float(msg.data[0])
            # One tick of the node = one sample period of both plants: the raw plant holds
            # the setpoint the tick used, the shaped plant the node's output for it.
            used, consumed = lockstep.observe(output)
            raw_plant.step(used)
            shaped_plant.step(output)
            record['shaped'].append(output)
            record['raw_position'].append(raw_plant.position)
            record['raw_velocity'].append(raw_plant.velocity)
            record['shaped_position'].append(shaped_plant.position)
            record['shaped_velocity'].append(shaped_plant.velocity)
            state['last_arrival'] = time.monotonic()
            state['waiting'] = 0 if consumed else state['waiting'] + 1
            # The next setpoint once this one is used; re-sent if it seems held up.
            if not lockstep.done and (consumed or state['waiting'] >= 5):
                send()

        node.create_subscription(Float64MultiArray, config.output_topic, on_shaped, qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        started = time.monotonic()
        last_prime = 0.0
        while not lockstep.done:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if not node_process.running():
                raise DemoError('the peis_shaper node exited (code '
                                f'{node_process.process.returncode}):\n{node_process.tail()}',
                                status=1)
            if not lockstep.used:
                if now - started > STARTUP_TIMEOUT_S:
                    raise DemoError(f'no shaped setpoint on {config.output_topic} within '
                                    f'{STARTUP_TIMEOUT_S:g} s; node output:\n'
                                    f'{node_process.tail()}', status=1)
                if now - last_prime >= PRIME_PERIOD_S:
                    send()
                    last_prime = now
                progress.update(f'[{PROG}] waiting for the peis_shaper node '
                                f'({now - started:.1f} s)', key='start')
                continue
            if now - state['last_arrival'] > STALL_TIMEOUT_S:
                raise DemoError(f'the node stopped publishing on {config.output_topic} after '
                                f'{len(lockstep.used)} samples', status=1)
            t = lockstep.next_index * period
            move = sum(1 for m in moves if m['start_s'] <= t)
            target = moves[max(move - 1, 0)]['to']
            phase = f'move {move}/{len(moves)} to {target:+.2f}' if move else 'holding'
            progress.update(
                f'[{PROG}] t = {t:5.2f} / {schedule["duration_s"]:.2f} s  {phase:<18} '
                f'|deflection| raw {np.max(np.abs(raw_plant.deflection)):.3f}  shaped '
                f'{np.max(np.abs(shaped_plant.deflection)):.3f}  '
                f'(sample {lockstep.next_index}/{n})', key=phase)
        progress.update(f'[{PROG}] done: {len(lockstep.used)} samples at {config.rate_hz:g} Hz',
                        key='done', force=True)
    finally:
        progress.done()
        node_process.stop()
        with contextlib.suppress(Exception):
            rclpy.try_shutdown(context=context)
    out = {name: np.array(values) for name, values in record.items()}
    out['raw'] = np.array(lockstep.used)
    out['held_over'] = lockstep.held_over
    out['unmatched'] = lockstep.unmatched
    return out


# --------------------------------------------------------------------------------------------
# Command line.

class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise DemoError(f'{message} (see {self.prog} --help)')


def _errors(text: str) -> List[float]:
    try:
        values = [float(part) for part in text.split(',') if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: frequency errors are numbers in %') from None
    if not values or any(not math.isfinite(v) or v <= -100.0 for v in values):
        raise argparse.ArgumentTypeError(f'{text!r}: frequency errors must be > -100 %')
    return values


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description='Run the peis_shaper node on a simulated flexible plant: a move sequence, '
                    'raw vs shaped, on modes at the design frequency and off it. Prints the '
                    'residual vibration per mode and writes a plot.',
        epilog='example: make demo ARGS="--shaper zvd --freq-errors -20 0 20"')
    parser.add_argument('--shaper', choices=DEMO_SHAPERS,
                        help="shaper (default: the config's, pei)")
    parser.add_argument('--humps', type=int, choices=(1, 2, 3),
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
                             'peis_ros.adapt_demo --help)')
    parser.add_argument('--config', default=DEFAULT_CONFIG,
                        help="the node's parameter file (default config/peis_shaper.yaml)")
    return parser


def _format_table(label, config, rows, errors, predicted, moves) -> str:
    lines = [
        f'Residual vibration after {moves} moves: {label} for zeta = {config.zeta:g}, '
        f'omega_n = {config.omega_n:.4g} rad/s ({config.omega_n / (2 * math.pi):.4g} Hz), '
        f'{config.rate_hz:g} Hz',
        '(oscillation amplitude about the final position once the command rests, in position '
        "units; predicted = the discrete design's V)",
        '  freq error   mode (Hz)   raw amplitude   shaped amplitude   shaped/raw   predicted',
    ]
    for error, row, prediction in zip(errors, rows, predicted):
        frequency = config.omega_n * (1.0 + error / 100.0) / (2.0 * math.pi)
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
    config = load_config(args.config, {'shaper': args.shaper, 'humps': args.humps,
                                       'vtol': args.vtol})
    try:
        train = make_shaper(config.shaper, zeta=config.zeta, omega_n=config.omega_n,
                            vtol=config.vtol, humps=config.humps, method=config.design)
        if config.shaper == 'none':
            discrete = DiscreteShaper.identity(1.0 / config.rate_hz)
        else:
            discrete = discretize(train, 1.0 / config.rate_hz, config.discretization)
    except ValueError as error:
        raise DemoError(str(error)) from None
    label = shaper_label(train) if config.shaper != 'none' else 'no shaping'
    duration = SHORT_DURATION_S if args.short else (args.duration or DEFAULT_DURATION_S)
    schedule = build_schedule(duration, config.rate_hz, discrete.duration, args.short)
    modes = [Mode(config.omega_n * (1.0 + e / 100.0), config.zeta) for e in errors]
    predicted = [float(residual_vibration(discrete, config.zeta, mode.omega_n))
                 for mode in modes]

    taps = f'{len(discrete)} tap' + ('s' if len(discrete) != 1 else '')
    print(f'[{PROG}] {label} ({taps}, {discrete.duration:.3f} s) for a '
          f'{config.omega_n / (2 * math.pi):.4g} Hz mode (zeta = {config.zeta:g}); plant modes '
          f'at {", ".join(f"{e:+g} %" for e in errors)}; {len(schedule["moves"])} moves over '
          f'{schedule["duration_s"]:.1f} s', file=sys.stderr)
    with _domain_id() as domain_id, tempfile.TemporaryDirectory(prefix='peis_demo_') as tmp:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
        node_args = [sys.executable, '-m', 'peis_ros.shaper_node', '--ros-args',
                     '--params-file', os.path.abspath(args.config)]
        if config.shaper != 'none':
            # The chosen shaper as peis_design writes it for the node: the later file wins.
            overrides = os.path.join(tmp, 'design.yaml')
            with open(overrides, 'w') as stream:
                stream.write(format_yaml(report(
                    train, shaper=config.shaper, zeta=config.zeta, omega_n=config.omega_n,
                    vtol=config.vtol, humps=config.humps, method=config.design)))
            node_args += ['--params-file', overrides]
        else:
            node_args += ['-p', 'shaper:=none']
        node_args += ['-p', 'publish_when_settled:=true']
        record = _run_graph(config, schedule, modes, discrete, node_args, env)

    # The raw setpoints as the node's ticks sampled them (see Lockstep) and its outputs.
    raw, shaped = record['raw'], record['shaped']
    expected = shape_signal(discrete, raw, 1.0 / config.rate_hz, initial=raw[0])
    deviation = float(np.max(np.abs(np.asarray(expected).ravel() - shaped)))
    rows = residual_table(modes, raw, shaped, (record['raw_position'], record['raw_velocity']),
                          (record['shaped_position'], record['shaped_velocity']))
    print(_format_table(label, config, rows, errors, predicted, len(schedule['moves'])))
    verdict = 'equal' if deviation <= LOCKSTEP_TOLERANCE else 'NOT EQUAL'
    print(f'node output vs core shape_signal of the raw setpoints its ticks used: max '
          f'|difference| = {deviation:.2e} ({verdict}); {record["held_over"]} of {raw.size} '
          f'ticks held the previous setpoint (it arrived after the tick), '
          f'{record["unmatched"]} unmatched')
    if not args.no_plot:
        from peis_ros import plotting
        t = np.arange(raw.size) / config.rate_hz
        cases = [(f'mode at {config.omega_n * (1 + e / 100) / (2 * math.pi):.3g} Hz '
                  f'(frequency error {e:+g} %): residual {100 * row["ratio"]:.2f} % of raw',
                  record['raw_position'][:, m] - raw, record['shaped_position'][:, m] - shaped)
                 for m, (e, row) in enumerate(zip(errors, rows))]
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
        # The adaptive demo (identifier retuning the shaper live): peis_ros/adapt_demo.py.
        from peis_ros import adapt_demo
        return adapt_demo.main([a for a in arguments if a != '--adapt'])
    try:
        return run(argv)
    except DemoError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return error.status
    except KeyboardInterrupt:
        print(f'\n{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
