#!/usr/bin/env python3
"""
Run a command with busy loops beside it: the test suite on a loaded machine (make test-busy).

Starts ``--loops`` processes that spin (a Python ``while True: pass``) at the priority this
script runs at (the command's: they compete with it as equals), runs the command, then ends
the loops by their PIDs and reports the CPU time each got (they really ran) and the load
average before and after. The exit status is the command's.

    python bench/with_busy_loops.py [--loops 2] -- COMMAND [ARGS...]
"""

import argparse
import os
import signal
import subprocess
import sys
import time

SPIN = 'while True:\n    pass\n'


def start_loops(count, new_session=True):
    """
    Start ``count`` busy loops, each in a session of its own; return the Popens.

    ``new_session=False`` keeps them in the caller's session: with Linux's autogroup the CPU is
    shared between sessions first, so only loops in the same session compete with the caller's
    processes thread for thread (as the processes of one ``make test`` or one launch do).
    """
    return [subprocess.Popen([sys.executable, '-c', SPIN], start_new_session=new_session)
            for _ in range(count)]


def stop_loops(loops):
    """End the loops by PID; return the CPU seconds (user + system) each had."""
    cpu = []
    for loop in loops:
        if loop.poll() is None:
            os.kill(loop.pid, signal.SIGTERM)
        _, _, usage = os.wait4(loop.pid, 0)
        loop.returncode = -signal.SIGTERM
        cpu.append(usage.ru_utime + usage.ru_stime)
    return cpu


def main(args=None):
    """Run the command beside the loops; return its exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loops', type=int, default=2, help='busy loops (default 2)')
    parser.add_argument('command', nargs=argparse.REMAINDER)
    options = parser.parse_args(args)
    command = options.command[1:] if options.command[:1] == ['--'] else options.command
    if not command:
        parser.error('no command given')
    load_before = os.getloadavg()[0]
    loops = start_loops(options.loops)
    start = time.monotonic()
    try:
        status = subprocess.call(command)
    finally:
        cpu = stop_loops(loops)
    wall = time.monotonic() - start
    print(f'with_busy_loops: {" ".join(command)}: status {status} in {wall:.0f} s beside '
          f'{len(loops)} busy loops (CPU s each: {", ".join(f"{c:.0f}" for c in cpu)}); '
          f'load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after',
          flush=True)
    return status


if __name__ == '__main__':
    sys.exit(main())
