#!/usr/bin/env python3
"""
The peis_shaper node against a passthrough under load, and the cost of each parameter call.

Issue 25. Three sections (``--only`` picks some):

- traffic: the default configuration (rate_hz 1000, QoS depth 10, 6 axes of
  Float64MultiArray fed at 1 kHz) in timer and in message mode, the node with each executor
  (events, the default, and single_threaded) and bench/passthrough_node.py alternating in the
  same run (reversed every other round), with ``--loops`` busy loops (two: bench/
  with_busy_loops.py's) running beside them at the priority of everything else, the driver
  included (nice 0): outputs received by the driver in the window (after 2 s of warm-up) and
  their ratio to the passthrough's of the same round (from the node's start, or with
  ``--settle-worker`` once its design worker has started), inputs lost before the node (its own
  count on /diagnostics), missed ticks (the node's count), the interval between outputs as
  the driver receives them, p50 / p99 / max. Target: received >= 0.95 x the passthrough's.
- params: timer mode at 1 kHz (fed at 100 Hz), a parameter call every 100 ms of each kind
  against a run without calls in the same round ('read': list + describe + get of every
  parameter, rqt_reconfigure opening the node; 'none': a set that designs nothing,
  publish_when_settled; 'cached': omega_n among four values, the design cache answers;
  'fresh': a new omega_n every call, PEI-IS2 (retimed from the design at another omega_n
  since the node's cache rescales; before, a design in the worker); 'zeta': a new zeta every
  call, a design in the worker): per call, the missed
  ticks (the node's count; over the rounds, and each round's with the standard error of the
  mean) and the CPU time of every thread of the node's process over the
  run without calls (from /proc/<pid>/task: the sample thread, the parameter thread, the
  executors' timer threads, Fast DDS's threads by name) and of the design worker. Targets:
  'none' <= 2 ms of node CPU and <= 0.5 missed ticks per call; 'fresh' <= 1 missed tick.
  ``--passthrough-params`` adds bench/passthrough_node.py (a plain rclpy node with one
  declared parameter) for no calls, 'read' and 'none': what rclpy's parameter services cost a
  1 kHz timer in any rclpy node, the floor of the 'none' target. ``--passthrough-tick-work-us``
  adds it burning more CPU per tick (the shaper's ticks cost about 55 us more).

- crossfade (no ROS): the thread CPU of a StreamingShaper step (6 axes, PEI-IS2 at 1 kHz)
  in the 100 steps after each of ten swaps 100 steps apart: what the sample thread pays for
  the replaced shapers still delivering their increments after a retune (bench_crossfade).

The node runs under bench/traced_shaper.py, which names its Python threads for /proc (and,
with ``--trace``, records the spans of the parameter path and profiles the parameter thread
with cProfile: ``--profile-out``). ``--baseline GIT_REF`` runs the node of another commit
alongside (git archive), alternating with this tree's. The load average is recorded with
every run. Usage:

    python bench/bench_load.py [--only traffic params crossfade] [--loops 2] [--rounds 2]
        [--seconds 10] [--params-seconds 10] [--baseline REF] [--trace] [--json FILE]
"""

import argparse
import contextlib
import json
import math
import os
import tempfile
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
from peis_ros.node.spinning import DEFAULT_EXECUTOR, EXECUTORS
from peis_ros.tools.domain_ids import reserved_domain_id
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray
from bench_node_harness import array_messages, Driver, load, machine  # noqa: I100
from bench_node_harness import passthrough_args, passthrough_options, percentiles
from bench_node_harness import random_walk, shaper_args, Target, twist_messages
from bench_node_harness import wait_exit_free
from bench_node_timer import export_tree, read_all, settle_children
from with_busy_loops import start_loops, stop_loops

MODES = ('timer', 'message')
RATE_HZ = 1000.0
CALL_PERIOD_S = 0.1
PARAMETER_CALLS = ('read', 'none', 'cached', 'fresh', 'zeta')
# --passthrough-params: the plain rclpy node (bench/passthrough_node.py: one declared
# parameter, its 1 kHz timer and its parameter services on one executor) answering the calls
# that design nothing: the floor every rclpy node pays per call.
PASSTHROUGH_LABEL = 'passthrough (rclpy)'
PASSTHROUGH_CALLS = (None, 'read', 'none')


# ----------------------------------------------------------------------------------------------
# Threads of a process.

def thread_cpu(pid):
    """Return {tid: (name, CPU seconds)} of every thread of process ``pid`` (schedstat, ns)."""
    threads = {}
    with contextlib.suppress(OSError):
        for tid in os.listdir(f'/proc/{pid}/task'):
            try:
                with open(f'/proc/{pid}/task/{tid}/comm') as comm:
                    name = comm.read().strip()
                with open(f'/proc/{pid}/task/{tid}/schedstat') as stat:
                    run_ns = int(stat.read().split()[0])
            except OSError:  # ended meanwhile
                continue
            threads[int(tid)] = (name, run_ns * 1e-9)
    return threads


