"""
The cost of scheduled updates: missed ticks at 1 kHz against the same node without a schedule.

Two peis_shaper processes at once (each on a domain of its own, so they share the machine's
load alike): timer mode at 1 kHz, one float64_multi_array channel of 6 axes, PEI-IS2 (zeta
0.05). One has ``schedules: [load]``, a linear law omega_n = 12.566 + 2 x rad/s applied to the
channel, ``load.rate_hz`` 20 and no dead band; the other the same parameters without the
schedule. The driver publishes a slowly moving 6-axis setpoint at 100 Hz to both and the
variable at 100 Hz (a sine: every update a new omega_n, so a new shaper: rescaled from the one
designed at start-up, PEI-IS2 only scaling with omega_n). After a warm-up the missed ticks of
both are read from /diagnostics over the measurement; the difference per update is the
schedule's cost. The node's own ``mean_update_s`` and ``longest_update_s`` (the design or
rescale and the swap) and ``rescaled_designs`` are printed. Ratios only, no absolute target
asserted.

Run: ``python bench/bench_schedule.py [--seconds 60]``.
"""

import argparse
import math
import os
import sys
import tempfile
import time

import rclpy
from std_msgs.msg import Float64, Float64MultiArray
from bench_node_harness import Driver, load, Target  # noqa: I100
from peis_ros.tools.domain_ids import reserved_domain_id

CONFIG = """
/**:
  ros__parameters:
    rate_hz: 1000.0
    mode: timer
    channels: [setpoint]
    setpoint:
      type: float64_multi_array
      axes: 6
    shaper: pei
    humps: 2
    zeta: 0.05
    omega_n: 12.566370614359172
"""
SCHEDULE = """    schedules: [load]
    load:
      law: linear
      topic: /load_mass
      linear:
        a: 12.566370614359172
        b: 2.0
      applies_to: [setpoint]
      rate_hz: 20.0
      dead_band: 0.0
      timeout_s: 0.0
"""


def counters(driver, name):
    """Return the latest /diagnostics status ``name`` of ``driver`` (a dict), or None."""
    status = driver.status.get(name)
    return None if status is None else status[1]


def spin_for(drivers, seconds, publish):
    """Spin every driver for ``seconds``, calling ``publish(t)`` at 100 Hz."""
    start = time.monotonic()
    next_publish = start
    while True:
        now = time.monotonic()
        if now - start >= seconds:
            return
        if now >= next_publish:
            publish(now - start)
            next_publish += 0.01
        for driver in drivers:
            driver.executor.spin_once(timeout_sec=0.0)
        time.sleep(0.001)


