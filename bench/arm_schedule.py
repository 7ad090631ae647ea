"""
A two-link arm whose first mode follows its elbow angle, in MuJoCo: fixed vs a `table` schedule.

The model (MJCF below), in the horizontal plane (gravity along z does not load the joints):
a motor (a stiff position servo, kp 2e4 N m/rad, kv 200 N m s/rad, on a rotor of 0.5 kg m^2 of
armature: about 200 rad/s, far above the arm's mode) drives the shoulder through a torsional
spring (a flexible gearbox: 300 N m/rad, 0.02 N m s/rad of damping: zeta 4e-4 to 8e-4); link 1
(0.5 m, 3 kg), the elbow (a stiff position servo, kp 2e4, kv 120, its motor's 0.2 kg m^2 of
armature), link 2 (0.4 m, 1.5 kg) and a 1 kg payload at its tip. No contacts. The arm's first
mode, the link side swinging on the gearbox spring, is sqrt(k / I(q_elbow)) where the inertia
about the shoulder I falls as the elbow folds: the mode moves with the elbow angle. Integrator
RK4, timestep 0.5 ms, headless.

1. The modes over the angle: at each of 7 elbow angles the spring is deflected and let swing
   (the motor and the elbow held), the frequency from the zero crossings; the `table` schedule
   (:class:`peis_ros.core.schedule.Schedule`, law ``table``) is built from them and checked
   against sqrt(k / I(q)) of the model's own inertia (mj_fullM), k the spring in series with
   the motor servo's kp.
2. A move across the workspace: the shoulder 0 -> 1.6 rad while the elbow folds 0 -> 2.6 rad,
   both in 1.2 s (smoothsteps), as the two axes of one channel (the motor's and the elbow's
   position setpoints, both shaped, as the node shapes a channel's axes), PEI-IS2 at 1 kHz, zeta
   0: unshaped; fixed for the mode at the start / middle / end angle; scheduled from the
   measured elbow angle by the table at 20 Hz with a 0.01 rad dead band (the node with
   ``schedules: [pose]``, type joint_state, joint: elbow); scheduled on the elbow's plan
   (:func:`peis_ros.core.schedule.phase_spaced`, impulses spaced in accumulated phase of the
   table's frequency along the planned angle, amplitudes not weighted). Residual: the largest
   deflection of the payload from where a rigid gearbox would hold it (mm: spring angle times
   the shoulder-to-payload distance) over 5 s after the shaped setpoints arrive. The script
   checks every scheduled output equals :func:`peis_ros.core.schedule.shape_scheduled` of
   the same changes to 1e-9.

Run: ``python bench/arm_schedule.py`` (needs ``mujoco``).
"""

import argparse
import math
import sys

import mujoco
import numpy as np
from peis_ros.core.discrete import DiscreteShaper, discretize
from peis_ros.core.schedule import phase_spaced, Schedule, shape_scheduled
from peis_ros.core.shapers import pei
from peis_ros.core.streaming import StreamingShaper
from peis_ros.demo.crane import zero_crossing_frequency

TIMESTEP_S = 5e-4
SAMPLE_S = 1e-3  # the shaper's rate: 1 kHz, two physics steps per sample
SPRING_NM_RAD = 300.0
L1_M, L2_M = 0.5, 0.4
MODEL = f"""
<mujoco model="two-link arm, flexible gearbox">
  <option timestep="{TIMESTEP_S}" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="rotor">
      <joint name="motor" type="hinge" axis="0 0 1" armature="0.5"/>
      <geom type="cylinder" size="0.05 0.02" mass="2"/>
      <body name="link1">
        <joint name="gearbox" type="hinge" axis="0 0 1" stiffness="{SPRING_NM_RAD}"
               damping="0.02"/>
        <geom type="capsule" fromto="0 0 0 {L1_M} 0 0" size="0.02" mass="3"/>
        <body name="link2" pos="{L1_M} 0 0">
          <joint name="elbow" type="hinge" axis="0 0 1" armature="0.2"/>
          <geom type="capsule" fromto="0 0 0 {L2_M} 0 0" size="0.02" mass="1.5"/>
          <body name="payload" pos="{L2_M} 0 0">
            <geom type="sphere" size="0.03" mass="1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="motor_servo" joint="motor" kp="2e4" kv="200"/>
    <position name="elbow_servo" joint="elbow" kp="2e4" kv="120"/>
  </actuator>
</mujoco>
"""
TABLE_ANGLES = np.linspace(0.0, 2.6, 7)
SHOULDER_MOVE, ELBOW_START, ELBOW_END, MOVE_S = 1.6, 0.0, 2.6, 1.2
RESIDUAL_WINDOW_S = 5.0
RATE_HZ, DEAD_BAND_RAD = 20.0, 0.01