def thread_sched(pid):
    """Return {tid: (name, run s, runqueue wait s, voluntary, involuntary switches)}."""
    threads = {}
    with contextlib.suppress(OSError):
        for tid in os.listdir(f'/proc/{pid}/task'):
            try:
                with open(f'/proc/{pid}/task/{tid}/comm') as comm:
                    name = comm.read().strip()
                with open(f'/proc/{pid}/task/{tid}/schedstat') as stat:
                    run_ns, wait_ns = (int(v) for v in stat.read().split()[:2])
                with open(f'/proc/{pid}/task/{tid}/status') as status:
                    switches = {k: int(v) for k, v in (line.split(':') for line in status
                                                       if 'ctxt_switches' in line)}
            except OSError:  # ended meanwhile
                continue
            threads[int(tid)] = (name, run_ns * 1e-9, wait_ns * 1e-9,
                                 switches.get('voluntary_ctxt_switches', 0),
                                 switches.get('nonvoluntary_ctxt_switches', 0))
    return threads


def sched_by_group(before, after, pid):
    """Return {group: [run s, wait s, voluntary, involuntary]} between two snapshots."""
    groups = {}
    for tid, (name, *values) in after.items():
        old = before.get(tid, (name, 0.0, 0.0, 0, 0))[1:]
        total = groups.setdefault(thread_group(name, tid, pid), [0.0, 0.0, 0, 0])
        for i, value in enumerate(values):
            total[i] += value - old[i]
    return groups


def thread_group(name, tid, pid):
    """Return the group a thread is counted in: its name, DDS threads by kind."""
    if tid == pid:
        return 'sample thread (main)'
    if name.startswith('dds.'):
        return 'dds.' + name.split('.')[1]  # dds.udp.7412 -> dds.udp
    if name in ('python', 'python3'):
        return 'unnamed (rclpy C++ threads: timers)'
    return name


def cpu_by_group(before, after, pid):
    """Return {group: CPU seconds used between two thread_cpu snapshots}."""
    groups = {}
    for tid, (name, seconds) in after.items():
        used = seconds - before.get(tid, (name, 0.0))[1]
        group = thread_group(name, tid, pid)
        groups[group] = groups.get(group, 0.0) + used
    return groups


# ----------------------------------------------------------------------------------------------
# Targets.

def make_target(kind, domain_id, mode, executor, prefix, root=None, input_type=None,
                depth=10, env=None, extra_parameters=0, tick_work_us=0.0):
    """Return a shaper (under traced_shaper.py: named threads) or passthrough target."""
    type_name = input_type or 'float64_multi_array'
    if kind == 'passthrough':
        return Target('passthrough', domain_id, passthrough_args(prefix), passthrough_options(
            mode, RATE_HZ, type_name=type_name, qos_depth=depth) + [
                '--executor', executor, '--extra-parameters', str(extra_parameters),
                '--tick-work-us', repr(tick_work_us)])
    Target.trace = True  # traced_shaper.py: its threads named; spans only with BENCH_TRACE
    try:
        target = Target('shaper', domain_id, shaper_args(
            mode, RATE_HZ, type_name=type_name, executor=executor, prefix=prefix,
            qos_depth=depth), root=root)
    finally:
        Target.trace = False
    target.env.update(env or {})
    return target


# ----------------------------------------------------------------------------------------------
# Traffic under load.

def traffic_trial(driver, domain_id, kind, executor, mode, seconds, root=None, label=None,
                  env=None, settle_s=0.0):
    """
    Drive one node at 1 kHz for 2 s + ``seconds``; return what it delivered.

    ``settle_s``: first wait up to that long for the node's children (its design worker) to
    stop using CPU (the steady state, after the worker's start), else measure from the start.
    """
    prefix = f'/ld_{kind}_{executor}_{mode}_{"b" if root else "t"}{"v" if env else ""}'
    warm_s = 2.0
    with make_target(kind, domain_id, mode, executor, prefix, root, env=env) as target:
        stream = driver.stream(Float64MultiArray, prefix, depth=10)
        driver.connect(stream, target)
        if settle_s:
            settle_children(driver, target, settle_s)
        count = int((warm_s + seconds) * RATE_HZ)
        make = array_messages(random_walk(min(count, 20000), 6, seed=6))
        warm = int(warm_s * RATE_HZ)
        marks = {}

        def mark(now):
            if 'start' not in marks and now >= warm_at:
                marks['sched'] = thread_sched(target.process.pid)
                marks['start'] = (time.perf_counter_ns(), target.cpu_seconds(),
                                  dict(driver.status.get(target.tick_status_name, (0, {}))[1]),
                                  dict(driver.status.get(target.status_name, (0, {}))[1]))

        warm_at = time.perf_counter() + warm_s
        stream.clear()
        send = driver.drive(stream, RATE_HZ, count, make, every=mark)
        end_ns, end_cpu = time.perf_counter_ns(), target.cpu_seconds()
        sched = sched_by_group(marks.get('sched', {}), thread_sched(target.process.pid),
                               target.process.pid)
        driver.spin(0.3)
        ticks = driver.fresh_status(target.tick_status_name, target=target)
        channel = driver.fresh_status(target.status_name, target=target)
        alive = target.running()
    wait_exit_free(driver, stream)
    start_ns, start_cpu, ticks0, channel0 = marks.get('start', (end_ns, end_cpu, {}, {}))
    # The window: from the due time of the first measured input to the last send.
    begin_ns = int(send[warm])
    window_ns = int(send[-1]) - begin_ns
    got = np.array(stream.times, dtype=np.int64)
    inside = got[(got >= begin_ns) & (got <= int(send[-1]) + 2_000_000)]
    # The node's diagnostics come once a second: the counts over the whole run (warm-up too).
    received_node = int(channel.get('received', 0))
    missed = int(ticks.get('missed_ticks', 0)) - int(ticks0.get('missed_ticks', 0))
    result = {
        'kind': label or kind, 'executor': executor,
        'mode': mode, 'seconds': window_ns * 1e-9,
        'expected': int(round(window_ns * 1e-9 * RATE_HZ)), 'received': int(len(inside)),
        'received_total': int(len(got)), 'sent': count,
        'lost_before_node': count - received_node,
        'missed_ticks': missed if mode == 'timer' else 0,
        'interval_us': percentiles(np.diff(inside), 1e-3),
        'cpu': (end_cpu - start_cpu) / max((end_ns - start_ns) * 1e-9, 1e-9),
        'driver_late_sends': int(np.count_nonzero(
            (send - send[0] - np.arange(count) * 1e9 / RATE_HZ) > 10e6)),
        'alive': alive, 'load': load(), 'time': time.strftime('%H:%M:%S'), 'sched': sched,
        'settled': bool(settle_s)}
    print(f'  traffic {result["kind"]} {result["executor"]} {mode}: received '
          f'{result["received"]} / {result["expected"]}, lost before node '
          f'{result["lost_before_node"]}, missed {result["missed_ticks"]}, interval '
          f'{"/".join(f"{v:.0f}" for v in result["interval_us"])} us, load '
          f'{result["load"]:.1f}', flush=True)
    return result


