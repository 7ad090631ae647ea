"""
A crane that hoists while it travels, simulated in MuJoCo: residual sway, fixed vs scheduled.

The model, the moves and the simulation are peis_ros/demo/crane.py's (``make demo
ARGS="--crane"`` runs its short table): a trolley of 20 kg on a slide joint with a stiff
position servo, a 5 kg point load on a rigid massless rope of length L (a hinge for the sway,
a slide joint with a stiff servo for the hoist), no damping, RK4 at 1 ms, headless.

Two scenarios. Travelling: the trolley moves 3 m (trapezoidal velocity, 1 m/s^2 and 1 m/s:
4 s) while the hoist shortens the rope from 2.0 m to 0.5 m over the same 4 s (a smoothstep).
Between: the 3 m move at 2.0 m, the hoist to 0.5 m while the trolley stands, the move back at
0.5 m. The trolley's setpoint is shaped at 1 kHz (PEI-IS2, zeta 0, or ``--shaper``) by the
streaming core, on its position command (a position channel) or its velocity command then
integrated (a velocity channel):

* unshaped; fixed shapers tuned for the start (2.0 m), mean (1.25 m) and end (0.5 m) length;
* scheduled from the measured rope length (the node's ``schedules: [rope]``): sqrt(g / L) of
  the hoist joint's position at 20 Hz with a 5 mm dead band, each increment shaped by the
  shaper in force when it arrived;
* scheduled from the hoist's plan: each update's shaper re-spaced in accumulated phase for
  the frequency the planned rope motion gives over its span, and weighted for the
  variable-length pendulum (:func:`peis_ros.core.schedule.phase_spaced`); with its parts off
  (``--ablation``: phase spacing alone, no L'' in the frequency, no amplitude weights) to
  measure what the pendulum's ``2 L' theta'`` term contributes, and a linear extrapolation
  of the measured length by its measured rate (what a node could predict without the plan).

The script checks that every scheduled output equals
:func:`peis_ros.core.schedule.shape_scheduled` of the same changes to 1e-9. Residual sway:
the largest horizontal offset of the load from the trolley (m, L sin theta) once the
trolley's shaped setpoint has arrived, over the following 10 s. First the measured pendulum
frequencies at fixed lengths (free swing, zero crossings) against sqrt(g/L).

Run: ``python bench/crane_schedule.py [--shaper zv] [--ablation]`` (needs ``mujoco``).
"""

import argparse
import math
import sys

import mujoco
import numpy as np
from peis_ros.core.discrete import discretize
from peis_ros.core.schedule import PENDULUM_AMPLITUDE_POWER, pendulum_frequency, phase_spaced
from peis_ros.core.streaming import StreamingShaper
from peis_ros.demo import crane
from peis_ros.demo.crane import Case, GRAVITY, L_END, L_START, TIMESTEP_S

RESIDUAL_WINDOW_S = crane.RESIDUAL_WINDOW_S


def extrapolated_case(case: Case, duration_s: float, shaper: str, scenario: str):
    """
    Simulate the schedule that extrapolates the measured L by its measured rate.

    At each update (20 Hz): the rate is the change of the measured length since the last
    update over its time; the shaper is phase-spaced and weighted for sqrt(g / (L + rate
    tau)) (L clamped to 0.3 m and above). What a node could do without the hoist's plan.
    """
    # crane.simulate runs the plan-based schedule; this one needs the measurement's rate, so
    # the loop is repeated here with its own update.
    base = crane.SHAPERS[shaper]
    steps = int(round(duration_s / TIMESTEP_S))
    t = np.arange(steps) * TIMESTEP_S
    velocity, lengths = crane.profile(scenario, t)
    command = velocity if case.channel == 'velocity' else np.cumsum(velocity) * TIMESTEP_S
    model, data = crane.new_sim(L_START)
    hoist, sway = model.joint('hoist').qposadr[0], model.joint('sway').qposadr[0]
    first = discretize(base(math.sqrt(GRAVITY / L_START)), TIMESTEP_S)
    streaming = StreamingShaper(first, TIMESTEP_S, initial=0.0)
    changes, previous, next_update = [(0, first)], (0.0, L_START), 0.0
    shaped, setpoints, offset = np.empty(steps), np.empty(steps), np.empty(steps)
    travelled = 0.0
    for k in range(steps):
        if t[k] >= next_update - 1e-12:
            next_update += 1.0 / crane.SCHEDULE_RATE_HZ
            length = float(data.qpos[hoist])
            rate = 0.0 if k == 0 else (length - previous[1]) / (t[k] - previous[0])
            if k == 0 or abs(rate) > 1e-3 or abs(length - previous[1]) > crane.DEAD_BAND_M:
                omega_now = pendulum_frequency(length, gravity=GRAVITY)

                def omega(tau, length=length, rate=rate):
                    return pendulum_frequency(np.maximum(length + rate * np.asarray(tau), 0.3),
                                              gravity=GRAVITY)

                new = discretize(phase_spaced(base(omega_now), omega_now, omega,
                                              PENDULUM_AMPLITUDE_POWER[case.channel]),
                                 TIMESTEP_S)
                streaming.set_shaper(new)
                changes.append((k, new))
            previous = (float(t[k]), length)
        shaped[k] = streaming.step(float(command[k]))
        if case.channel == 'position':
            setpoints[k] = shaped[k]
        else:
            travelled += shaped[k] * TIMESTEP_S
            setpoints[k] = travelled
        data.ctrl[:] = [setpoints[k], lengths[k]]
        mujoco.mj_step(model, data)
        offset[k] = data.qpos[hoist] * math.sin(data.qpos[sway])
    arrived = int(np.nonzero(np.abs(setpoints - setpoints[-1]) > 1e-9)[0][-1]) + 1
    window = offset[arrived:arrived + int(round(RESIDUAL_WINDOW_S / TIMESTEP_S))]
    return crane.CaseResult(case, float(np.max(np.abs(window))), arrived * TIMESTEP_S,
                            len(changes) - 1, changes, command, shaped, {})