def new_sim(elbow_rad):
    """Return (model, data) at rest with the elbow at ``elbow_rad``, servos holding."""
    model = mujoco.MjModel.from_xml_string(MODEL)
    data = mujoco.MjData(model)
    data.qpos[model.joint('elbow').qposadr[0]] = elbow_rad
    data.ctrl[:] = [0.0, elbow_rad]
    mujoco.mj_forward(model, data)
    return model, data


def reach_m(elbow_rad):
    """Return the shoulder-to-payload distance (m) at ``elbow_rad``."""
    return math.hypot(L1_M + L2_M * math.cos(elbow_rad), L2_M * math.sin(elbow_rad))


def measured_mode(elbow_rad, seconds=6.0):
    """Return the gearbox mode (rad/s) at ``elbow_rad``: free swing, zero crossings."""
    model, data = new_sim(elbow_rad)
    spring = model.joint('gearbox').qposadr[0]
    data.qpos[spring] = 0.01
    angles = np.empty(int(seconds / TIMESTEP_S))
    for k in range(angles.size):
        mujoco.mj_step(model, data)
        angles[k] = data.qpos[spring]
    return zero_crossing_frequency(angles, TIMESTEP_S)


def model_mode(elbow_rad):
    """
    Return sqrt(k / I) (rad/s) of the model's own numbers at ``elbow_rad``.

    I: the link side's inertia about the shoulder (mj_fullM; the elbow held by its servo,
    so the spring's dof sees its diagonal alone); k: the gearbox spring in series with the
    motor servo's kp.
    """
    model, data = new_sim(elbow_rad)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    spring = model.joint('gearbox').dofadr[0]
    servo_kp = float(model.actuator('motor_servo').gainprm[0])
    series = 1.0 / (1.0 / SPRING_NM_RAD + 1.0 / servo_kp)
    return math.sqrt(series / mass[spring, spring])


def smoothstep(t, start, end, duration):
    """Return start -> end over ``duration`` (s): 3 s^2 - 2 s^3."""
    s = np.clip(np.asarray(t, dtype=np.float64) / duration, 0.0, 1.0)
    return start + (end - start) * s * s * (3 - 2 * s)


def run(case, schedule, duration_s):
    """
    Simulate one case; return (residual mm, arrival s, updates, changes, command, shaped).

    ``case``: 'unshaped', an elbow angle (rad: a fixed shaper for the table's mode there),
    'scheduled' (the measured elbow angle, the table, 20 Hz) or 'planned' (phase-spaced on
    the elbow's planned angle).
    """
    steps = int(round(duration_s / SAMPLE_S))
    t = np.arange(steps) * SAMPLE_S
    command = np.column_stack((smoothstep(t, 0.0, SHOULDER_MOVE, MOVE_S),
                               smoothstep(t, ELBOW_START, ELBOW_END, MOVE_S)))
    model, data = new_sim(ELBOW_START)
    spring = model.joint('gearbox').qposadr[0]
    elbow = model.joint('elbow').qposadr[0]

    def design(angle):
        return discretize(pei(2, zeta=0.0, omega_n=schedule.evaluate(angle).omega_n),
                          SAMPLE_S)

    if case == 'unshaped':
        shaper = DiscreteShaper.identity(SAMPLE_S)
    else:
        shaper = design(ELBOW_START if isinstance(case, str) else case)
    streaming = StreamingShaper(shaper, SAMPLE_S, n_axes=2, initial=command[0])
    changes, applied, next_update = [(0, shaper)], ELBOW_START, 0.0
    shaped = np.empty_like(command)
    deflection = np.empty(steps)
    for k in range(steps):
        if case in ('scheduled', 'planned') and t[k] >= next_update - 1e-12:
            next_update += 1.0 / RATE_HZ
            new = None
            if case == 'scheduled':
                measured = float(data.qpos[elbow])
                if abs(measured - applied) > DEAD_BAND_RAD:
                    new, applied = design(measured), measured
            else:
                span = changes[-1][1].duration
                ahead = smoothstep(np.array([t[k] - span, t[k] + span]), ELBOW_START,
                                   ELBOW_END, MOVE_S)
                if abs(ahead[1] - ahead[0]) > 1e-12 or abs(ahead[0] - applied) > 1e-12:
                    # The elbow follows its shaped setpoint: the plan delayed by the shaper's
                    # mean delay (sum A_i t_i) is where it will be.
                    delay = float(np.dot(changes[-1][1].weights, changes[-1][1].times))

                    def omega(tau, now=t[k] - delay):
                        angles = smoothstep(now + np.asarray(tau), ELBOW_START, ELBOW_END,
                                            MOVE_S)
                        return np.array([schedule.evaluate(a).omega_n for a in angles])

                    omega_now = float(omega(np.zeros(1))[0])
                    train = phase_spaced(pei(2, zeta=0.0, omega_n=omega_now), omega_now,
                                         omega, step_s=2e-3)
                    new, applied = discretize(train, SAMPLE_S), float(ahead[0])
            if new is not None:
                streaming.set_shaper(new)
                changes.append((k, new))
        shaped[k] = streaming.step(command[k])
        data.ctrl[:] = shaped[k]
        for _ in range(int(round(SAMPLE_S / TIMESTEP_S))):
            mujoco.mj_step(model, data)
        deflection[k] = data.qpos[spring] * reach_m(float(data.qpos[elbow]))
    moving = np.nonzero(np.any(np.abs(shaped - shaped[-1]) > 1e-9, axis=1))[0]
    arrived = int(moving[-1]) + 1
    window = deflection[arrived:arrived + int(round(RESIDUAL_WINDOW_S / SAMPLE_S))]
    return (float(np.max(np.abs(window))) * 1e3, arrived * SAMPLE_S, len(changes) - 1,
            changes, command, shaped)


