#!/usr/bin/env python3
"""
In-process cost of the peis_shaper node's message callback, and of an idle executor pass.

What a message costs inside the process, without the transport: the shaper node (message
mode, 1 kHz, the default PEI-IS2, 6 axes, every message a new random value) is driven by
calling its subscription callback directly, and each stage is timed in turn on the same
message (interleaved, as in the node: decode, shaper step, encode, publish); the passthrough
node's callback (bench/passthrough_node.py: republish the message) is timed the same way.
Then each node's rclpy SingleThreadedExecutor is given ``spin_once(timeout_sec=0)`` with
nothing ready: the per-wake-up cost of walking the node's entities, which are counted. Two
costs behind the node's design choices are timed too: a dropped (NaN) message through the
node's callback, whose warning the node throttles itself, against one call of rclpy's own
throttled logger (what the node called per bad message before); and a full pass of Python's
cyclic garbage collector over everything built so far, before and after ``gc.freeze()``
(what the node's ``main`` does after start-up).

Both nodes live in one rclpy context, discovery on loopback only, on a ROS_DOMAIN_ID reserved
with peis_ros/domain_ids.py; nothing leaves the process (no subscriber is connected). About
20 s. docs/benchmarks.md quotes the result.

Usage: python bench/bench_callbacks.py [--messages N] [--repeat R]
"""

import argparse
import gc
import os
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np  # noqa: E402
from peis_ros.domain_ids import reserved_domain_id  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
N_AXES = 6
RATE_HZ = 1000.0


def _messages(count, seed):
    from std_msgs.msg import Float64MultiArray
    rng = np.random.default_rng(seed)
    messages = []
    for values in rng.uniform(-1.0, 1.0, (count, N_AXES)):
        msg = Float64MultiArray()
        msg.data = values.tolist()
        messages.append(msg)
    return messages


def shaper_stages(node, messages):
    """Return mean us per message of decode, step, encode, publish and their sum."""
    channel = node._channels[0]
    codec, publisher = channel.codec, channel.publisher
    clock = time.perf_counter_ns
    totals = np.zeros(4)
    for msg in messages:
        t0 = clock()
        values = codec.decode(msg)
        t1 = clock()
        output = channel.stream.step(values)
        t2 = clock()
        out = codec.encode(output, None)
        t3 = clock()
        publisher.publish(out)
        t4 = clock()
        totals += (t1 - t0, t2 - t1, t3 - t2, t4 - t3)
    stages = totals / len(messages) / 1e3
    return dict(zip(('decode', 'step', 'encode', 'publish'), stages), staged=stages.sum())


def callback_us(callback, messages):
    """Return the mean us per call of ``callback(msg)``."""
    start = time.perf_counter()
    for msg in messages:
        callback(msg)
    return (time.perf_counter() - start) / len(messages) * 1e6


def idle_spin_us(node, passes):
    """Return (entities, mean us of an idle spin_once) for ``node`` in its own executor."""
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        for _ in range(200):
            executor.spin_once(timeout_sec=0)
        start = time.perf_counter()
        for _ in range(passes):
            executor.spin_once(timeout_sec=0)
        seconds = time.perf_counter() - start
    finally:
        executor.remove_node(node)
        executor.shutdown()
    entities = {'subscriptions': len(list(node.subscriptions)),
                'timers': len(list(node.timers)), 'services': len(list(node.services)),
                'waitables': len(list(node.waitables))}
    return entities, seconds / passes * 1e6


def gc_pass_ms():
    """Return the ms of a full collection before and after gc.freeze() (then unfrozen)."""
    gc.collect()
    start = time.perf_counter()
    gc.collect()
    before = (time.perf_counter() - start) * 1e3
    gc.freeze()
    try:
        start = time.perf_counter()
        gc.collect()
        after = (time.perf_counter() - start) * 1e3
    finally:
        gc.unfreeze()
    return {'full gc pass (ms), everything built so far': before,
            'full gc pass (ms), after gc.freeze()': after}


