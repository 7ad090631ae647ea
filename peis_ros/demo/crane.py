"""
``make demo ARGS="--crane"``: a crane that hoists while it travels, in MuJoCo; fixed vs scheduled.

The model (:data:`MODEL`, MJCF): a trolley of 20 kg on a slide joint along x, driven by a stiff
position servo (kp 4e5 N/m, kv 4e3 N s/m: its own mode near 130 rad/s, far above the sway);
below it a hinge about y (the sway angle), and below that a slide joint along the rope (the
rope length L) driven by a stiff position servo (the hoist), carrying a 5 kg load, a sphere of
2 cm radius (a point mass for the pendulum: sqrt(g / L) to 1e-4). The rope is a rigid massless
link of length L: no rope stretch, no drag. No damping on the sway hinge. Integrator RK4,
timestep 1 ms. Headless (no rendering).

The move: the trolley travels 3 m (trapezoidal velocity, 1 m/s^2 and 1 m/s: 4 s) while the
hoist shortens the rope from 2.0 m to 0.5 m over the same 4 s (a smoothstep). The trolley's
setpoint is shaped at 1 kHz (PEI-IS2, zeta 0) by the streaming core, the node's code:

* unshaped;
* fixed shapers tuned for the start length (2.0 m), the mean length (1.25 m), the end length;
* scheduled from the measured rope length: sqrt(g / L) of the hoist joint's position at
  20 Hz with a 5 mm dead band, each increment shaped by the shaper in force when it arrived
  (the node with ``schedules: [rope]``, law ``pendulum``);
* scheduled from the hoist's plan: the shaper of each update has its impulses re-spaced in
  accumulated phase and weighted (:func:`peis_ros.core.schedule.phase_spaced`) for the
  frequency ``sqrt((g - L'') / L)`` the rope's planned motion gives over the shaper's span.

The shaped channel is the trolley's velocity (integrated into its position setpoint: a
``cmd_vel`` channel, as config/crane_twist_stamped.yaml) unless ``channel='position'``.
Residual sway: the largest horizontal offset of the load from the trolley (m, L sin theta)
once the trolley's shaped setpoint has arrived, over the following 10 s (5 s with --short).
bench/crane_schedule.py measures more (another scenario, shapers, ablations) with this model.
"""

import argparse
import math
import os
import sys
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from peis_ros.core.discrete import DiscreteShaper, discretize
from peis_ros.core.schedule import PENDULUM_AMPLITUDE_POWER, pendulum_frequency, phase_spaced
from peis_ros.core.schedule import Schedule, shape_scheduled
from peis_ros.core.shapers import make_shaper, pei, zvd
from peis_ros.core.streaming import StreamingShaper

__all__ = ['main', 'MODEL', 'GRAVITY', 'TIMESTEP_S', 'Case', 'CaseResult', 'CraneError',
           'simulate', 'run_case', 'ShaperUpdate', 'measured_frequency',
           'zero_crossing_frequency', 'profile', 'hoist_plan',
           'standard_cases', 'format_table', 'load_mujoco', 'SHAPERS', 'L_START', 'L_END']

PROG = 'peis_demo --crane'
DEFAULT_OUTPUT = os.path.join('out', 'demo_crane.png')
GRAVITY = 9.81
TIMESTEP_S = 1e-3
MODEL = f"""
<mujoco model="hoisting crane">
  <option timestep="{TIMESTEP_S}" integrator="RK4" gravity="0 0 -{GRAVITY}"/>
  <worldbody>
    <body name="trolley" pos="0 0 3">
      <joint name="travel" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.2 0.1 0.05" mass="20"/>
      <body name="swing">
        <joint name="sway" type="hinge" axis="0 1 0"/>
        <geom type="sphere" size="0.01" mass="1e-4"/>
        <body name="load">
          <joint name="hoist" type="slide" axis="0 0 -1"/>
          <geom type="sphere" size="0.02" mass="5"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="travel_servo" joint="travel" kp="4e5" kv="4e3"/>
    <position name="hoist_servo" joint="hoist" kp="4e5" kv="4e3"/>
  </actuator>
</mujoco>
"""
MOVE_M, ACCEL, VMAX = 3.0, 1.0, 1.0
L_START, L_END = 2.0, 0.5
# The hoist's smoothstep lasts as long as the trolley's move; 'between' starts it at 9 s.
HOIST_S = 4.0
BETWEEN_HOIST_START_S, BETWEEN_BACK_START_S = 9.0, 14.0
RESIDUAL_WINDOW_S, SHORT_RESIDUAL_WINDOW_S = 10.0, 5.0
SCHEDULE_RATE_HZ, DEAD_BAND_M = 20.0, 0.005
# The shaper of every shaped case, zeta 0, for a frequency in rad/s.
SHAPERS: Dict[str, Callable] = {
    'pei2': lambda omega: pei(2, zeta=0.0, omega_n=omega),
    'zvd': lambda omega: zvd(zeta=0.0, omega_n=omega),
    'zv': lambda omega: make_shaper('zv', zeta=0.0, omega_n=omega)}


