#!/usr/bin/env python3
"""
Would a warm start make a small retune's exact PEI design cheap? Measured, no ROS.

A live retune is mostly a small step from the running design (a slider, an identifier's
correction). For PEI-IS2 and PEI-IS3 at a few designs (zeta, vtol), and steps of 1 % and 10 %
of zeta and of vtol from them, this counts the evaluations of the hump conditions
(peis_ros.pei._conditions, the solver's whole cost) and times the exact solve started as the
design does (from the paper's fit, rescaled) and warm-started from the current solution;
it times one evaluation of the conditions; and it times what a step of omega_n alone
designs (the perturbations depend on zeta, vtol and humps only, cached by
peis_ros.pei._solve_exact: only the impulse train is rebuilt). Timings are the fastest of
``--repeat`` runs (a loaded machine inflates a mean); the evaluation counts do not depend
on the load.

Usage: python bench/bench_warm_start.py [--repeat N]
"""

import argparse
import os
import sys
import time

from peis_ros import pei
from peis_ros.shapers import make_shaper

BASES = ((0.0, 0.05), (0.05, 0.05), (0.1, 0.03), (0.2, 0.05))
STEPS = (('zeta', 1.01), ('zeta', 1.1), ('vtol', 1.01), ('vtol', 1.1))


def _solve(humps, zeta, vtol, start):
    if humps == 3:
        return pei._solve_pei3(zeta, vtol, start)
    return pei._solve_scalar(humps, zeta, vtol, start)


def _cold_start(humps, zeta, vtol):
    if humps == 3:
        return pei._pei3_start(zeta, vtol)
    return pei._fit(humps, min(zeta, 0.1 if humps == 2 else 0.3), vtol).eps


def _fastest(function, repeat):
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best


def run(repeat):
    """Return the rows: (humps, base, step, evaluations cold/warm, ms cold/warm)."""
    evaluations = [0]
    conditions = pei._conditions

    def counted(*args, **kwargs):
        evaluations[0] += 1
        return conditions(*args, **kwargs)
    rows = []
    pei._conditions = counted
    try:
        for humps in (2, 3):
            for zeta, vtol in BASES:
                current = pei.pei_parameters(zeta, vtol, humps)
                warm = (current.eps, current.delta) if humps == 3 else current.eps
                for name, factor in STEPS:
                    new_zeta = zeta * factor if name == 'zeta' else zeta
                    new_vtol = vtol * factor if name == 'vtol' else vtol
                    if name == 'zeta' and zeta == 0.0:
                        new_zeta = 0.001 * (factor - 1.0) / 0.01
                    counts, times = [], []
                    for start in (_cold_start(humps, new_zeta, new_vtol), warm):
                        evaluations[0] = 0
                        solution = _solve(humps, new_zeta, new_vtol, start)
                        counts.append(evaluations[0] if solution is not None else None)
                        times.append(_fastest(
                            lambda start=start: _solve(humps, new_zeta, new_vtol, start),
                            repeat))
                    rows.append((humps, (zeta, vtol), f'{name} x {factor:g}', counts, times))
    finally:
        pei._conditions = conditions
    params = pei.pei_parameters(0.05, 0.05, 3)
    one = _fastest(lambda: conditions(3, 0.05, params, (1, 2)), 10 * repeat)
    make_shaper('pei', zeta=0.05, omega_n=12.0, humps=3, vtol=0.05)
    omega_step = _fastest(lambda: make_shaper('pei', zeta=0.05, omega_n=12.5, humps=3,
                                              vtol=0.05), 10 * repeat)
    return rows, one, omega_step


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--repeat', type=int, default=20)
    args = parser.parse_args()
    rows, one, omega_step = run(args.repeat)
    print('# Warm start of the exact PEI design after a small retune\n')
    print(f'load average {os.getloadavg()[0]:.2f}; fastest of {args.repeat} runs\n')
    print('| humps | from (zeta, vtol) | step | evaluations cold / warm | solve cold / warm '
          '(ms) |\n|---:|---|---|---|---|')
    for humps, (zeta, vtol), step, counts, times in rows:
        shown = ' / '.join('-' if c is None else str(c) for c in counts)
        print(f'| {humps} | ({zeta:g}, {vtol:g}) | {step} | {shown} | '
              f'{1e3 * times[0]:.2f} / {1e3 * times[1]:.2f} |')
    print(f'\none evaluation of the three-hump conditions: {1e3 * one:.3f} ms; a step of '
          f'omega_n alone (make_shaper, PEI-IS3, perturbations cached): {1e3 * omega_step:.3f} '
          'ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