def bench_traffic(driver, domain_id, args, nodes):
    """Every mode and executor, passthrough and node(s) alternating per round; rows."""
    rows = []
    for mode in MODES:
        for executor in args.executors:
            runs = [('passthrough', None, 'passthrough', None, 'single_threaded')] + [
                ('shaper', root, label, env, executor) for root, label, env in nodes]
            if args.passthrough_events:
                runs.append(('passthrough', None, 'passthrough (events)', None, 'events'))
            for round_index in range(args.rounds):
                order = runs if round_index % 2 == 0 else runs[::-1]
                for kind, root, label, env, runs_on in order:
                    row = traffic_trial(driver, domain_id, kind, runs_on, mode, args.seconds,
                                        root, label, env, args.settle_worker)
                    row.update(round=round_index, group=executor)
                    rows.append(row)
    return rows


def traffic_table(rows):
    """Return the Markdown lines of the traffic rows: per round, ratios to the passthrough."""
    lines = ['| mode | node executor | node | round | received / expected | / passthrough '
             '| lost before the node | missed ticks | output interval p50 / p99 / max (us) | '
             'CPU (% core) | CPU per output (us) | sample thread run / runqueue wait / '
             'blocked (s) | load | target (>= 0.95 x) |',
             '|---|---|---|---:|---:|---:|---:|---:|---|---:|---:|---|---:|---|']
    for row in rows:
        base = next(r for r in rows if r['kind'] == 'passthrough' and r['mode'] == row['mode']
                    and r['group'] == row['group'] and r['round'] == row['round'])
        ratio = row['received'] / base['received'] if base['received'] else math.nan
        iv = row['interval_us']
        shaper = row['kind'].startswith('shaper')
        run, wait = row['sched'].get('sample thread (main)', [math.nan, math.nan])[:2]
        per_output = 1e6 * row['cpu'] * row['seconds'] / max(row['received'], 1)
        lines.append(
            f'| {row["mode"]} | {row["group"]} | {row["kind"]} | {row["round"]} | '
            f'{row["received"]} / {row["expected"]} | {ratio:.3f} | {row["lost_before_node"]} '
            f'| {row["missed_ticks"] if row["mode"] == "timer" else "-"} | {iv[0]:.0f} / '
            f'{iv[1]:.0f} / {iv[2]:.0f} | {100 * row["cpu"]:.0f} | {per_output:.0f} | '
            f'{run:.2f} / {wait:.2f} / {row["seconds"] - run - wait:.2f} | {row["load"]:.1f} | '
            + (('met' if ratio >= 0.95 else 'NOT met') if shaper else '-') + ' |')
    for mode in MODES:
        for group in dict.fromkeys(r['group'] for r in rows):
            mine = [r for r in rows if r['mode'] == mode and r['group'] == group]
            base = sum(r['received'] for r in mine if r['kind'] == 'passthrough')
            for label in dict.fromkeys(r['kind'] for r in mine if r['kind'] != 'passthrough'):
                got = sum(r['received'] for r in mine if r['kind'] == label)
                if base:
                    lines += ['', f'{mode}, {group}: {label} received {got / base:.3f} x the '
                              'passthrough over the rounds.']
    return lines


# ----------------------------------------------------------------------------------------------
# Per parameter call.

def call_maker(kind, rng):
    """Return a function giving the parameters of the next call of ``kind`` (None: read)."""
    step = [0]

    def nxt():
        step[0] += 1
        if kind == 'none':
            return [Parameter('publish_when_settled', value=bool(step[0] % 2))]
        if kind == 'cached':
            return [Parameter('omega_n', value=10.0 + step[0] % 4)]
        if kind == 'fresh':
            return [Parameter('omega_n', value=float(rng.uniform(9.0, 16.0)))]
        if kind == 'zeta':  # a fresh design every call (omega_n alone is retimed: rescaled)
            return [Parameter('zeta', value=float(rng.uniform(0.02, 0.08)))]
        return None
    return nxt