class CraneError(RuntimeError):
    """The crane simulation cannot run (mujoco missing); the message says what to do."""


def load_mujoco():
    """Return the ``mujoco`` module; raise CraneError with one line if it is not installed."""
    try:
        import mujoco
    except ImportError:
        raise CraneError('the crane simulation needs MuJoCo: pip install mujoco (it is in '
                         'requirements.txt)') from None
    return mujoco


class Case(NamedTuple):
    """
    One way of shaping the trolley's command.

    ``tuned_length`` (m): a fixed shaper for that length (None with ``schedule``: the
    shaper starts at L_START). ``schedule``: '' (fixed or unshaped), 'measured' (sqrt(g / L)
    of the measured rope length) or 'planned' (phase-spaced on the hoist's plan).
    ``weighted`` and ``apparent``: the planned schedule's amplitude weights and the L'' of
    its frequency sqrt((g - L'') / L) (both on for the full correction; off to measure what
    each contributes).
    """

    label: str
    tuned_length: Optional[float] = None
    schedule: str = ''
    channel: str = 'velocity'
    weighted: bool = True
    apparent: bool = True


class CaseResult(NamedTuple):
    """What one simulated case measured (residual in m), and its traces."""

    case: Case
    residual_m: float
    arrived_s: float
    updates: int
    changes: List[Tuple[int, DiscreteShaper]]
    command: np.ndarray
    shaped: np.ndarray
    trace: Dict[str, np.ndarray]


def trapezoid(t: np.ndarray) -> Tuple[np.ndarray, float]:
    """
    Return the move's velocity (m/s) at times ``t`` (s), and its duration (s).

    Trapezoidal: ACCEL up to VMAX, cruise, ACCEL down; its samples sum to MOVE_M / Ts.
    """
    ramp = VMAX / ACCEL
    cruise = (MOVE_M - VMAX * ramp) / VMAX
    total = 2 * ramp + cruise

    def speed(times):
        mid = times + 0.5 * TIMESTEP_S  # the velocity over each step: its position is the sum
        return np.clip(np.minimum(ACCEL * mid, ACCEL * (total - mid)), 0.0, VMAX)

    # Scaled so that the samples of the whole move sum to MOVE_M exactly.
    whole = speed(np.arange(int(round(total / TIMESTEP_S))) * TIMESTEP_S)
    return speed(np.asarray(t, dtype=np.float64)) * (MOVE_M / (whole.sum() * TIMESTEP_S)), total


def hoist_plan(scenario: str, t) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the planned rope length L (m) and its acceleration L'' (m/s^2) at times ``t``.

    A smoothstep L_START -> L_END over HOIST_S: from 0 s ('travelling') or from 9 s
    ('between', the trolley standing).
    """
    start = 0.0 if scenario == 'travelling' else BETWEEN_HOIST_START_S
    s = np.clip((np.asarray(t, dtype=np.float64) - start) / HOIST_S, 0.0, 1.0)
    change = L_END - L_START
    inside = (s > 0.0) & (s < 1.0)
    return (L_START + change * s * s * (3 - 2 * s),
            np.where(inside, change * (6 - 12 * s) / HOIST_S ** 2, 0.0))


def profile(scenario: str, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the trolley velocity (m/s) and rope length (m) commands of ``scenario`` at ``t``.

    'travelling': the 3 m move while the rope goes 2.0 -> 0.5 m; 'between': the 3 m move at
    2.0 m, the hoist to 0.5 m while the trolley stands (9 to 13 s: after every shaped move
    has ended), the move back at 0.5 m (from 14 s).
    """
    velocity, _ = trapezoid(t)
    if scenario == 'between':
        velocity = velocity - trapezoid(t - BETWEEN_BACK_START_S)[0]
    return velocity, hoist_plan(scenario, t)[0]


def new_sim(length_m: float):
    """Return (model, data) at rest with the rope at ``length_m``, servos holding."""
    mujoco = load_mujoco()
    model = mujoco.MjModel.from_xml_string(MODEL)
    data = mujoco.MjData(model)
    data.qpos[model.joint('hoist').qposadr[0]] = length_m
    data.ctrl[:] = [0.0, length_m]
    mujoco.mj_forward(model, data)
    return model, data


