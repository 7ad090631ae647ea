"""
What the peis_shaper node reports: /diagnostics statuses and the latched shaper tables.

Built from the node's design, counters and channels (:mod:`peis_ros.node.runtime`); the node
publishes them. See docs/node.md for every key.
"""

import array
from typing import Callable, Dict, List, Mapping, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.config.plan import AxisDesign, PlanDesign, ShaperDesign
from peis_ros.core.discrete import min_sample_rate
from peis_ros.node.channels import DROP_REASONS
from peis_ros.node.parameters import format_value
from peis_ros.node.runtime import Channel
from peis_ros.node.trajectory_channel import status as trajectory_status
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension

__all__ = ['table_message', 'train_message', 'taps_message', 'describe_design',
           'describe_plan', 'reported_shapers', 'axis_labeller', 'shaper_status',
           'channel_status', 'Reports']


def table_message(rows: Dict[str, np.ndarray], column_label: str) -> Float64MultiArray:
    """
    Return equal-length rows as a row-major Float64MultiArray with a labelled layout.

    ``dim[0]`` is the rows (its label the row names joined by commas, e.g.
    ``'time_s,amplitude'``), ``dim[1]`` the columns (``column_label``).
    """
    names = list(rows)
    data = np.vstack([np.asarray(rows[name], dtype=np.float64) for name in names])
    columns = data.shape[1]
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=','.join(names), size=len(names), stride=data.size),
        MultiArrayDimension(label=column_label, size=columns, stride=columns),
    ]
    # As bytes: a list of floats costs the message conversion ~20 us per hundred values.
    msg.data = array.array('d', data.tobytes())
    return msg


Labels = Optional[Mapping[str, Callable[[int], str]]]


def axis_labeller(channel: Channel) -> Callable[[int], str]:
    """Return the label of a channel's axis ``i``: its joint name, '' when it has none."""
    def label(axis: int) -> str:
        joints = getattr(channel.codec, 'joints', None)
        return joints[axis] if joints and axis < len(joints) else ''
    return label


def _shared_table(shapers: List[Tuple[AxisDesign, List[str]]], rows, column_label: str,
                  ) -> Float64MultiArray:
    """
    Return several shapers' tables side by side: row ``shaper`` is each column's shaper.

    ``rows(design)`` gives one shaper's rows; dimension 2 + i (size: shaper i's columns)
    is labelled with what shaper i serves, e.g. ``shaper 1: pei2*zvd serves arm[1] (elbow)``.
    """
    tables = [rows(design) for design, _ in shapers]
    names = ['shaper'] + list(tables[0])
    joined = {name: np.concatenate([np.full(len(next(iter(t.values()))), float(i))
                                    if name == 'shaper' else t[name]
                                    for i, t in enumerate(tables)]) for name in names}
    message = table_message(joined, column_label)
    for index, ((design, served), table) in enumerate(zip(shapers, tables)):
        size = len(next(iter(table.values())))
        message.layout.dim.append(MultiArrayDimension(
            label=f'shaper {index}: {design.active_train.name} serves {", ".join(served)}',
            size=size, stride=size))
    return message


def _train_rows(design) -> Dict[str, np.ndarray]:
    train = design.active_train
    return {'time_s': train.times, 'amplitude': train.amplitudes}


def _taps_rows(design) -> Dict[str, np.ndarray]:
    discrete = design.active_discrete
    delays = np.asarray(discrete.delays, dtype=np.float64)
    return {'delay_samples': delays, 'time_s': delays * discrete.sample_period,
            'weight': discrete.weights}


def train_message(design, labels: Labels = None) -> Float64MultiArray:
    """
    Return the active impulse train(s) (~/impulse_train): time_s and amplitude rows.

    ``design``: a ShaperDesign, or the node's PlanDesign. One shaper for everything: the
    2 x N table; with shaper auto, a third dimension (size 1) whose label says why this
    shaper. Several (per-axis values, extra modes on some channels): every distinct shaper
    side by side with what it serves (see _shared_table).
    """
    if isinstance(design, PlanDesign):
        shapers = design.distinct(labels)
        if len(shapers) > 1:
            return _shared_table(shapers, _train_rows, 'impulse')
        design = shapers[0][0]
    train = design.active_train
    message = table_message(_train_rows(design), 'impulse')
    if 'auto_report' in train.design:
        message.layout.dim.append(MultiArrayDimension(
            label=train.design['auto_report'], size=1, stride=1))
    return message