def params_trial(driver, domain_id, calls, seconds, executor, root=None, label=None,
                 env=None):
    """One 1 kHz timer run with a call of ``calls`` every 100 ms (None: no calls)."""
    passthrough = (label or '').startswith(PASSTHROUGH_LABEL)
    extra_parameters = int((env or {}).get('BENCH_EXTRA_PARAMETERS', 0))
    tick_work_us = float((env or {}).get('BENCH_TICK_WORK_US', 0.0))
    prefix = f'/pc_{"p" if passthrough else "b" if root else "t"}'
    trace_path = None
    with contextlib.ExitStack() as stack:
        target = make_target('passthrough' if passthrough else 'shaper', domain_id, 'timer',
                             executor, prefix, root, input_type='twist_stamped', depth=100,
                             env=env, extra_parameters=extra_parameters,
                             tick_work_us=tick_work_us)
        if Target.profile and not passthrough:
            handle, trace_path = tempfile.mkstemp(prefix='bench_load_trace_', suffix='.json')
            os.close(handle)
            target.env['BENCH_TRACE'] = trace_path
            target.env['BENCH_PROFILE'] = trace_path + '.prof'
        stack.enter_context(target)
        stream = driver.stream(TwistStamped, prefix, depth=1000, keep=False)
        driver.connect(stream, target)
        make = twist_messages(random_walk(1000, 6, seed=5, step=0.05))
        driver.drive(stream, 100.0, 100, make)
        client = AsyncParameterClient(driver.node,
                                      'passthrough' if passthrough else 'peis_shaper')
        driver.spin_until(client.services_are_ready, 15.0, 'parameter services', target)
        if calls in ('cached', 'fresh', 'zeta'):  # the worker warm (its first design: imports)
            future = client.set_parameters([Parameter('omega_n', value=12.5)])
            with contextlib.suppress(RuntimeError):  # a starved worker: measure regardless
                driver.spin_until(future.done, 30.0, 'the first design', target)
        settle_children(driver, target, 15.0)
        before = driver.fresh_status(target.tick_status_name, target=target)
        pid = target.process.pid
        threads_before, worker_before = thread_cpu(pid), target.children_cpu_seconds()
        started, wall_start = time.perf_counter(), time.time_ns()
        sent, answered, trips = [0], [0], []
        nxt = call_maker(calls, np.random.default_rng(11))
        due = [started + CALL_PERIOD_S]

        def done(future, at):
            answered[0] += 1
            trips.append(time.perf_counter() - at)

        def every(now):
            if calls is None or now < due[0]:
                return
            due[0] += CALL_PERIOD_S
            at = time.perf_counter()
            parameters = nxt()
            future = read_all(client) if parameters is None else \
                client.set_parameters(parameters)
            future.add_done_callback(lambda f, at=at: done(f, at))
            sent[0] += 1

        driver.drive(stream, 100.0, int(seconds * 100.0), make, every=every)
        driver.spin(0.3)
        wall, wall_end = time.perf_counter() - started, time.time_ns()
        threads_after, worker_after = thread_cpu(pid), target.children_cpu_seconds()
        after = driver.fresh_status(target.tick_status_name, target=target)
        alive = target.running()
    wait_exit_free(driver, stream)
    trace = profile = None
    if trace_path:
        with contextlib.suppress(OSError, ValueError):
            with open(trace_path) as file:
                trace = json.load(file)
        with contextlib.suppress(OSError):
            profile = trace_path + '.prof'
            os.path.getsize(profile)
        with contextlib.suppress(OSError):
            os.remove(trace_path)
    result = {'kind': label or 'shaper', 'calls': calls or '-', 'seconds': wall,
              'sent': sent[0], 'answered': answered[0],
              'round_trip_ms': percentiles(trips, 1e3),
              'missed_ticks': int(after['missed_ticks']) - int(before['missed_ticks']),
              'ticks': int(after['ticks']) - int(before['ticks']),
              'cpu_s': cpu_by_group(threads_before, threads_after, pid),
              'worker_cpu_s': worker_after - worker_before, 'alive': alive, 'load': load(),
              'time': time.strftime('%H:%M:%S'), 'profile': profile,
              'trace_summary': trace_summary(trace, sent[0] or int(wall / CALL_PERIOD_S),
                                             (wall_start, wall_end))}
    # The dict built outside the f-string: Python 3.12 tokenizes f-strings (PEP 701) and
    # pycodestyle then reads the spaces of `{ {...} }` as E201/E202.
    cpu_by_thread = {k: round(v, 3) for k, v in result['cpu_s'].items()}
    print(f'  params {result["kind"]} {result["calls"]}: sent {sent[0]}, missed '
          f'{result["missed_ticks"]}, cpu {sum(result["cpu_s"].values()):.3f} s '
          f'{cpu_by_thread}, worker '
          f'{result["worker_cpu_s"]:.3f}, load {result["load"]:.1f}', flush=True)
    return result


PHASE_EDGES_MS = (0.0, 2.0, 5.0, 20.0, 100.0)


