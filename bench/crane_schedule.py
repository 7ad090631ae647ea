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
  of the measured length by its measured rate (what a node could predict without the plan);
* "node: rope.plan_topic": the node's schedule code itself (peis_ros.node.schedules'
  ``Schedules.update`` on a stand-in node, no ROS graph) fed the measured length at every
  step and the hoist's plan as its JTC gets it (a JointTrajectory of 2 points with
  velocities: the cubic Hermite the JTC runs is the smoothstep), ``plan_weights`` the
  channel's, 20 Hz, 5 mm dead band.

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
    base = crane.SHAPERS[shaper]
    first = discretize(base(math.sqrt(GRAVITY / L_START)), TIMESTEP_S)
    previous, next_update = (0.0, L_START), 0.0

    def update(k, t_s, length):
        nonlocal previous, next_update
        if t_s < next_update - 1e-12:
            return None
        next_update += 1.0 / crane.SCHEDULE_RATE_HZ
        rate = 0.0 if k == 0 else (length - previous[1]) / (t_s - previous[0])
        new = None
        if k == 0 or abs(rate) > 1e-3 or abs(length - previous[1]) > crane.DEAD_BAND_M:
            omega_now = pendulum_frequency(length, gravity=GRAVITY)

            def omega(tau, length=length, rate=rate):
                return pendulum_frequency(np.maximum(length + rate * np.asarray(tau), 0.3),
                                          gravity=GRAVITY)

            new = discretize(phase_spaced(base(omega_now), omega_now, omega,
                                          PENDULUM_AMPLITUDE_POWER[case.channel]),
                             TIMESTEP_S)
        previous = (t_s, length)
        return new

    return crane.run_case(case, duration_s, scenario, first, update)


# The node's shaper parameters of each of crane.SHAPERS.
NODE_SHAPERS = {'pei2': {'shaper': 'pei', 'humps': 2}, 'zvd': {'shaper': 'zvd'},
                'zv': {'shaper': 'zv'}}


def _stand_in_node(shaper: str, channel: str):
    """Return (Schedules, its runner, applied designs): the node's schedule code, no ROS graph."""
    from types import SimpleNamespace
    from peis_ros.config.plan import build_shaper, design_plan, ShapingPlan
    from peis_ros.config.schedules import build_schedule
    from peis_ros.node.design_worker import DesignCache
    from peis_ros.node.schedules import _Runner, Schedules
    config = build_schedule('rope', {
        'rope.applies_to': ['trolley'], 'rope.gravity': GRAVITY, 'rope.joint': 'hoist',
        'rope.plan_topic': 'hoist_plan', 'rope.plan_weights': channel,
        'rope.rate_hz': crane.SCHEDULE_RATE_HZ, 'rope.dead_band': crane.DEAD_BAND_M,
        'rope.timeout_s': 0.0}, ['trolley'], [])
    runner = _Runner(config, {'type': 'joint_state', 'topic': '/hoist', 'joint': 'hoist',
                              'index': 0})
    applied = []

    def apply_design(plan_design, expected=None, publish=True):
        node._plan_design = plan_design
        applied.append(plan_design)
        return True

    start = ShapingPlan.from_values({**NODE_SHAPERS[shaper], 'zeta': 0.0,
                                     'omega_n': math.sqrt(GRAVITY / L_START)}, ['trolley'])
    node = SimpleNamespace(
        _plan_design=design_plan(start, {'trolley': 1},
                                 lambda c: build_shaper(c, TIMESTEP_S), TIMESTEP_S),
        _apply_design=apply_design, _warn=lambda *args: None, _check_history=lambda d: None,
        _sample_period=TIMESTEP_S, _publish_shaper=lambda: None,
        _channels=[SimpleNamespace(name='trolley', codec=SimpleNamespace(axes=1))],
        get_clock=lambda: SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=0)))
    schedules = Schedules.__new__(Schedules)
    schedules.node, schedules.runners = node, {'rope': runner}
    schedules.cache = DesignCache(TIMESTEP_S, rescale=True)
    schedules.cache.add(node._plan_design.primary)
    schedules.longest_update_s = schedules.total_update_s = 0.0
    schedules.applied_updates = schedules.design_refusals = 0
    schedules._closing = False
    schedules._wake = SimpleNamespace(set=lambda: None)
    schedules._tables_behind, schedules._tables_published_ns = False, -(1 << 62)
    return schedules, runner, applied


def hoist_trajectory(scenario: str):
    """Return the hoist's plan as its JTC gets it: 2 points, cubic (the smoothstep exactly)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    start_s = 0.0 if scenario == 'travelling' else crane.BETWEEN_HOIST_START_S
    msg = JointTrajectory(joint_names=['hoist'])
    for at_s, length in ((start_s, L_START), (start_s + crane.HOIST_S, L_END)):
        msg.points.append(JointTrajectoryPoint(
            positions=[length], velocities=[0.0],
            time_from_start=Duration(sec=int(at_s), nanosec=int(round(at_s % 1 * 1e9)))))
    return msg


def node_case(case: Case, duration_s: float, shaper: str, scenario: str):
    """
    Simulate the node's schedule code fed the hoist's plan (peis_ros.node.schedules).

    Its update (Schedules.update, at every 1 ms step: it keeps rate_hz and the dead band
    itself) reads the measured hoist length and the plan (a JointTrajectory, stamp 0,
    received at 0 s), and each shaper it applies is set on the stream at that step.
    """
    schedules, runner, applied = _stand_in_node(shaper, case.channel)
    origin_ns = 10**12
    runner.latest = L_START  # measured before the plan: its bridge starts there
    schedules._on_plan(runner, hoist_trajectory(scenario), monotonic_ns=origin_ns)
    assert runner.plans_received == 1, runner.last_plan_refusal

    def update(k, t_s, length):
        now_ns = origin_ns + k * 1_000_000
        runner.latest, runner.received_ns = length, now_ns
        count = len(applied)
        schedules.update(now_ns)
        if len(applied) > count:
            return dict(applied[-1].channels)['trolley'][0].discrete
        return None

    first = schedules.node._plan_design.primary.discrete
    return crane.run_case(case, duration_s, scenario, first, update)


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
                      channel=channel),
                 Case(f'scheduled {channel}, node: rope.plan_topic', schedule='node',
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
            elif case.schedule == 'node':
                result = node_case(case, duration, args.shaper, scenario)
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