def measured_frequency(length_m: float, seconds: float = 20.0) -> float:
    """Return the sway frequency (rad/s) of a free swing at ``length_m`` (zero crossings)."""
    mujoco = load_mujoco()
    model, data = new_sim(length_m)
    sway = model.joint('sway').qposadr[0]
    data.qpos[sway] = 0.01
    angles = np.empty(int(seconds / TIMESTEP_S))
    for k in range(angles.size):
        mujoco.mj_step(model, data)
        angles[k] = data.qpos[sway]
    return zero_crossing_frequency(angles, TIMESTEP_S)


def zero_crossing_frequency(samples: np.ndarray, timestep_s: float) -> float:
    """
    Return the frequency (rad/s) of a free oscillation sampled every ``timestep_s`` (s).

    From its upward zero crossings, their times refined by linear interpolation between the
    two samples around each; needs at least two crossings.
    """
    up = np.nonzero((samples[:-1] < 0) & (samples[1:] >= 0))[0]
    if up.size < 2:
        raise CraneError(f'{up.size} upward zero crossings: too few to measure a frequency')
    times = (up + samples[up] / (samples[up] - samples[up + 1])) * timestep_s
    return 2 * math.pi * (len(times) - 1) / (times[-1] - times[0])


def _planned_shaper(base: Callable, scenario: str, now_s: float, case: Case):
    """Return (train, omega(0)): the shaper phase-spaced on the hoist's plan from ``now_s``."""
    def omega(tau):
        length, accel = hoist_plan(scenario, now_s + np.asarray(tau))
        return pendulum_frequency(length, accel if case.apparent else 0.0, GRAVITY)

    omega_now = float(omega(np.zeros(1))[0])
    power = PENDULUM_AMPLITUDE_POWER[case.channel] if case.weighted else 0.0
    return phase_spaced(base(omega_now), omega_now, omega, power), omega_now


# A schedule's update, run before every step: (step k, its time s, the measured hoist length
# m) -> the shaper from this step on, or None to keep the one in force.
ShaperUpdate = Callable[[int, float, float], Optional[DiscreteShaper]]


def run_case(case: Case, duration_s: float, scenario: str, first: DiscreteShaper,
             update: ShaperUpdate, residual_window_s: float = RESIDUAL_WINDOW_S) -> CaseResult:
    """
    Drive the crane through ``scenario`` for ``duration_s`` with ``case``'s shaped command.

    The command is shaped by ``first``, then by each shaper ``update`` returns (bumpless
    swaps); the trolley's servo follows the shaped setpoint (a velocity command integrated),
    the hoist its profile. Returns the residual sway of the load over ``residual_window_s``
    after the setpoint has arrived, and the trace (``t``, ``length``, ``offset``).
    """
    mujoco = load_mujoco()
    steps = int(round(duration_s / TIMESTEP_S))
    t = np.arange(steps) * TIMESTEP_S
    velocity, lengths = profile(scenario, t)
    command = velocity if case.channel == 'velocity' else np.cumsum(velocity) * TIMESTEP_S
    model, data = new_sim(L_START)
    hoist, sway = model.joint('hoist').qposadr[0], model.joint('sway').qposadr[0]
    streaming = StreamingShaper(first, TIMESTEP_S, initial=0.0)
    changes = [(0, first)]
    shaped, setpoints, offset = np.empty(steps), np.empty(steps), np.empty(steps)
    travelled = 0.0
    for k in range(steps):
        new = update(k, float(t[k]), float(data.qpos[hoist]))
        if new is not None:
            streaming.set_shaper(new)
            changes.append((k, new))
        shaped[k] = streaming.step(float(command[k]))
        if case.channel == 'position':
            setpoints[k] = shaped[k]
        else:  # a velocity channel: the trolley's position setpoint is its integral
            travelled += shaped[k] * TIMESTEP_S
            setpoints[k] = travelled
        data.ctrl[:] = [setpoints[k], lengths[k]]
        mujoco.mj_step(model, data)
        offset[k] = data.qpos[hoist] * math.sin(data.qpos[sway])
    arrived = int(np.nonzero(np.abs(setpoints - setpoints[-1]) > 1e-9)[0][-1]) + 1
    window = offset[arrived:arrived + int(round(residual_window_s / TIMESTEP_S))]
    trace = {'t': t, 'length': lengths, 'offset': offset}
    return CaseResult(case, float(np.max(np.abs(window))), arrived * TIMESTEP_S,
                      len(changes) - 1, changes, command, shaped, trace)


