#!/usr/bin/env python3
"""
The baseline of bench/bench_node.py: an rclpy node that subscribes and republishes.

What every user has without the shaper: ``--mode message`` republishes each input message as
it arrives; ``--mode timer`` republishes the latest input every ``1 / --rate-hz`` (a
TwistStamped is stamped with the tick's time first, so tick intervals can be read from the
output). Nothing else runs on the data path. Like peis_shaper it publishes /diagnostics at
1 Hz (one status, keys ``received``, ``published``, ``ticks``, ``missed_ticks``) so that the
benchmark reads both nodes the same way; missed ticks are counted as in peis_shaper (periods
of the timer's grid without a tick, on the steady clock).

``--executor events`` spins it with rclpy's EventsExecutor (in spin_once loops, as peis_shaper
does) instead of rclpy.spin's single-threaded executor.

Usage: python bench/passthrough_node.py [--mode timer|message] [--rate-hz HZ]
       [--type float64_multi_array|twist_stamped] [--qos-depth N] [--extra-parameters N]
       [--tick-work-us US] [--executor single_threaded|events] [--ros-args ...]
"""

import argparse
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

TYPES = {'float64_multi_array': Float64MultiArray, 'twist_stamped': TwistStamped}


class PassthroughNode(Node):
    """Subscribe to ``setpoint``, republish on ``setpoint_shaped`` (at once or on a timer)."""

    def __init__(self, mode: str, rate_hz: float, type_name: str, qos_depth: int,
                 extra_parameters: int = 0, tick_work_us: float = 0.0):
        super().__init__('passthrough')
        qos = QoSProfile(depth=qos_depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        message_type = TYPES[type_name]
        self._stamped = message_type is TwistStamped
        self._publisher = self.create_publisher(message_type, 'setpoint_shaped', qos)
        callback = self._on_message if mode == 'message' else self._on_latest
        self._subscription = self.create_subscription(message_type, 'setpoint', callback, qos)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Unused: the parameter bench_load.py's calls that change nothing set on both nodes
        # (the peis_shaper parameter of the same name), so that the two answer the same call.
        self.declare_parameter('publish_when_settled', False)
        # --extra-parameters: as many parameters as the shaper declares, to tell a cost per
        # declared parameter from the rest (bench_load.py --passthrough-extra-parameters).
        for index in range(extra_parameters):
            self.declare_parameter(f'extra_{index:02d}', float(index))
        # --tick-work-us: CPU (Python, GIL held) burnt per tick, to give this node's ticks the
        # cost of the shaper's (bench_load.py --passthrough-tick-work-us): does a call cost a
        # timer more ticks when each tick leaves it less slack?
        self._tick_work_ns = round(1e3 * tick_work_us)
        self._latest = None
        self.received = 0
        self.published = 0
        self.ticks = 0
        self.missed_ticks = 0
        self._period_ns = round(1e9 / rate_hz)
        self._first_tick_ns = None
        if mode == 'timer':
            self.create_timer(1.0 / rate_hz, self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_message(self, msg) -> None:
        self.received += 1
        self._publisher.publish(msg)
        self.published += 1

    def _on_latest(self, msg) -> None:
        self.received += 1
        self._latest = msg

    def _on_tick(self) -> None:
        now = self.get_clock().now()
        now_ns = time.monotonic_ns()
        if self._first_tick_ns is None:
            self._first_tick_ns = now_ns
        self.missed_ticks = max(
            round((now_ns - self._first_tick_ns) / self._period_ns) - self.ticks, 0)
        self.ticks += 1
        if self._tick_work_ns:
            end_ns = time.thread_time_ns() + self._tick_work_ns
            while time.thread_time_ns() < end_ns:
                pass
        if self._latest is not None:
            if self._stamped:
                self._latest.header.stamp = now.to_msg()
            self._publisher.publish(self._latest)
            self.published += 1

    def _publish_diagnostics(self) -> None:
        values = {'received': self.received, 'published': self.published,
                  'ticks': self.ticks, 'missed_ticks': self.missed_ticks}
        status = DiagnosticStatus(name=f'{self.get_name()}: passthrough', values=[
            KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(argv=None) -> int:
    """Run the passthrough node until SIGINT/SIGTERM."""
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--mode', choices=('timer', 'message'), default='message')
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--type', choices=sorted(TYPES), default='float64_multi_array')
    parser.add_argument('--qos-depth', type=int, default=10)
    parser.add_argument('--extra-parameters', type=int, default=0,
                        help='declare this many more (unused) double parameters')
    parser.add_argument('--tick-work-us', type=float, default=0.0,
                        help='burn this much CPU (us, Python) in each timer tick')
    parser.add_argument('--executor', choices=('single_threaded', 'events'),
                        default='single_threaded')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = PassthroughNode(args.mode, args.rate_hz, args.type, args.qos_depth,
                               args.extra_parameters, args.tick_work_us)
        if args.executor == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
            executor.add_node(node)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # The signal handler shut the context down under the executor (as peis_shaper).
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