def trace_summary(trace, calls, window=None):
    """
    Return, from a traced_shaper.py trace, the spans per call and the samples' cost by phase.

    Spans: per name, count, p50 and total duration per call (ms). Samples (every tick and
    input callback): by time since the latest parameter request reached rclpy's service
    (PHASE_EDGES_MS bins), the count and the mean thread CPU and wall time per callback (us):
    what a call costs the sample thread after it (a swapped shaper's crossfade, the GIL).
    ``window``: (start, end) on time.time_ns, the measured part of the run (the rest, the
    start-up and the warm-up, is left out).
    """
    if not trace:
        return None
    begin, end = window or (-math.inf, math.inf)
    spans = [s for s in trace.get('spans', []) if s[2] >= begin and s[3] <= end]
    per_call = max(calls, 1)
    summary = {'spans': {}, 'phases': []}
    for name in dict.fromkeys(s[0] for s in spans):
        durations = np.array([(s[3] - s[2]) * 1e-6 for s in spans if s[0] == name])
        cpu = np.array([s[4] * 1e-6 if len(s) > 4 else math.nan for s in spans
                        if s[0] == name])
        summary['spans'][name] = {'count': int(len(durations)),
                                  'p50_ms': float(np.median(durations)),
                                  'cpu_p50_ms': float(np.median(cpu)),
                                  'total_per_call_ms': float(durations.sum() / per_call),
                                  'cpu_per_call_ms': float(cpu.sum() / per_call)}
    starts = np.sort(np.array([s[2] for s in spans if s[0].startswith('rclpy service')],
                              dtype=np.float64))
    samples = np.array(trace.get('samples', []), dtype=np.float64).reshape(-1, 4)
    samples = samples[(samples[:, 0] >= begin) & (samples[:, 0] <= end)]
    if len(samples):
        since_ms = _since_ms(samples[:, 0], starts)
        for low, high in zip(PHASE_EDGES_MS[:-1], PHASE_EDGES_MS[1:]):
            mask = (since_ms >= low) & (since_ms < high)
            summary['phases'].append({
                'bin_ms': (low, high), 'count': int(mask.sum()),
                'cpu_us': float(samples[mask, 2].mean() * 1e-3) if mask.any() else math.nan,
                'wall_us': float(samples[mask, 1].mean() * 1e-3) if mask.any() else math.nan})
        summary['stalls'] = _stalls(samples, starts, spans)
    return summary


def _since_ms(times_ns, starts):
    """Return the ms since the latest of ``starts`` (or a virtual call every 100 ms)."""
    if not len(starts):
        return ((times_ns - times_ns[0]) * 1e-6) % (1e3 * CALL_PERIOD_S)
    index = np.searchsorted(starts, times_ns, side='right') - 1
    return np.where(index >= 0, (times_ns - starts[np.maximum(index, 0)]) * 1e-6, np.inf)


def _stalls(samples, starts, spans):
    """
    Return the ticks missed between tick callbacks (the node's grid) and what they overlap.

    A gap between two ticks' starts of more than 1.5 periods misses round(gap / period) - 1
    ticks; each gap is charged to the time since the latest request at its start, and to
    whether a garbage-collector pass or a parameter-thread span (a request, rclpy's set)
    overlaps it.
    """
    period_ns = 1e9 / RATE_HZ
    ticks = np.sort(samples[samples[:, 3] == 0, 0])
    gaps = np.diff(ticks)
    late = np.flatnonzero(gaps > 1.5 * period_ns)
    missed = np.rint(gaps[late] / period_ns) - 1
    begin, end = ticks[late], ticks[late + 1]
    since = _since_ms(begin, starts)
    result = {'ticks': int(len(ticks)), 'gaps': int(len(late)), 'missed': int(missed.sum()),
              'by_phase': [], 'overlap': {}}
    for low, high in zip(PHASE_EDGES_MS[:-1], PHASE_EDGES_MS[1:]):
        mask = (since >= low) & (since < high)
        result['by_phase'].append(int(missed[mask].sum()))
    kinds = {'gc': lambda name: name.startswith('gc '),
             'parameter thread': lambda name: name.startswith(('rclpy service', 'request'))}
    for what, match in kinds.items():
        chosen = [(s[2], s[3]) for s in spans if match(s[0])]
        if not chosen:
            result['overlap'][what] = 0
            continue
        low = np.array([c[0] for c in chosen])
        high = np.array([c[1] for c in chosen])
        order = np.argsort(low)
        low, high = low[order], np.maximum.accumulate(high[order])
        index = np.searchsorted(low, end, side='left') - 1
        hit = (index >= 0) & (high[np.maximum(index, 0)] > begin)
        result['overlap'][what] = int(missed[hit].sum())
    return result