def simulate(case: Case, duration_s: float, shaper: str = 'pei2',
             scenario: str = 'travelling', rate_hz: float = SCHEDULE_RATE_HZ,
             dead_band_m: float = DEAD_BAND_M,
             residual_window_s: float = RESIDUAL_WINDOW_S) -> CaseResult:
    """Simulate one case of ``scenario`` for ``duration_s``; return what it measured."""
    base = SHAPERS[shaper]
    tuned = math.nan
    if case.tuned_length is None and not case.schedule:
        first = DiscreteShaper.identity(TIMESTEP_S)
    else:
        tuned = math.sqrt(GRAVITY / (case.tuned_length or L_START))
        first = discretize(base(tuned), TIMESTEP_S)
    schedule = Schedule('pendulum', gravity=GRAVITY)
    omegas = np.empty(int(round(duration_s / TIMESTEP_S)))
    applied, next_update, span_s = L_START, 0.0, first.duration

    def update(k: int, t_s: float, measured: float) -> Optional[DiscreteShaper]:
        nonlocal tuned, applied, next_update
        new = None
        if case.schedule and t_s >= next_update - 1e-12:
            next_update += 1.0 / rate_hz
            if case.schedule == 'measured':
                if abs(measured - applied) > dead_band_m:
                    tuned = schedule.evaluate(measured).omega_n
                    new, applied = discretize(base(tuned), TIMESTEP_S), measured
            else:
                # Redesign while the plan moves within the coming span (and once after).
                ahead = hoist_plan(scenario, np.array([t_s, t_s + span_s]))[0]
                if abs(ahead[1] - ahead[0]) > 1e-12 or abs(ahead[0] - applied) > 1e-12:
                    train, tuned = _planned_shaper(base, scenario, t_s, case)
                    new, applied = discretize(train, TIMESTEP_S), float(ahead[0])
        omegas[k] = tuned
        return new

    result = run_case(case, duration_s, scenario, first, update, residual_window_s)
    result.trace['omega'] = omegas
    return result


def standard_cases(channel: str = 'velocity') -> List[Case]:
    """Return the demo's cases: unshaped, fixed for start / mean / end, both schedules."""
    mean = (L_START + L_END) / 2
    return [Case('unshaped', channel=channel),
            Case(f'fixed, tuned for L = {L_START:g} m (start)', L_START, channel=channel),
            Case(f'fixed, tuned for L = {mean:g} m (mean)', mean, channel=channel),
            Case(f'fixed, tuned for L = {L_END:g} m (end)', L_END, channel=channel),
            Case(f'scheduled: sqrt(g/L) of measured L, {SCHEDULE_RATE_HZ:g} Hz',
                 schedule='measured', channel=channel),
            Case('scheduled: phase-spaced on the hoist plan', schedule='planned',
                 channel=channel)]


def check_against_core(result: CaseResult) -> float:
    """Return max |simulated shaping - core shape_scheduled of the same changes|."""
    reference = shape_scheduled(result.changes, result.command, TIMESTEP_S, initial=0.0)
    return float(np.max(np.abs(reference - result.shaped)))


def format_table(results: Sequence[CaseResult]) -> str:
    """Return the Markdown table of the results; % of the best of the fixed cases."""
    fixed = [r.residual_m for r in results if r.case.tuned_length and not r.case.schedule]
    best = min(fixed) if fixed else math.nan
    width = max(40, max(len(r.case.label) for r in results))
    lines = [f'| {"case":<{width}} | residual sway | % of best fixed | arrives | updates |',
             f'| {"-" * width} | ------------: | --------------: | ------: | ------: |']
    for r in results:
        lines.append(f'| {r.case.label:<{width}} | {r.residual_m * 1e3:10.2f} mm | '
                     f'{r.residual_m / best * 100:13.1f} % | {r.arrived_s:5.2f} s | '
                     f'{r.updates:7d} |')
    return '\n'.join(lines)


def _envelope(values: np.ndarray, samples: int) -> np.ndarray:
    """Return max |values| over the trailing ``samples`` (the start: over what there is)."""
    padded = np.concatenate((np.zeros(samples - 1), np.abs(values)))
    return np.lib.stride_tricks.sliding_window_view(padded, samples).max(axis=1)