def taps_message(design, labels: Labels = None) -> Float64MultiArray:
    """Return the active discrete taps (~/discrete_taps): delay_samples, time_s, weight."""
    if isinstance(design, PlanDesign):
        shapers = design.distinct(labels)
        if len(shapers) > 1:
            return _shared_table(shapers, _taps_rows, 'tap')
        design = shapers[0][0]
    return table_message(_taps_rows(design), 'tap')


def describe_plan(plan_design: PlanDesign, labels: Labels = None) -> str:
    """Return one line saying what the node shapes every channel and axis with."""
    shapers = plan_design.distinct(labels)
    if len(shapers) == 1 and len(shapers[0][0].designs) == 1:
        # The one shaper in force (a channel's own omega_n or a schedule's, if it has one).
        return describe_design(shapers[0][0].designs[0])
    return '; '.join(f'{design.describe()} for {", ".join(served)}'
                     for design, served in shapers)


def reported_shapers(plan_design: PlanDesign) -> tuple:
    """
    Return what the latched tables and the 'now shaping with' line of ``plan_design`` show.

    Per channel and axis: the active taps and train, the configured train (a disabled
    shaper names it) and the auto report. Two plan designs with equal values publish the
    same tables and streams: a retune between them swaps and republishes nothing.
    """
    return tuple((channel, tuple((d.active_discrete, d.active_train, d.train,
                                  d.train.design.get('auto_report', '')) for d in designs))
                 for channel, designs in plan_design.channels)


def describe_design(design: ShaperDesign) -> str:
    """Return one line saying what the node shapes with."""
    if not design.config.enabled:
        return f'shaping disabled (bypass; configured {design.train.name})'
    train = design.train
    extra = ''.join(f', {key}={train.design[key]:.6g}' for key in ('eps', 'delta')
                    if key in train.design)
    why = f"; {train.design['auto_report']}" if 'auto_report' in train.design else ''
    return (f'{train.name} ({len(train)} impulses over {train.duration:.6g} s{extra}; '
            f'{len(design.discrete)} taps{why})')


def _status(level, name: str, message: str, hardware_id: str,
            values: Mapping[str, str]) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in values.items()])


def shaper_status(node_name: str, hardware_id: str, design: ShaperDesign,
                  counters: Mapping[str, str]) -> DiagnosticStatus:
    """Return the ``<node>: shaper`` status: the design and the node-wide ``counters``."""
    config = design.config
    train = design.train
    values = {
        'active': train.name if config.enabled else 'none',
        'shaper': config.shaper, 'enabled': format_value(config.enabled),
        'humps': str(config.humps), 'zeta': repr(config.zeta),
        'omega_n_rad_s': repr(config.omega_n), 'vtol': repr(config.vtol),
        'design': config.design, 'discretization': config.discretization,
        'eps': repr(float(train.design['eps'])) if 'eps' in train.design else '',
        'delta': repr(float(train.design['delta'])) if 'delta' in train.design else '',
        'duration_s': repr(design.active_train.duration),
        'impulses': str(len(design.active_train)),
        'taps': str(len(design.active_discrete)),
        **counters,
        # si and auto: the band; auto: what it chose, its worst V on the band and why.
        'uncertainty': repr(config.uncertainty),
        'auto_choice': str(train.design.get('auto_choice', '')),
        'auto_worst_v': repr(float(train.design['auto_worst']))
        if 'auto_worst' in train.design else '',
        'auto_report': str(train.design.get('auto_report', '')),
    }
    values['min_rate_hz'] = repr(float(min_sample_rate(train)))
    return _status(DiagnosticStatus.OK, f'{node_name}: shaper', describe_design(design),
                   hardware_id, values)


