"""
The node's pure parts: message <-> vector codecs (peis_ros.channels) and parameter checks.

No ROS graph: messages are built and read in-process.
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
import numpy as np
from peis_ros.channels import InputRejected, make_codec
from peis_ros.params import build_shaper, channel_parameters, check_channel_name
from peis_ros.params import CHANNEL_TYPES, interface_parameter, known_parameter_names
from peis_ros.params import ConfigError, NODE_PARAMETERS, ShaperConfig
from peis_ros.params import unknown_parameters_error
import pytest
from rcl_interfaces.msg import ParameterType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension


def _rejected(codec, msg):
    with pytest.raises(InputRejected) as error:
        codec.decode(msg)
    return error.value.reason


def test_float64():
    codec = make_codec('float64')
    assert codec.size == 1
    np.testing.assert_array_equal(codec.decode(Float64(data=2.5)), [2.5])
    assert codec.encode(np.array([1.25])).data == 1.25
    assert _rejected(codec, Float64(data=math.nan)) == 'non_finite'


def test_float64_multi_array_first_message_fixes_length():
    codec = make_codec('float64_multi_array', max_axes=4)
    assert _rejected(codec, Float64MultiArray()) == 'empty'
    assert _rejected(codec, Float64MultiArray(data=[0.0] * 5)) == 'too_large'
    assert _rejected(codec, Float64MultiArray(data=[0.0, math.inf])) == 'non_finite'
    assert codec.size is None  # rejected messages fix nothing
    msg = Float64MultiArray(data=[1.0, 2.0, 3.0])
    msg.layout.dim = [MultiArrayDimension(label='joints', size=3, stride=3)]
    np.testing.assert_array_equal(codec.decode(msg), [1.0, 2.0, 3.0])
    assert codec.size == 3
    assert _rejected(codec, Float64MultiArray(data=[1.0, 2.0])) == 'wrong_length'
    out = codec.encode(np.array([4.0, 5.0, 6.0]))
    assert list(out.data) == [4.0, 5.0, 6.0]
    assert out.layout.dim[0].label == 'joints'


def test_axes_parameter_fixes_length_before_the_first_message():
    codec = make_codec('float64_multi_array', axes=2)
    assert codec.size == 2
    assert _rejected(codec, Float64MultiArray(data=[1.0, 2.0, 3.0])) == 'wrong_length'


def test_twist_and_twist_stamped():
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.5, -0.25
    codec = make_codec('twist')
    values = codec.decode(twist)
    np.testing.assert_array_equal(values, [0.5, 0, 0, 0, 0, -0.25])
    assert codec.encode(values) == twist
    stamped = TwistStamped(twist=twist)
    stamped.header.frame_id = 'trolley'
    codec = make_codec('twist_stamped')
    values = codec.decode(stamped)
    out = codec.encode(values, Time(sec=7, nanosec=5))
    assert out.header.frame_id == 'trolley'
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (7, 5)
    assert out.twist == twist
    bad = TwistStamped()
    bad.twist.linear.y = math.nan
    assert _rejected(codec, bad) == 'non_finite'


def test_joint_state_maps_configured_joints_by_name():
    codec = make_codec('joint_state', joints=['a', 'b', 'c'])
    msg = JointState(name=['c', 'a', 'b'], position=[3.0, 1.0, 2.0], velocity=[0.3, 0.1, 0.2])
    np.testing.assert_array_equal(codec.decode(msg), [1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    assert codec.fields == ('position', 'velocity') and codec.size == 6
    out = codec.encode(np.array([1.5, 2.5, 3.5, 0.0, 0.0, 0.0]), Time(sec=1))
    assert list(out.name) == ['a', 'b', 'c']
    assert list(out.position) == [1.5, 2.5, 3.5] and list(out.velocity) == [0.0] * 3
    assert len(out.effort) == 0
    cases = {
        'unknown_joint': JointState(name=['a', 'b', 'x'], position=[0.0] * 3,
                                    velocity=[0.0] * 3),
        'missing_joint': JointState(name=['a', 'b'], position=[0.0] * 2, velocity=[0.0] * 2),
        'duplicate_joint': JointState(name=['a', 'a', 'b'], position=[0.0] * 3,
                                      velocity=[0.0] * 3),
        'wrong_length': JointState(name=['a', 'b', 'c'], position=[0.0] * 3),
        'empty': JointState(),
    }
    for reason, bad in cases.items():
        assert _rejected(codec, bad) == reason
    assert _rejected(codec, JointState(position=[0.0] * 3, velocity=[0.0] * 3)) == \
        'missing_joint'


def test_joint_state_first_message_fixes_names_and_fields():
    codec = make_codec('joint_state')
    np.testing.assert_array_equal(
        codec.decode(JointState(name=['x', 'y'], velocity=[1.0, 2.0])), [1.0, 2.0])
    assert codec.fields == ('velocity',) and codec.joints == ('x', 'y')
    assert _rejected(codec, JointState(name=['x', 'y'], position=[0.0, 0.0],
                                       velocity=[0.0, 0.0])) == 'wrong_length'
    np.testing.assert_array_equal(
        codec.decode(JointState(name=['y', 'x'], velocity=[2.0, 1.0])), [1.0, 2.0])


def test_joint_state_without_names_is_mapped_by_index():
    codec = make_codec('joint_state')
    np.testing.assert_array_equal(codec.decode(JointState(position=[1.0, 2.0])), [1.0, 2.0])
    assert _rejected(codec, JointState(position=[1.0, 2.0, 3.0])) == 'wrong_length'
    assert _rejected(codec, JointState(name=['a', 'b'], position=[1.0, 2.0])) == \
        'unknown_joint'
    assert codec.encode(np.array([0.5, 0.25])).name == []


def test_make_codec_refuses_impossible_layouts():
    with pytest.raises(ValueError, match='not one of'):
        make_codec('pose')
    with pytest.raises(ValueError, match='6 values'):
        make_codec('twist', axes=3)
    with pytest.raises(ValueError, match='only for joint_state'):
        make_codec('float64_multi_array', joints=['a'])
    with pytest.raises(ValueError, match='twice'):
        make_codec('joint_state', joints=['a', 'a'])
    with pytest.raises(ValueError, match='axes=3'):
        make_codec('joint_state', axes=3, joints=['a', 'b'])


# ----------------------------------------------------------------------------------------------
# Parameters.

def _config(**changes):
    values = {'shaper': 'pei', 'humps': 2, 'zeta': 0.05, 'omega_n': 12.566370614359172,
              'vtol': 0.05, 'design': 'exact', 'discretization': 'exact', 'enabled': True}
    values.update(changes)
    return ShaperConfig(**values)


def test_build_shaper_reports_the_core_reason():
    design = build_shaper(_config(), 0.01)
    assert design.train.name == 'pei2' and len(design.discrete) > 8
    with pytest.raises(ConfigError, match='need >= 184 Hz'):
        build_shaper(_config(omega_n=400.0), 0.05)
    with pytest.raises(ConfigError, match='no solution above'):
        build_shaper(_config(humps=3, vtol=0.4), 0.01)
    with pytest.raises(ConfigError, match="shaper='pie' is not one of"):
        build_shaper(_config(shaper='pie'), 0.01)


@pytest.mark.parametrize('shaper', ['pei', 'zv', 'zvd', 'zvdd', 'zvddd', 'ei', 'ei2', 'ei3', 'si',
                                    'auto'])
def test_every_shaper_builds_at_the_default_parameters(shaper):
    design = build_shaper(_config(shaper=shaper), 0.01)
    assert len(design.active_discrete) >= len(design.train) > 1
    assert math.isclose(sum(design.discrete.weights), 1.0, abs_tol=1e-12)


def test_disabled_design_is_the_identity():
    design = build_shaper(_config(enabled=False), 0.01)
    assert len(design.active_train) == 1 and len(design.active_discrete) == 1
    assert design.train.name == 'pei2'  # still designed, ready to re-enable
    none = build_shaper(_config(shaper='none'), 0.01)
    assert len(none.active_discrete) == 1


def test_descriptors_are_static_with_ranges():
    for spec in NODE_PARAMETERS + channel_parameters('arm', 256):
        descriptor = spec.descriptor()
        assert descriptor.description and not descriptor.dynamic_typing
        assert descriptor.type == spec.parameter_type
        if spec.minimum is not None:
            ranges = descriptor.integer_range or descriptor.floating_point_range
            assert len(ranges) == 1
    joints = [s for s in channel_parameters('arm', 256) if s.name == 'arm.joints'][0]
    assert joints.parameter_type == ParameterType.PARAMETER_STRING_ARRAY


def test_interface_defaults_by_type():
    for channel_type in CHANNEL_TYPES:
        spec = interface_parameter('arm', channel_type)
        assert spec.name == 'arm.interface' and spec.read_only
        assert spec.choices == ('position', 'velocity')
        expected = 'velocity' if channel_type in ('twist', 'twist_stamped') else 'position'
        assert spec.default == expected, channel_type


def test_unknown_parameters_are_named_with_the_closest_known_one():
    known = known_parameter_names(['trolley'])
    assert 'trolley.interface' in known and 'trolley.joints' in known
    assert unknown_parameters_error(['omega_n', 'trolley.type'], known) is None
    assert unknown_parameters_error(['use_sim_time', 'start_type_description_service',
                                     'qos_overrides./setpoint.publisher.depth'], known) is None
    assert unknown_parameters_error(['omegan_n'], known) == \
        "unknown parameter 'omegan_n' (did you mean 'omega_n'?)"
    assert unknown_parameters_error(['trolly.type', 'xyzzy'], known) == \
        "unknown parameters 'trolly.type' (did you mean 'trolley.type'?), 'xyzzy'"


def test_channel_names():
    assert check_channel_name('arm_1') == 'arm_1'
    for bad in ('1arm', 'arm/left', '', 'zeta'):
        with pytest.raises(ConfigError):
            check_channel_name(bad)