def main(argv=None) -> int:
    """Print the measured modes, the table, and the residual deflection table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.parse_args(argv)
    print(f'MuJoCo {mujoco.__version__}, integrator RK4, timestep {TIMESTEP_S * 1e3:g} ms; '
          f'shaping at {1 / SAMPLE_S:g} Hz')
    print('The gearbox mode over the elbow angle (free swing, 6 s) vs sqrt(k / I(q)), k the '
          'spring in series with the motor servo:')
    measured = []
    for angle in TABLE_ANGLES:
        omega = measured_mode(angle)
        theory = model_mode(angle)
        measured.append(omega)
        print(f'  elbow {angle:4.2f} rad: {omega:8.4f} rad/s ({omega / (2 * math.pi):6.3f} Hz), '
              f'sqrt(k/I) = {theory:8.4f} rad/s ({(omega / theory - 1) * 100:+.3f} %)')
    schedule = Schedule('table', x=TABLE_ANGLES, omega_n=measured)
    middle = (ELBOW_START + ELBOW_END) / 2
    between = float(TABLE_ANGLES[3] + TABLE_ANGLES[4]) / 2
    print(f'table schedule: x = [{", ".join(f"{a:.4g}" for a in TABLE_ANGLES)}] rad, '
          f'omega_n = [{", ".join(f"{w:.4f}" for w in measured)}] rad/s; between two '
          f'breakpoints, at {between:.4g} rad, it gives {schedule.evaluate(between).omega_n:.4f}'
          f' rad/s, measured {measured_mode(between):.4f}')
    duration = MOVE_S + 2.0 * 2 * math.pi / min(measured) + RESIDUAL_WINDOW_S + 0.5
    cases = [('unshaped', 'unshaped'),
             (f'fixed, mode at elbow {ELBOW_START:g} rad (start)', ELBOW_START),
             (f'fixed, mode at elbow {middle:g} rad (middle)', middle),
             (f'fixed, mode at elbow {ELBOW_END:g} rad (end)', ELBOW_END),
             (f'scheduled: table of measured elbow, {RATE_HZ:g} Hz', 'scheduled'),
             ('scheduled: phase-spaced on the elbow plan', 'planned')]
    rows = []
    for label, case in cases:
        residual, arrived, updates, changes, command, shaped = run(case, schedule, duration)
        if case in ('scheduled', 'planned'):
            reference = shape_scheduled(changes, command, SAMPLE_S, initial=command[0])
            worst = float(np.max(np.abs(reference - shaped)))
            assert worst <= 1e-9, f'the scheduled shaping differs from the core by {worst:g}'
        rows.append((label, residual, arrived, updates))
    best = min(r[1] for r in rows[1:4])
    print(f'\nShoulder 0 -> {SHOULDER_MOVE:g} rad while the elbow folds {ELBOW_START:g} -> '
          f'{ELBOW_END:g} rad, both in {MOVE_S:g} s (smoothsteps, one channel of two axes), '
          f'PEI-IS2, zeta 0; residual: max payload deflection over {RESIDUAL_WINDOW_S:g} s '
          'after the setpoints arrive.')
    print(f'| {"case":<44} | residual | % of best fixed | arrives | updates |')
    print(f'| {"-" * 44} | -------: | --------------: | ------: | ------: |')
    for label, residual, arrived, updates in rows:
        print(f'| {label:<44} | {residual:5.2f} mm | {residual / best * 100:13.1f} % | '
              f'{arrived:5.2f} s | {updates:7d} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