def main(argv=None) -> int:
    """Run both nodes, print the missed ticks and the update costs."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='measurement (s)')
    parser.add_argument('--warmup', type=float, default=10.0, help='warm-up (s)')
    args = parser.parse_args(argv)
    folder = tempfile.mkdtemp(prefix='bench_schedule_')
    paths = {}
    for kind, text in (('scheduled', CONFIG + SCHEDULE), ('plain', CONFIG)):
        paths[kind] = os.path.join(folder, f'{kind}.yaml')
        with open(paths[kind], 'w') as handle:
            handle.write(text)
    with reserved_domain_id() as scheduled_id, reserved_domain_id() as plain_id:
        targets = {'scheduled': Target('shaper', scheduled_id, ['--params-file',
                                                                paths['scheduled']]),
                   'plain': Target('shaper', plain_id, ['--params-file', paths['plain']])}
        drivers = {kind: Driver(domain) for kind, domain in
                   (('scheduled', scheduled_id), ('plain', plain_id))}
        try:
            for target in targets.values():
                target.start()
            setpoints = {k: d.node.create_publisher(Float64MultiArray, '/setpoint', 10)
                         for k, d in drivers.items()}
            variables = {k: d.node.create_publisher(Float64, '/load_mass', 10)
                         for k, d in drivers.items()}

            def publish(t):
                values = [0.2 * math.sin(0.5 * t + axis) for axis in range(6)]
                for kind in drivers:
                    setpoints[kind].publish(Float64MultiArray(data=values))
                    variables[kind].publish(Float64(data=3.0 + 3.0 * math.sin(0.3 * t)))

            def ready():
                return all(counters(d, 'peis_shaper: shaper') for d in drivers.values())
            deadline = time.monotonic() + 120.0
            while not ready():
                if time.monotonic() > deadline:
                    raise RuntimeError('the nodes did not report on /diagnostics in 120 s')
                spin_for(drivers.values(), 1.0, publish)
            spin_for(drivers.values(), args.warmup, publish)
            before = {k: (counters(d, 'peis_shaper: shaper'),
                          counters(d, 'peis_shaper: schedule load')) for k, d in drivers.items()}
            load_before = load()
            cpu_before = {k: (t.cpu_seconds(), t.children_cpu_seconds())
                          for k, t in targets.items()}
            spin_for(drivers.values(), args.seconds, publish)
            after = {k: (counters(d, 'peis_shaper: shaper'),
                         counters(d, 'peis_shaper: schedule load')) for k, d in drivers.items()}
            cpu = {k: (t.cpu_seconds() - cpu_before[k][0],
                       t.children_cpu_seconds() - cpu_before[k][1])
                   for k, t in targets.items()}
            load_after = load()
        finally:
            for target in targets.values():
                target.stop()
            for driver in drivers.values():
                driver.close()
    missed, ticks = {}, {}
    for kind in drivers:
        missed[kind] = int(after[kind][0]['missed_ticks']) - int(before[kind][0]['missed_ticks'])
        ticks[kind] = int(after[kind][0]['ticks']) - int(before[kind][0]['ticks'])
    updates = int(after['scheduled'][1]['updates']) - int(before['scheduled'][1]['updates'])
    print(f'{args.seconds:g} s at 1 kHz, 6 axes, PEI-IS2; load average {load_before} -> '
          f'{load_after}')
    print('| node | ticks | missed ticks | missed per 1000 ticks | schedule updates | '
          'CPU s (node + worker) | CPU us per tick |')
    print('| --- | ---: | ---: | ---: | ---: | ---: | ---: |')
    for kind in ('plain', 'scheduled'):
        print(f'| {kind} | {ticks[kind]} | {missed[kind]} | '
              f'{1000.0 * missed[kind] / max(ticks[kind], 1):.3f} | '
              f'{updates if kind == "scheduled" else 0} | {cpu[kind][0]:.2f} + '
              f'{cpu[kind][1]:.2f} | {1e6 * cpu[kind][0] / max(ticks[kind], 1):.1f} |')
    extra = (missed['scheduled'] - missed['plain']) / max(updates, 1)
    # The node's CPU beyond the plain node's for as many ticks: what an update costs the
    # process, whatever share of the machine it gets (missed ticks grow with the load). An
    # upper bound: part of the plain node's CPU (its inputs, DDS) does not shrink with its
    # ticks. The workers' apart: a worker still starting after the warm-up is noise here.
    plain_node_s = cpu['plain'][0] * ticks['scheduled'] / max(ticks['plain'], 1)
    extra_cpu = (cpu['scheduled'][0] - plain_node_s) / max(updates, 1)
    print(f'extra node CPU per update (at equal ticks): {1e3 * extra_cpu:+.3f} ms; the '
          f'workers: {1e3 * (cpu["scheduled"][1] - cpu["plain"][1]) / max(updates, 1):+.3f} '
          'ms per update')
    status = after['scheduled'][1]
    print(f'extra missed ticks per update: {extra:+.3f}; update (design or rescale + swap): '
          f'mean {float(status["mean_update_s"]) * 1e3:.3f} ms, longest '
          f'{float(status["longest_update_s"]) * 1e3:.3f} ms; rescaled, not designed: '
          f'{status.get("rescaled_designs", "n/a")} of {status["updates"]} updates')
    return 0


if __name__ == '__main__':
    rclpy.logging.set_logger_level('bench_driver', rclpy.logging.LoggingSeverity.WARN)
    sys.exit(main())
