#!/usr/bin/env python3
"""
Retunes with every core busy: how long a design takes when the idle-priority worker is starved.

Starts ``--loops`` busy loops (bench/with_busy_loops.py's, one more than the machine has
cores by default, so that no core is ever idle) in this script's session (with Linux's
autogroup, loops in other sessions leave a session's idle-priority process its share), as
the processes of one ``make test`` or one launch are, then asks a started DesignWorker, through a
DesignCache as the node does, for ``--designs`` fresh PEI designs (humps 2 and 3, zeta
stepped) and prints, for each, the wall time of the request, whether the worker or the caller
designed it (``designs_starved``, the count /diagnostics shows) and the worker's requests so
far. Before the starvation rule (peis_ros/node/design_worker.py, STARVED_AFTER_S) each such
request waited out the 30 s design timeout and was refused. No ROS.

    python bench/bench_starved_worker.py [--loops N] [--designs 6]
"""

import argparse
import os
import time

from peis_ros.config.plan import ShaperConfig
from peis_ros.node.design_worker import DesignCache, DesignWorker
from with_busy_loops import start_loops, stop_loops


def main(argv=None) -> int:
    """Run the requests beside the busy loops; print one line per request."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loops', type=int, default=(os.cpu_count() or 1) + 1)
    parser.add_argument('--designs', type=int, default=6)
    args = parser.parse_args(argv)
    print(f'# {args.loops} busy loops on {os.cpu_count()} cores, load average '
          f'{", ".join(f"{x:.2f}" for x in os.getloadavg())}')
    loops = start_loops(args.loops, new_session=False)
    worker = DesignWorker()
    try:
        worker.start()
        cache = DesignCache(1e-3, worker)
        print('| request | shaper | wall (s) | designed by | designs_starved | sent to the '
              'worker |\n|---:|---|---:|---|---:|---:|')
        for index in range(args.designs):
            config = ShaperConfig.defaults(humps=2 + index % 2, zeta=0.05 + 0.01 * index)
            starved = worker.starved
            start = time.monotonic()
            design = cache.design(config)
            wall = time.monotonic() - start
            by = 'the caller' if worker.starved > starved else 'the worker'
            print(f'| {index + 1} | {design.train.name} zeta {config.zeta:g} | {wall:.2f} | '
                  f'{by} | {worker.starved} | {worker.designs} |', flush=True)
    finally:
        worker.close()
        cpu = stop_loops(loops)
    print(f'\nbusy loops CPU (s): {", ".join(f"{c:.1f}" for c in cpu)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