def cases(ablation: bool):
    """Return the cases of the table (both channels; the ablation's with ``ablation``)."""
    mean = (L_START + L_END) / 2
    rows = [Case('unshaped'),
            Case(f'fixed, tuned for L = {L_START:g} m (start)', L_START),
            Case(f'fixed, tuned for L = {mean:g} m (mean)', mean),
            Case(f'fixed, tuned for L = {L_END:g} m (end)', L_END)]
    for channel in ('position', 'velocity'):
        rows += [Case(f'scheduled {channel}, measured L, 20 Hz', schedule='measured',
                      channel=channel),
                 Case(f'scheduled {channel}, hoist plan, phase-spaced', schedule='planned',
                      channel=channel)]
        if ablation:
            rows += [Case(f'  {channel}: extrapolated by measured rate', schedule='rate',
                          channel=channel),
                     Case(f'  {channel}: phase only (sqrt(g/L), no weights)',
                          schedule='planned', channel=channel, weighted=False,
                          apparent=False),
                     Case(f"  {channel}: phase + weights, no L''", schedule='planned',
                          channel=channel, apparent=False),
                     Case(f"  {channel}: phase + L'', no weights", schedule='planned',
                          channel=channel, weighted=False)]
    return rows


def main(argv=None) -> int:
    """Print the measured modes and the residual sway tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--shaper', choices=tuple(crane.SHAPERS), default='pei2',
                        help='the shaper of the shaped cases, zeta 0 (default pei2)')
    parser.add_argument('--ablation', action='store_true',
                        help="the planned schedule with its parts off, and the measured rate's "
                             'extrapolation (travelling only)')
    parser.add_argument('--plot', metavar='OUT.png', help='plot length, tuned frequency, sway')
    args = parser.parse_args(argv)
    print(f'MuJoCo {mujoco.__version__}, integrator RK4, timestep {TIMESTEP_S * 1e3:g} ms')
    print('Measured sway frequency (free swing, 20 s) vs sqrt(g / L):')
    for length in (2.0, 1.25, 0.5):
        measured = crane.measured_frequency(length)
        theory = math.sqrt(GRAVITY / length)
        print(f'  L = {length:4.2f} m: {measured:.5f} rad/s, sqrt(g/L) = {theory:.5f} rad/s '
              f'({(measured / theory - 1) * 100:+.3f} %)')
    t = np.arange(0.0, 4.0, TIMESTEP_S)
    _, accel = crane.hoist_plan('travelling', t)
    lengths = crane.hoist_plan('travelling', t)[0]
    rates = np.gradient(lengths, TIMESTEP_S)
    # theta'' + 2 (L'/L) theta' + (g/L) theta = -a/L: the 2 L' theta' term is a damping
    # ratio L' / (L omega), negative while the rope shortens.
    zeta = rates / (lengths * np.sqrt(GRAVITY / lengths))
    shift = pendulum_frequency(lengths, accel, GRAVITY) / np.sqrt(GRAVITY / lengths) - 1
    print(f"The hoist's 2 L' theta' term as a damping ratio L' / (L omega): down to "
          f"{zeta.min():.3f}; L'' shifts sqrt((g - L'') / L) from sqrt(g / L) by "
          f'{shift.min() * 100:+.2f} % .. {shift.max() * 100:+.2f} %')
    span_s = discretize(crane.SHAPERS[args.shaper](math.sqrt(GRAVITY / L_START)),
                        TIMESTEP_S).duration + 0.01
    scenarios = [
        ('travelling', 4.0 + span_s + RESIDUAL_WINDOW_S + 1.0, cases(args.ablation),
         f'Trolley {crane.MOVE_M:g} m (trapezoid 1 m/s^2, 1 m/s, 4 s) while the rope goes '
         f'{L_START:g} -> {L_END:g} m (smoothstep over the same 4 s)'),
        ('between', 18.0 + span_s + RESIDUAL_WINDOW_S + 1.0, cases(False),
         f'Trolley {crane.MOVE_M:g} m at L = {L_START:g} m, hoist to {L_END:g} m standing '
         f'(9-13 s), {crane.MOVE_M:g} m back at {L_END:g} m (from 14 s)')]
    traces = {}
    for scenario, duration, rows, title in scenarios:
        results = []
        for case in rows:
            if case.schedule == 'rate':
                result = extrapolated_case(case, duration, args.shaper, scenario)
            else:
                result = crane.simulate(case, duration, args.shaper, scenario)
            if case.schedule:
                worst = crane.check_against_core(result)
                assert worst <= 1e-9, f'the scheduled shaping differs from the core by {worst:g}'
            traces[scenario, case] = result
            results.append(result)
        print(f'\n{title}; {args.shaper}, zeta 0, 1 kHz; residual: max |L sin(theta)| over '
              f'{RESIDUAL_WINDOW_S:g} s after the setpoint arrives.')
        print(crane.format_table(results))
    if args.plot:
        shown = [r for (scenario, case), r in traces.items() if scenario == 'travelling'
                 and not case.label.startswith(' ') and (case.channel == 'velocity')
                 and case.tuned_length in (None, (L_START + L_END) / 2)]
        from peis_ros.tools import plotting
        figure = crane.crane_figure(shown, f'hoisting while travelling ({args.shaper}, '
                                           'velocity channel, MuJoCo)')
        print(f'wrote {plotting.save(figure, args.plot)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