def trace_tables(rows):
    """Return the Markdown lines of the traces of the params rows (``--trace``)."""
    traced = [row for row in rows if row.get('trace_summary')]
    if not traced:
        return []
    lines = ['', 'The parameter path, traced (bench/traced_shaper.py; spans nest: a service '
             "call holds rclpy's set, which holds the check and the apply):", '',
             '| node | calls | round | span | count | wall p50 (ms) | CPU p50 (ms) | wall '
             'per call (ms) | CPU per call (ms) |',
             '|---|---|---:|---|---:|---:|---:|---:|---:|']
    for row in traced:
        for name, span in row['trace_summary']['spans'].items():
            lines.append(f'| {row["kind"]} | {row["calls"]} | {row["round"]} | {name} | '
                         f'{span["count"]} | {span["p50_ms"]:.3f} | {span["cpu_p50_ms"]:.3f} | '
                         f'{span["total_per_call_ms"]:.3f} | {span["cpu_per_call_ms"]:.3f} |')
    bins = [f'{low:g}-{high:g} ms'
            for low, high in zip(PHASE_EDGES_MS[:-1], PHASE_EDGES_MS[1:])]
    lines += ['', 'The sample callbacks (ticks and inputs) by time since the latest parameter '
              'request: count, mean thread CPU / wall time per callback (us); without calls, '
              'since a virtual call every 100 ms:', '',
              '| node | calls | round | ' + ' | '.join(bins) + ' |',
              '|---|---|---:|' + '---|' * len(bins)]
    for row in traced:
        cells = [f'{p["count"]}: {p["cpu_us"]:.0f} / {p["wall_us"]:.0f}'
                 for p in row['trace_summary']['phases']]
        lines.append(f'| {row["kind"]} | {row["calls"]} | {row["round"]} | '
                     + ' | '.join(cells) + ' |')
    lines += ['', 'Ticks missed between tick callbacks (gaps of more than 1.5 periods), by time '
              'since the latest request, and those in gaps that a garbage-collector pass or a '
              'parameter-thread span overlaps:', '',
              '| node | calls | round | ticks | gaps | missed | ' + ' | '.join(bins)
              + ' | overlapping gc | overlapping the parameter thread |',
              '|---|---|---:|---:|---:|---:|' + '---:|' * len(bins) + '---:|---:|']
    for row in traced:
        stalls = row['trace_summary'].get('stalls')
        if not stalls:
            continue
        lines.append(f'| {row["kind"]} | {row["calls"]} | {row["round"]} | {stalls["ticks"]} | '
                     f'{stalls["gaps"]} | {stalls["missed"]} | '
                     + ' | '.join(str(n) for n in stalls['by_phase'])
                     + f' | {stalls["overlap"]["gc"]} | '
                     f'{stalls["overlap"]["parameter thread"]} |')
    return lines


def bench_params(driver, domain_id, args, nodes):
    """Per round and node: a run without calls, then one per kind of call; rows."""
    rows = []
    for round_index in range(args.rounds):
        order = nodes if round_index % 2 == 0 else nodes[::-1]
        for calls in (None,) + tuple(args.calls):
            for root, label, env in order:
                if label.startswith(PASSTHROUGH_LABEL) and calls not in PASSTHROUGH_CALLS:
                    continue
                row = params_trial(driver, domain_id, calls, args.params_seconds,
                                   args.params_executor, root, label, env)
                row['round'] = round_index
                rows.append(row)
    return rows


def params_table(rows):
    """Return the Markdown lines: per node and kind, the excess per call over no calls."""
    groups = sorted({g for row in rows for g in row['cpu_s']})
    lines = ['| node | calls | runs | calls sent / answered | round trip p50 / max (ms) | '
             'missed ticks per call over no calls | by round (standard error) | '
             'node CPU per call (ms) | '
             + ' | '.join(f'{g} (ms)' for g in groups) + ' | design worker (ms) | load |',
             '|---|---|---:|---|---|---:|---|---:|' + '---:|' * len(groups) + '---:|---:|']
    for label in dict.fromkeys(row['kind'] for row in rows):
        quiet = {row['round']: row for row in rows if row['kind'] == label
                 and row['calls'] == '-'}
        for calls in ('-',) + PARAMETER_CALLS:
            runs = [row for row in rows if row['kind'] == label and row['calls'] == calls]
            if not runs:
                continue
            sent = sum(row['sent'] for row in runs)
            loads = ', '.join(f'{row["load"]:.1f}' for row in runs)
            if calls == '-':
                total = sum(sum(row['cpu_s'].values()) for row in runs)
                seconds = sum(row['seconds'] for row in runs)
                missed = sum(row['missed_ticks'] for row in runs)
                lines.append(
                    f'| {label} | none (per 100 ms) | {len(runs)} | - | - | '
                    f'{missed * CALL_PERIOD_S / seconds:.3f} | - | '
                    f'{1e3 * total * CALL_PERIOD_S / seconds:.2f} | '
                    + ' | '.join(f'{1e3 * CALL_PERIOD_S * sum(r["cpu_s"].get(g, 0) for r in runs) / seconds:.2f}'  # noqa: E501
                                 for g in groups)
                    + f' | {1e3 * CALL_PERIOD_S * sum(r["worker_cpu_s"] for r in runs) / seconds:.2f} | {loads} |')  # noqa: E501
                continue

            def over_quiet(value, row):
                # Over the run without calls of the same round, scaled to this run's length.
                quiet_row = quiet[row['round']]
                return value(row) - value(quiet_row) * row['seconds'] / quiet_row['seconds']

            def excess(value):
                return sum(over_quiet(value, row) for row in runs) / max(sent, 1)
            # Each round's missed ticks per call: their spread says what a mean resolves.
            by_round = [over_quiet(lambda r: r['missed_ticks'], row) / max(row['sent'], 1)
                        for row in runs]
            spread = ', '.join(f'{value:+.2f}' for value in by_round)
            if len(by_round) > 1:
                spread += f' ({np.std(by_round, ddof=1) / math.sqrt(len(by_round)):.2f})'
            trip = [row['round_trip_ms'] for row in runs]
            lines.append(
                f'| {label} | {calls} | {len(runs)} | {sent} / '
                f'{sum(row["answered"] for row in runs)} | '
                f'{np.median([t[0] for t in trip]):.1f} / {max(t[2] for t in trip):.1f} | '
                f'{excess(lambda r: r["missed_ticks"]):+.3f} | {spread} | '
                f'{1e3 * excess(lambda r: sum(r["cpu_s"].values())):+.2f} | '
                + ' | '.join(f'{1e3 * excess(lambda r, g=g: r["cpu_s"].get(g, 0.0)):+.2f}'
                             for g in groups)
                + f' | {1e3 * excess(lambda r: r["worker_cpu_s"]):+.2f} | {loads} |')
    return lines