def run(args):
    import rclpy
    from rclpy.parameter import Parameter
    from peis_ros.shaper_node import ShaperNode
    sys.path.insert(0, HERE)
    from passthrough_node import PassthroughNode

    rclpy.init()
    shaper = passthrough = None
    try:
        shaper = ShaperNode(parameter_overrides=[
            Parameter('mode', value='message'), Parameter('rate_hz', value=RATE_HZ)])
        passthrough = PassthroughNode('message', RATE_HZ, 'float64_multi_array', 10)
        channel = shaper._channels[0]
        rows = {'shaper': [], 'passthrough': [], 'stages': []}
        warm = _messages(1000, seed=0)
        for msg in warm:  # the first message starts the stream at rest; then it moves
            shaper._on_input(channel, msg)
        for repeat in range(args.repeat):
            messages = _messages(args.messages, seed=repeat + 1)
            rows['stages'].append(shaper_stages(shaper, messages))
            rows['shaper'].append(
                callback_us(lambda msg: shaper._on_input(channel, msg), messages))
            rows['passthrough'].append(callback_us(passthrough._on_message, messages))
        spins = {'shaper': idle_spin_us(shaper, args.passes),
                 'passthrough': idle_spin_us(passthrough, args.passes)}
        bad = _messages(args.bad, seed=99)
        for msg in bad:
            msg.data[0] = float('nan')
        logger = shaper.get_logger()
        costs = {
            'dropped message, node throttle':
                callback_us(lambda msg: shaper._on_input(channel, msg), bad),
            'rclpy logger, throttled (one call)': callback_us(
                lambda msg: logger.warn('dropped a message', throttle_duration_sec=5.0), bad),
        }
        costs.update(gc_pass_ms())
    finally:
        if passthrough is not None:
            passthrough.destroy_node()
        if shaper is not None:
            shaper.destroy_node()
        rclpy.try_shutdown()
    return rows, spins, costs


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--messages', type=int, default=10000, help='messages per repeat')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--passes', type=int, default=5000, help='idle spin_once calls')
    parser.add_argument('--bad', type=int, default=1000, help='NaN messages and logger calls')
    args = parser.parse_args()
    with reserved_domain_id() as domain_id:
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        rows, spins, costs = run(args)
    print('# In-process callback cost, message mode, 6 axes, PEI-IS2 at 1 kHz\n')
    print(f'{args.repeat} repeats of {args.messages} messages (a new random value each); '
          'median of the repeats, us per message\n')
    print('| stage | shaper (us) |\n|---|---:|')
    for stage in ('decode', 'step', 'encode', 'publish', 'staged'):
        values = [row[stage] for row in rows['stages']]
        label = 'sum of the stages' if stage == 'staged' else stage
        print(f'| {label} | {np.median(values):.1f} |')
    shaper_us = float(np.median(rows['shaper']))
    passthrough_us = float(np.median(rows['passthrough']))
    print(f'| whole callback (`_on_input`) | {shaper_us:.1f} |')
    print(f'\npassthrough callback (republish): {passthrough_us:.1f} us; shaper - passthrough: '
          f'{shaper_us - passthrough_us:+.1f} us\n')
    print('| node | subscriptions | timers | services | QoS-event handlers (waitables) | '
          'idle spin_once (us) |\n|---|---:|---:|---:|---:|---:|')
    for name, (entities, us) in spins.items():
        print(f'| {name} | {entities["subscriptions"]} | {entities["timers"]} | '
              f'{entities["services"]} | {entities["waitables"]} | {us:.0f} |')
    print(f'\n| cost ({args.bad} calls; a gc pass once) | value |\n|---|---:|')
    for label, value in costs.items():
        unit = '' if '(ms)' in label else ' us'
        print(f'| {label} | {value:.1f}{unit} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