def crane_figure(results: Sequence[CaseResult], title: str):
    """Return the figure: rope length, tuned frequency, sway and its envelope (log) per case."""
    from peis_ros.tools import plotting
    figure = plotting.new_figure(9.0, 10.0)
    axes = figure.subplots(4, 1, sharex=True)
    base = results[0].trace
    axes[0].plot(base['t'], base['length'], 'k')
    axes[0].set_ylabel('rope length, m')
    axes[0].set_title(title)
    axes[1].plot(base['t'], np.sqrt(GRAVITY / base['length']), 'k:', label='sqrt(g / L)')
    colours = iter(('C1', 'C3', 'C0', 'C2', 'C4', 'C5', 'C6', 'C8'))
    # The envelope over one swing at the end length: what is left after each move.
    samples = int(round(2 * math.pi / math.sqrt(GRAVITY / L_END) / TIMESTEP_S))
    for result in results:
        trace, label = result.trace, result.case.label
        unshaped = result.case.tuned_length is None and not result.case.schedule
        colour = 'C7' if unshaped else next(colours)
        if not unshaped:
            axes[1].plot(trace['t'], trace['omega'], colour, label=label)
        axes[2].plot(trace['t'], trace['offset'] * 1e3, colour, label=label,
                     lw=0.8 if unshaped else 1.2, zorder=0 if unshaped else 1)
        axes[3].semilogy(trace['t'], np.maximum(_envelope(trace['offset'], samples) * 1e3,
                                                0.1), colour, label=label)
    axes[1].set_ylabel('tuned omega_n, rad/s')
    axes[2].set_ylabel('sway L sin(theta), mm')
    axes[3].set_ylabel('sway envelope, mm')
    axes[3].set_ylim(0.1, None)
    axes[3].set_xlabel('time, s')
    axes[1].legend(loc='lower right', fontsize=7)
    axes[3].legend(loc='lower left', fontsize=7)
    return figure


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description='A crane hoisting 2.0 -> 0.5 m while its trolley travels 3 m, '
                               'in MuJoCo: residual sway unshaped, fixed, scheduled.')
    parser.add_argument('--short', action='store_true',
                        help=f'CI mode: residual over {SHORT_RESIDUAL_WINDOW_S:g} s, not '
                             f'{RESIDUAL_WINDOW_S:g} s')
    parser.add_argument('--channel', choices=('velocity', 'position'), default='velocity',
                        help="the trolley's shaped command (default velocity, as cmd_vel)")
    parser.add_argument('--output', default=DEFAULT_OUTPUT, metavar='FILE.png',
                        help=f'plot (default {DEFAULT_OUTPUT})')
    parser.add_argument('--no-plot', action='store_true', help='do not write the plot')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the crane demo; print the table; write the plot. 1 with one line if it cannot."""
    args = _parser().parse_args(argv)
    try:
        mujoco = load_mujoco()
    except CraneError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 1
    window = SHORT_RESIDUAL_WINDOW_S if args.short else RESIDUAL_WINDOW_S
    span_s = discretize(SHAPERS['pei2'](math.sqrt(GRAVITY / L_START)), TIMESTEP_S).duration
    duration = MOVE_M / VMAX + VMAX / ACCEL + span_s + window + 0.5
    cases = standard_cases(args.channel)
    print(f'[{PROG}] MuJoCo {mujoco.__version__}, RK4 at {TIMESTEP_S * 1e3:g} ms: trolley '
          f'{MOVE_M:g} m in 4 s while the rope goes {L_START:g} -> {L_END:g} m; PEI-IS2 '
          f'(zeta 0) on the {args.channel} command at 1 kHz; {len(cases)} cases of '
          f'{duration:.1f} s', file=sys.stderr)
    results = []
    for number, case in enumerate(cases, 1):
        print(f'[{PROG}] case {number}/{len(cases)}: {case.label}', file=sys.stderr, flush=True)
        results.append(simulate(case, duration, residual_window_s=window))
        if case.schedule:
            worst = check_against_core(results[-1])
            if worst > 1e-9:
                print(f'{PROG}: error: the scheduled shaping differs from the core '
                      f'shape_scheduled by {worst:g}', file=sys.stderr)
                return 1
    print(f'Residual sway (max |L sin theta| over {window:g} s after the shaped setpoint '
          f'arrives), PEI-IS2 on the {args.channel} command:')
    print(format_table(results))
    if not args.no_plot:
        from peis_ros.tools import plotting
        figure = crane_figure(results, f'hoisting while travelling: PEI-IS2 on the '
                                       f'{args.channel} command, MuJoCo')
        print(f'wrote {plotting.save(figure, args.output, make_dirs=True)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
