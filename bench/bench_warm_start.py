#!/usr/bin/env python3
"""
What a small retune's exact PEI design costs, warm-started and cold, in one run. No ROS.

A live retune is mostly a small step from the running design (a slider, an identifier's
correction). For PEI-IS2 and PEI-IS3 at a few designs (zeta, vtol) and steps of 1 % and 10 %
of zeta and of vtol from them, this times the exact design of the new point:

- cold: the solver started from the paper's fit (rescaled), as without an earlier solution
  (its evaluations of the hump conditions, peis_ros.pei._conditions, are counted);
- warm: from the earlier solution (peis_ros.pei._WARM_STARTS holding only it): the Newton
  iteration on perturbations and peak positions together, then the check that the cold solver
  would choose the same design (its Newton iterations are counted; "cold" in the path column
  means the warm start was refused and the cold solver ran);
- the whole design a retune does in the design worker (make_shaper: the perturbations and the
  impulse train), cold and warm;
- the largest difference between the warm and the cold perturbations (the target: 1e-12).

It also times one evaluation of the three-hump conditions (cold), one warm Newton iteration
and the check, and a step of omega_n alone (the perturbations cached: only the train is
rebuilt). Timings are the fastest of ``--repeat`` runs (a loaded machine inflates a mean),
every run from a cleared cache (peis_ros.pei._forget); the load average is printed at the
start and the end. Target (issue 15): a PEI-IS3 design near its last one <= 0.3 ms.

Usage: python bench/bench_warm_start.py [--repeat N]
"""

import argparse
import os
import subprocess
import sys
import time

from peis_ros import pei
from peis_ros.shapers import make_shaper

BASES = ((0.0, 0.05), (0.05, 0.05), (0.1, 0.03), (0.2, 0.05))
STEPS = (('zeta', 1.01), ('zeta', 1.1), ('vtol', 1.01), ('vtol', 1.1))
OMEGA_N = 12.0
TARGET_S = 0.3e-3


def _fastest(function, repeat, setup=None):
    best = float('inf')
    for _ in range(repeat):
        if setup is not None:
            setup()
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best


def _step(zeta, vtol, name, factor):
    if name == 'vtol':
        return zeta, vtol * factor
    # From zeta = 0 a relative step is none: the same step as from zeta = 0.1 instead.
    return (zeta * factor if zeta > 0.0 else 0.1 * (factor - 1.0)), vtol


def _base_solution(humps, zeta, vtol):
    pei._forget()
    pei._design_exact(humps, zeta, vtol)
    return pei._WARM_STARTS.nearest(humps, zeta, vtol)


def _row(humps, zeta, vtol, new_zeta, new_vtol, repeat):
    """Time one step cold and warm; return the row's values."""
    base = _base_solution(humps, zeta, vtol)

    def only_base():
        pei._forget()
        pei._WARM_STARTS.add(humps, base)

    evaluations = [0]
    conditions = pei._conditions

    def counted(*args, **kwargs):
        evaluations[0] += 1
        return conditions(*args, **kwargs)
    pei._conditions = counted
    try:
        pei._forget()
        cold = pei._design_exact(humps, new_zeta, new_vtol, warm=False)
        cold_evaluations = evaluations[0]
        only_base()
        before = dict(pei._WARM_STATS)
        evaluations[0] = 0
        warm = pei._design_exact(humps, new_zeta, new_vtol)
        warm_used = pei._WARM_STATS['warm'] > before['warm']
        iterations = pei._WARM_STATS['iterations'] - before['iterations']
        fallback_evaluations = evaluations[0]
    finally:
        pei._conditions = conditions
    if cold is None or warm is None:
        difference = None if cold is None and warm is None else float('inf')
    else:
        difference = max(abs(a - b) for a, b in zip(cold, warm) if a is not None)
    solve_cold = _fastest(lambda: pei._design_exact(humps, new_zeta, new_vtol, warm=False),
                          repeat, pei._forget)
    solve_warm = _fastest(lambda: pei._design_exact(humps, new_zeta, new_vtol), repeat,
                          only_base)

    def design():
        make_shaper('pei', zeta=new_zeta, omega_n=OMEGA_N, humps=humps, vtol=new_vtol)
    design_cold = _fastest(design, repeat, pei._forget)
    design_warm = _fastest(design, repeat, only_base)
    return {'cold_evaluations': cold_evaluations, 'warm_used': warm_used,
            'iterations': iterations, 'fallback_evaluations': fallback_evaluations,
            'difference': difference, 'solve_s': (solve_cold, solve_warm),
            'design_s': (design_cold, design_warm)}


