#!/usr/bin/env python3
"""
Summarize a mutmut run: mutants killed, survived, timed out... per module, and the kill rate.

Reads ``mutmut results --all true`` (run from the project root, after ``mutmut run``) and
prints a Markdown table (docs/mutation.md), then every survivor's name for triage
(``mutmut show NAME`` prints its diff).

    python bench/mutation_summary.py [--mutmut .venv/bin/mutmut]
"""

import argparse
import collections
import subprocess
import sys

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


def main(args=None):
    """Print the per-module table and the survivors."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mutmut', default='mutmut')
    options = parser.parse_args(args)
    out = subprocess.run([options.mutmut, 'results', '--all', 'true'], check=True,
                         capture_output=True, text=True).stdout
    modules, survivors = parse(out.splitlines())
    print('| module | mutants | run | killed | survived | other | kill rate (of run) |')
    print('| --- | ---: | ---: | ---: | ---: | ---: | ---: |')
    for module, counts in sorted(modules.items()):
        total = sum(counts.values())
        run = total - counts['not checked']
        killed = sum(counts[k] for k in KILLED)
        other = run - killed - counts['survived']
        rate = f'{100.0 * killed / run:.1f} %' if run else '-'
        print(f'| {module} | {total} | {run} | {killed} | {counts["survived"]} | {other} | '
              f'{rate} |')
    print()
    print(f'{len(survivors)} survivors:')
    for name in survivors:
        print(f'  {name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