def channel_status(node_name: str, hardware_id: str, channel: Channel,
                   designs: Tuple[AxisDesign, ...] = ()) -> DiagnosticStatus:
    """
    Return the ``<node>: channel <name>`` status; warns of drops since the last report.

    ``designs``: the channel's axis shapers (one for all axes, or one per axis): key
    ``shaper`` says ``all axes: ...`` or ``per axis``, then ``shaper[i] (joint)``,
    ``duration_s[i]`` and ``taps[i]`` for each axis.
    """
    new_drops = channel.new_drops()
    level = DiagnosticStatus.OK
    message = 'waiting for the first input' if channel.stream is None else 'shaping'
    mode_warning = channel.mode_warning()
    if new_drops:
        level = DiagnosticStatus.WARN
        reasons = ', '.join(f'{r} {channel.dropped[r]}' for r in DROP_REASONS
                            if channel.dropped[r])
        message = f'dropped {new_drops} input messages since the last report ({reasons})'
    elif mode_warning:
        level, message = DiagnosticStatus.WARN, mode_warning
    values = {
        'type': channel.codec.type_name,
        'input_topic': channel.input_topic,
        'output_topic': channel.output_topic,
        'values': str(channel.codec.size or 0),
        'received': str(channel.received),
        'published': str(channel.published),
        'dropped': str(channel.dropped_total),
        'publishers': str(channel.publishers),
        'publishers_seen': str(channel.publishers_seen),
    }
    if channel.codec.stamps is not None:
        values['stamp_resyncs'] = str(channel.codec.stamps.resyncs)
    values['interface'] = 'velocity' if channel.velocity else 'position'
    values.update(channel.mode_values())
    values.update({f'dropped_{r}': str(channel.dropped[r]) for r in DROP_REASONS})
    if len(designs) == 1:
        values['shaper'] = f'all axes: {designs[0].describe()}'
        values['duration_s'] = repr(designs[0].active_discrete.duration)
        values['taps'] = str(len(designs[0].active_discrete))
    elif designs:
        values['shaper'] = 'per axis'
        label = axis_labeller(channel)
        for axis, design in enumerate(designs):
            name = f'[{axis}]' + (f' ({label(axis)})' if label(axis) else '')
            values[f'shaper{name}'] = design.describe()
            values[f'duration_s{name}'] = repr(design.active_discrete.duration)
            values[f'taps{name}'] = str(len(design.active_discrete))
    return _status(level, f'{node_name}: channel {channel.name}', message, hardware_id, values)


class Reports:
    """The publishers of the latched ~/impulse_train and ~/discrete_taps, and of /diagnostics."""

    def __init__(self, node):
        self._node = node
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        # Without rclpy's default QoS-event handlers (they only log incompatible QoS): the
        # single-threaded executor walks every handler on every wake-up, a cost per sample
        # (docs/benchmarks.md). The channels keep theirs.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._train = node.create_publisher(
            Float64MultiArray, '~/impulse_train', latched, event_callbacks=quiet)
        self._taps = node.create_publisher(
            Float64MultiArray, '~/discrete_taps', latched, event_callbacks=quiet)
        self._diagnostics = node.create_publisher(
            DiagnosticArray, '/diagnostics', 10, event_callbacks=quiet)

    def publish_shaper(self, plan_design: PlanDesign, labels: Labels = None) -> None:
        """Publish the tables of every distinct shaper of ``plan_design``."""
        self._train.publish(train_message(plan_design, labels))
        self._taps.publish(taps_message(plan_design, labels))

    def publish_diagnostics(self, design: ShaperDesign, plan_design: PlanDesign,
                            channels: List[Channel], counters: Dict[str, str],
                            trajectories=(), extra: List[DiagnosticStatus] = ()) -> None:
        """Publish the node's status (``counters``), each channel's and trajectory's, ``extra``."""
        node = self._node
        name, hardware_id = node.get_name(), node.get_fully_qualified_name()
        self._diagnostics.publish(DiagnosticArray(
            header=Header(stamp=node.get_clock().now().to_msg()),
            status=[shaper_status(name, hardware_id, design, counters)]
            + [channel_status(name, hardware_id, c, plan_design.axis_designs(c.name))
               for c in channels]
            + [trajectory_status(name, hardware_id, c) for c in trajectories] + list(extra)))