def run(repeat):
    """Return the rows and the single-operation timings."""
    rows = []
    for humps in (2, 3):
        for zeta, vtol in BASES:
            for name, factor in STEPS:
                new_zeta, new_vtol = _step(zeta, vtol, name, factor)
                row = _row(humps, zeta, vtol, new_zeta, new_vtol, repeat)
                row.update(humps=humps, base=(zeta, vtol), step=f'{name} x {factor:g}')
                rows.append(row)
    zeta, vtol = 0.05, 0.05
    base = _base_solution(3, zeta, vtol)
    one = _fastest(lambda: pei._conditions(3, zeta, base.params, base.binding), 10 * repeat,
                   pei._all_humps.cache_clear)
    # From the converged point: one Newton iteration, then the solution's tangent.
    before = pei._WARM_STATS['iterations']
    pei._newton_warm(3, zeta, vtol, base)
    assert pei._WARM_STATS['iterations'] == before + 1
    newton = _fastest(lambda: pei._newton_warm(3, zeta, vtol, base), 10 * repeat)
    rows_at = [pei._hump_terms(*pei._zeta_terms(zeta), pei._scales_of(3, base.params),
                               pei._PAIRS[3], wj) for wj in base.peaks_wr]
    tangent = _fastest(lambda: pei._tangent(3, zeta, list(base.params), list(base.peaks_wr),
                                            rows_at, base.binding), 10 * repeat)
    check = _fastest(lambda: pei._cold_choice_matches(3, zeta, vtol, base.params,
                                                      base.peaks_wr, base.binding),
                     10 * repeat)
    make_shaper('pei', zeta=zeta, omega_n=OMEGA_N, humps=3, vtol=vtol)
    omega_step = _fastest(lambda: make_shaper('pei', zeta=zeta, omega_n=OMEGA_N * 1.04,
                                              humps=3, vtol=vtol), 10 * repeat)
    return rows, {'conditions': one, 'newton_iteration': newton - tangent,
                  'tangent': tangent, 'check': check, 'omega_step': omega_step}


def _commit():
    try:
        return subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                              text=True, cwd=os.path.dirname(os.path.abspath(__file__)),
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return '?'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--repeat', type=int, default=20)
    args = parser.parse_args()
    load_start = os.getloadavg()[0]
    rows, single = run(args.repeat)
    print('# Exact PEI design after a small retune: warm start against cold\n')
    print(f'commit {_commit()}; load average {load_start:.2f} at the start, '
          f'{os.getloadavg()[0]:.2f} at the end; fastest of {args.repeat} runs\n')
    print('| humps | from (zeta, vtol) | step | cold: evaluations | warm: path, Newton '
          'iterations | solve cold / warm (ms) | design cold / warm (ms) | warm - cold |\n'
          '|---:|---|---|---:|---|---|---|---:|')
    worst = {2: 0.0, 3: 0.0}
    for row in rows:
        path = 'warm' if row['warm_used'] else f'cold ({row["fallback_evaluations"]} evals)'
        solve, design = row['solve_s'], row['design_s']
        if row['warm_used']:
            worst[row['humps']] = max(worst[row['humps']], solve[1], design[1])
        difference = '-' if row['difference'] is None else f'{row["difference"]:.1e}'
        zeta, vtol = row['base']
        print(f'| {row["humps"]} | ({zeta:g}, {vtol:g}) | {row["step"]} | '
              f'{row["cold_evaluations"]} | {path}, {row["iterations"]} | '
              f'{1e3 * solve[0]:.3f} / {1e3 * solve[1]:.3f} | '
              f'{1e3 * design[0]:.3f} / {1e3 * design[1]:.3f} | {difference} |')
    met = all(row['warm_used'] for row in rows if row['humps'] == 3) and \
        worst[3] <= TARGET_S
    print(f'\nwarm PEI-IS3 design (solve or make_shaper), slowest row: {1e3 * worst[3]:.3f} ms '
          f'(target {1e3 * TARGET_S:.1f} ms: {"met" if met else "NOT met"}); PEI-IS2: '
          f'{1e3 * worst[2]:.3f} ms')
    print(f'one evaluation of the three-hump conditions (cold): '
          f'{1e3 * single["conditions"]:.3f} ms; one warm Newton iteration (three humps): '
          f'{1e3 * single["newton_iteration"]:.3f} ms; its tangent (for the next start): '
          f'{1e3 * single["tangent"]:.3f} ms; the check against the cold choice: '
          f'{1e3 * single["check"]:.3f} ms; a step of omega_n alone (make_shaper, PEI-IS3, '
          f'perturbations cached): {1e3 * single["omega_step"]:.3f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
