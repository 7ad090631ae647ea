"""
What the peis_shaper node reports: /diagnostics statuses and the latched shaper tables.

Built from the node's design, counters and channels (:mod:`peis_ros.runtime`); the node
publishes them. See docs/node.md for every key.
"""

from typing import Dict, Mapping

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from peis_ros.channels import DROP_REASONS
from peis_ros.config import ShaperDesign
from peis_ros.discrete import min_sample_rate
from peis_ros.params import format_value
from peis_ros.runtime import Channel
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

__all__ = ['table_message', 'train_message', 'taps_message', 'describe_design',
           'shaper_status', 'channel_status']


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
    msg.data = data.ravel().tolist()
    return msg


def train_message(design: ShaperDesign) -> Float64MultiArray:
    """
    Return the active impulse train (~/impulse_train): time_s and amplitude rows.

    With shaper auto, a third dimension (size 1) whose label says why this shaper.
    """
    train = design.active_train
    message = table_message({'time_s': train.times, 'amplitude': train.amplitudes}, 'impulse')
    if 'auto_report' in train.design:
        message.layout.dim.append(MultiArrayDimension(
            label=train.design['auto_report'], size=1, stride=1))
    return message


def taps_message(design: ShaperDesign) -> Float64MultiArray:
    """Return the active discrete taps (~/discrete_taps): delay_samples, time_s, weight."""
    discrete = design.active_discrete
    delays = np.asarray(discrete.delays, dtype=np.float64)
    return table_message({'delay_samples': delays, 'time_s': delays * discrete.sample_period,
                          'weight': discrete.weights}, 'tap')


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


def channel_status(node_name: str, hardware_id: str, channel: Channel) -> DiagnosticStatus:
    """Return the ``<node>: channel <name>`` status; warns of drops since the last report."""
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
    return _status(level, f'{node_name}: channel {channel.name}', message, hardware_id, values)