# ----------------------------------------------------------------------------------------------
# The sample thread's share of a retune: the old shapers' segments (core, no ROS).

def bench_crossfade(args):
    """
    Return the cost of a StreamingShaper step (6 axes, 1 kHz) against the segments in flight.

    The default shaper (PEI-IS2 at 2 Hz, exact) and one at 1.1 x omega_n alternate, swapped
    every 100 steps (a retune every 100 ms at 1 kHz) of a random walk, as the node swaps them
    at a retune: a replaced shaper's segment keeps delivering its increments for its span
    (0.75 s), so with a retune every 100 ms about seven are in flight. Rows: the thread CPU
    of the swap and per step in the 100 steps after it, for swaps 1 to 10, then steady
    again once every segment has ended.
    """
    from peis_ros.config.plan import ShaperConfig
    from peis_ros.core.streaming import StreamingShaper
    from peis_ros.node.design_worker import DesignCache
    cache = DesignCache(1.0 / RATE_HZ)
    config = ShaperConfig(shaper='pei', humps=2, zeta=0.05, omega_n=4 * math.pi, vtol=0.05,
                          design='exact', discretization='exact', enabled=True)
    first, second = (cache.design(c).discrete for c in
                     (config, config._replace(omega_n=1.1 * config.omega_n)))
    walk = random_walk(20000, 6, seed=3)
    rows = []
    for repeat in range(args.rounds):
        shaper = StreamingShaper(first, 1.0 / RATE_HZ, n_axes=6, initial=walk[0])
        k = 0

        def steps(count):
            nonlocal k
            start = time.thread_time_ns()
            for row in walk[k:k + count]:
                shaper.step(row)
            k += count
            return (time.thread_time_ns() - start) * 1e-3 / count
        row = {'repeat': repeat, 'steady_us': steps(2000), 'swaps': []}
        for swap in range(10):
            start = time.thread_time_ns()
            shaper.set_shaper(second if swap % 2 == 0 else first)
            swap_us = (time.thread_time_ns() - start) * 1e-3
            row['swaps'].append((swap_us, steps(100)))
        steps(1000)  # the last segments end within their span (751 steps)
        row['after_us'] = steps(2000)
        rows.append(row)
        print(f'  crossfade {repeat}: steady {row["steady_us"]:.1f} us/step, after swaps '
              + ', '.join(f'{s[1]:.1f}' for s in row['swaps']), flush=True)
    return rows


def crossfade_table(rows):
    """Return the Markdown lines of bench_crossfade's rows (medians over the repeats)."""
    lines = ['| | steady | ' + ' | '.join(f'swap {i + 1}' for i in range(10))
             + ' | steady again |', '|---|---:|' + '---:|' * 11]
    step = [float(np.median([r['swaps'][i][1] for r in rows])) for i in range(10)]
    swap = [float(np.median([r['swaps'][i][0] for r in rows])) for i in range(10)]
    steady = float(np.median([r['steady_us'] for r in rows]))
    after = float(np.median([r['after_us'] for r in rows]))
    lines.append(f'| step CPU (us), the 100 steps after | {steady:.1f} | '
                 + ' | '.join(f'{v:.1f}' for v in step) + f' | {after:.1f} |')
    lines.append('| the swap itself (us) | - | ' + ' | '.join(f'{v:.0f}' for v in swap)
                 + ' | - |')
    return lines


# ----------------------------------------------------------------------------------------------

