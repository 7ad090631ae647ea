"""
Where a scheduled update's time goes, in CPU time: the update thread's and the samples'.

No ROS: the node's own code paths of an update of bench/bench_schedule.py (one
float64_multi_array channel of 6 axes, PEI-IS2 zeta 0.05 at 1 kHz, omega_n 12.566 + 2 x with
x a slow sine, an update every 50 samples, the setpoint moving all along). Per update:

- design: the plan's change applied and designed (``ShapingPlan.replace``, ``design_plan``
  with the schedule's DesignCache: rescaled, or with ``--no-rescale`` sent to a DesignWorker
  process as before), the history check; the CPU of this process only (``thread_time``), the
  worker's is printed apart;
- swap: ``StreamingShaper.set_shaper`` of the 6-axis stream (under the node's lock);
- samples: the 50 steps of the stream until the next update, minus as many steps of the same
  stream never retuned (the steps' extra work for the replaced shapers still pending).

Medians over the updates, in microseconds of CPU (``time.thread_time_ns``), so that the load of
the machine changes them little. Run: ``python bench/bench_schedule_cpu.py [--updates 400]
[--no-rescale]``; against another tree: ``PYTHONPATH=<tree> python bench/bench_schedule_cpu.py``
(a tree without rescaling designs in the worker whatever the flag).
"""

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np
from peis_ros.config.plan import design_plan, ShapingPlan
from peis_ros.core.streaming import StreamingShaper
from peis_ros.node.compat import pool_processes
from peis_ros.node.design_worker import DesignCache, DesignWorker

RATE_HZ = 1000.0
AXES = 6
SAMPLES_PER_UPDATE = 50


def make_cache(sample_period, worker, rescale):
    """Return the schedule's DesignCache (a tree without ``rescale`` gets the old one)."""
    try:
        return DesignCache(sample_period, worker, rescale=rescale)
    except TypeError:
        return DesignCache(sample_period, worker)


def main(argv=None) -> int:
    """Run the updates; print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--updates', type=int, default=400)
    parser.add_argument('--no-rescale', action='store_true',
                        help='design every update in the worker process (the path before)')
    args = parser.parse_args(argv)
    sample_period = 1.0 / RATE_HZ
    plan = ShapingPlan.from_values({'shaper': 'pei', 'humps': 2, 'zeta': 0.05,
                                    'omega_n': 12.566370614359172}, ['setpoint'])
    start = design_plan(plan, {'setpoint': AXES}, make_cache(sample_period, None, False).design,
                        sample_period)
    worker = DesignWorker()
    worker.design(plan.primary, sample_period)  # started and warm: its start-up is not counted
    cache = make_cache(sample_period, worker, not args.no_rescale)
    if hasattr(cache, 'add'):
        cache.add(start.primary)
    shaper = start.axis_designs('setpoint')[0].active_discrete
    streams = [StreamingShaper(shaper, sample_period, AXES, initial=np.zeros(AXES))
               for _ in range(2)]
    retuned, plain = streams
    worker_cpu, worker_designs = worker_cpu_seconds(worker), worker.designs
    design_us, swap_us, samples_us = [], [], []
    k = 0
    try:
        for update in range(args.updates + 20):
            x = 3.0 + 3.0 * math.sin(0.3 * update / 20.0)
            began = time.thread_time_ns()
            changed = plan.replace({'setpoint.omega_n': [12.566370614359172 + 2.0 * x]})
            designed = design_plan(changed, {'setpoint': AXES}, cache.design, sample_period)
            new = designed.axis_designs('setpoint')[0].active_discrete
            designed_ns = time.thread_time_ns()
            retuned.set_shaper(new)
            swapped_ns = time.thread_time_ns()
            steps_ns = [0, 0]
            for _ in range(SAMPLES_PER_UPDATE):
                u = 0.2 * np.sin(0.5 * k * sample_period + np.arange(AXES))
                for index, stream in enumerate(streams):
                    t = time.thread_time_ns()
                    stream.step(u)
                    steps_ns[index] += time.thread_time_ns() - t
                k += 1
            if update == 19:
                worker_cpu, worker_designs = worker_cpu_seconds(worker), worker.designs
            if update >= 20:  # after the first updates (the worker starting, the ring growing)
                design_us.append((designed_ns - began) * 1e-3)
                swap_us.append((swapped_ns - designed_ns) * 1e-3)
                samples_us.append((steps_ns[0] - steps_ns[1]) * 1e-3)
        worker_cpu = worker_cpu_seconds(worker) - worker_cpu
        worker_designs = worker.designs - worker_designs
    finally:
        worker.close()
    how = 'rescale on' if getattr(cache, 'rescale', False) else 'designed in the worker'
    print(f'{args.updates} updates of 6 axes, PEI-IS2 at 1 kHz, one per {SAMPLES_PER_UPDATE} '
          f'samples; {how} '
          f'(rescaled: {getattr(cache, "rescaled", "n/a")}); pending replaced shapers at the '
          f'end: {len(retuned._old)}')
    print('| part (per update) | median CPU us | mean CPU us |')
    print('| --- | ---: | ---: |')
    for name, values in (('design (this process)', design_us), ('swap (set_shaper)', swap_us),
                         (f"samples: {SAMPLES_PER_UPDATE} steps beyond the plain stream's",
                          samples_us)):
        print(f'| {name} | {statistics.median(values):.1f} | {statistics.mean(values):.1f} |')
    total = [a + b + c for a, b, c in zip(design_us, swap_us, samples_us)]
    print(f"| total in the node's process | {statistics.median(total):.1f} | "
          f'{statistics.mean(total):.1f} |')
    print(f'worker process: {worker_designs} designs, '
          f'{1e6 * worker_cpu / max(args.updates, 1):.0f} us of CPU per update (clock ticks of '
          '10 ms: coarse)')
    return 0


def worker_cpu_seconds(worker):
    """Return the CPU time (s) the worker process used so far (0.0 without one)."""
    pool = getattr(worker, '_pool', None)
    total = 0.0
    for process in pool_processes(pool) if pool is not None else ():
        try:
            with open(f'/proc/{process.pid}/stat') as stat:
                fields = stat.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    return total


if __name__ == '__main__':
    sys.exit(main())
