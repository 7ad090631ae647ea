#!/usr/bin/env python3
"""
Summarize a mutmut run: mutants killed, survived, timed out... per module, and the kill rate.

Reads ``mutmut results --all true`` in each module's work directory ``mutants/<module>/``
(bench/mutation_run.py) and prints a Markdown table (docs/mutation.md) with the wall time and
load average of each module's runs, then every survivor's name for triage (``mutmut show
NAME``, run in that directory, prints its diff).

    python bench/mutation_summary.py [--mutmut .venv/bin/mutmut] [MODULE...]
"""

import argparse
import collections
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORK = os.path.join(REPO, 'mutants')

# mutmut's verdicts that count as killed: a test failed, or the mutant hung / crashed the run.
KILLED = ('killed', 'timeout', 'segfault')


def parse(lines):
    """Return {module: Counter(status)} and the survivors from mutmut's result lines."""
    modules = collections.defaultdict(collections.Counter)
    survivors = []
    for line in lines:
        name, sep, status = line.strip().rpartition(': ')
        if not sep or '__mutmut_' not in name:
            continue
        module = name.split('.x')[0]
        modules[module][status] += 1
        if status == 'survived':
            survivors.append(name)
    return modules, survivors


def runs(work):
    """Return (total wall time in s, 'load a-b') of the runs logged in ``work``/runs.log."""
    try:
        with open(os.path.join(work, 'runs.log')) as log:
            lines = log.read().split('\n')
    except FileNotFoundError:
        return 0.0, '-'
    wall, loads = 0.0, []
    for line in lines:
        words = line.split()
        if 'wall' in words:
            wall += float(words[words.index('wall') + 1])
            at = words.index('load')
            loads += [float(words[at + 1]), float(words[at + 3])]
    return wall, f'{min(loads):.1f}-{max(loads):.1f}' if loads else '-'


def main(args=None):
    """Print the per-module table and the survivors."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mutmut', default='mutmut')
    parser.add_argument('modules', nargs='*', help='default: every work directory in mutants/')
    options = parser.parse_args(args)
    mutmut = os.path.abspath(options.mutmut) if os.sep in options.mutmut else options.mutmut
    names = options.modules or sorted(
        name for name in os.listdir(WORK) if os.path.isdir(os.path.join(WORK, name, 'mutants')))
    print('| module | mutants | run | killed | survived | other | kill rate (of run) | '
          'wall time | load |')
    print('| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |')
    survivors_by_module = {}
    for name in names:
        work = os.path.join(WORK, name)
        if not os.path.isdir(os.path.join(work, 'mutants')):
            print(f'| peis_ros.{name} | - | 0 | - | - | - | not run | - | - |')
            continue
        out = subprocess.run([mutmut, 'results', '--all', 'true'], check=True, cwd=work,
                             capture_output=True, text=True).stdout
        modules, survivors = parse(out.splitlines())
        survivors_by_module[name] = survivors
        wall, load = runs(work)
        for module, counts in sorted(modules.items()):
            total = sum(counts.values())
            run = total - counts['not checked']
            killed = sum(counts[k] for k in KILLED)
            other = run - killed - counts['survived']
            rate = f'{100.0 * killed / run:.1f} %' if run else '-'
            print(f'| {module} | {total} | {run} | {killed} | {counts["survived"]} | '
                  f'{other} | {rate} | {wall / 60:.0f} min | {load} |')
    for name, survivors in survivors_by_module.items():
        print()
        print(f'{len(survivors)} survivors of {name} (mutants/{name}/: mutmut show NAME):')
        for survivor in survivors:
            print(f'  {survivor}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