def main():
    """Run the sections beside the busy loops; print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--only', nargs='+', choices=('traffic', 'params', 'crossfade'),
                        default=['traffic', 'params', 'crossfade'])
    parser.add_argument('--loops', type=int, default=2,
                        help='busy loops beside the traffic section (default 2)')
    parser.add_argument('--params-loops', type=int, default=0,
                        help='busy loops beside the params section (default 0)')
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='measured seconds of each traffic run (after 2 s warm-up)')
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS,
                        default=[DEFAULT_EXECUTOR] + [e for e in EXECUTORS
                                                      if e != DEFAULT_EXECUTOR])
    parser.add_argument('--params-seconds', type=float, default=10.0)
    parser.add_argument('--params-executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR)
    parser.add_argument('--calls', nargs='+', choices=PARAMETER_CALLS,
                        default=list(PARAMETER_CALLS))
    parser.add_argument('--baseline', metavar='GIT_REF',
                        help="also run this commit's node (git archive), alternating")
    parser.add_argument('--switch-interval-variant', type=float, nargs='+', metavar='S',
                        help="also run this tree's node with the interpreter's switch "
                             'interval set to S seconds (the node sets 2e-4)')
    parser.add_argument('--passthrough-params', action='store_true',
                        help='params: also bench/passthrough_node.py (a plain rclpy node, '
                        'timer and parameter services on one executor) for the calls that '
                        'design nothing: the floor of a parameter call in rclpy')
    parser.add_argument('--passthrough-extra-parameters', type=int, nargs='+', metavar='N',
                        help='params: also the passthrough with N more declared parameters')
    parser.add_argument('--passthrough-tick-work-us', type=float, nargs='+', metavar='US',
                        help='params: also the passthrough burning US of CPU per tick (the '
                             "shaper's tick costs about 55 us more than the passthrough's)")
    parser.add_argument('--parameter-nice-variant', type=int, nargs='+', metavar='NICE',
                        help='also this tree with its parameter thread at each niceness')
    parser.add_argument('--inline-parameters-variant', action='store_true',
                        help='also this tree with its parameter services served by the '
                        "samples' executor (as a plain rclpy node's), not a thread")
    parser.add_argument('--no-worker-variant', action='store_true',
                        help="also run this tree's node without starting its design worker "
                             '(started by the first design instead)')
    parser.add_argument('--settle-worker', type=float, default=0.0, metavar='S',
                        help="traffic: wait up to S s for the node's design worker to stop "
                             'using CPU before each run (the steady state); default 0: '
                             'measure from the start, as bench_node.py workloads do')
    parser.add_argument('--passthrough-events', action='store_true',
                        help='also run the passthrough with the events executor')
    parser.add_argument('--trace', action='store_true',
                        help='params: trace the parameter path and cProfile the parameter '
                             'thread (bench/traced_shaper.py)')
    parser.add_argument('--profile-out', help='params --trace: keep the cProfile stats of '
                                              'the last run of each kind in this folder')
    parser.add_argument('--json', help='also write the raw results to this file')
    args = parser.parse_args()
    Target.profile = args.trace
    facts = machine()
    print('# peis_shaper under load and per parameter call (bench/bench_load.py)\n')
    print(', '.join(f'{k} {v}' for k, v in facts.items()))
    print(f'start {time.strftime("%H:%M:%S")}, load average '
          f'{", ".join(f"{x:.2f}" for x in os.getloadavg())}\n', flush=True)
    results = {'machine': facts, 'args': vars(args), 'load_start': os.getloadavg()}
    tables = []
    with contextlib.ExitStack() as stack:
        nodes = [(None, 'shaper', None)]
        if args.baseline:
            root = stack.enter_context(tempfile.TemporaryDirectory(prefix='peis_baseline_'))
            export_tree(args.baseline, root)
            nodes.append((root, f'shaper @ {args.baseline}', None))
        if args.passthrough_params:
            nodes.append((None, PASSTHROUGH_LABEL, None))
        for extra in args.passthrough_extra_parameters or ():
            nodes.append((None, f'{PASSTHROUGH_LABEL}, {extra} more parameters',
                          {'BENCH_EXTRA_PARAMETERS': str(extra)}))
        for work_us in args.passthrough_tick_work_us or ():
            nodes.append((None, f'{PASSTHROUGH_LABEL}, {work_us:g} us more per tick',
                          {'BENCH_TICK_WORK_US': repr(work_us)}))
        for nice in args.parameter_nice_variant or ():
            nodes.append((None, f'shaper, parameter thread nice {nice}',
                          {'BENCH_PARAMETER_NICE': str(nice)}))
        if args.inline_parameters_variant:
            nodes.append((None, 'shaper, parameters in the sample executor',
                          {'BENCH_INLINE_PARAMETERS': '1'}))
        if args.no_worker_variant:
            nodes.append((None, 'shaper, worker not started', {'BENCH_NO_WORKER_START': '1'}))
        for seconds in args.switch_interval_variant or ():
            nodes.append((None, f'shaper, switch interval {1e3 * seconds:g} ms',
                          {'BENCH_SWITCH_INTERVAL_S': repr(seconds)}))
        domain_id = stack.enter_context(reserved_domain_id())
        driver = Driver(domain_id)
        stack.callback(driver.close)
        if 'crossfade' in args.only:
            rows = results['crossfade'] = bench_crossfade(args)
            tables.append(('The sample thread after retunes: StreamingShaper steps (6 axes, '
                           'PEI-IS2, a swap every 100 steps)', crossfade_table(rows)))
        for section in ('traffic', 'params'):
            if section not in args.only:
                continue
            count = args.loops if section == 'traffic' else args.params_loops
            loops = start_loops(count)
            try:
                if section == 'traffic':
                    rows = bench_traffic(driver, domain_id, args, nodes)
                else:
                    rows = bench_params(driver, domain_id, args, nodes)
            finally:
                cpu = stop_loops(loops)
            results[section] = rows
            results[f'{section}_loops_cpu_s'] = cpu
            title = (f'Traffic at 1 kHz beside {count} busy loops' if section == 'traffic'
                     else f'Per parameter call at 1 kHz beside {count} busy loops')
            table = traffic_table(rows) if section == 'traffic' else \
                params_table(rows) + trace_tables(rows)
            tables.append((f'{title} (their CPU s: {", ".join(f"{c:.0f}" for c in cpu)})',
                           table))
            if section == 'params' and args.profile_out:
                keep_profiles(rows, args.profile_out)
    results['load_end'] = os.getloadavg()
    print()
    for title, lines in tables:
        print(f'## {title}\n')
        print('\n'.join(lines))
        print()
    print(f'end {time.strftime("%H:%M:%S")}, load average '
          f'{", ".join(f"{x:.2f}" for x in os.getloadavg())}')
    if args.json:
        with open(args.json, 'w') as out:
            json.dump(results, out, indent=1, default=str)


def keep_profiles(rows, folder):
    """Move the cProfile stats of the last run of each node and kind into ``folder``."""
    os.makedirs(folder, exist_ok=True)
    for row in rows:
        if row.get('profile') and os.path.exists(row['profile']):
            name = f'{row["kind"].replace(" ", "").replace("@", "_")}_{row["calls"]}.prof'
            os.replace(row['profile'], os.path.join(folder, name.replace('-', 'nocalls')))


Target.profile = False

if __name__ == '__main__':
    main()
