# peis_shaper for an overhead crane trolley driven by geometry_msgs/TwistStamped velocity
# commands: the payload swings like a pendulum, omega_n = sqrt(g / L). With a 4 m cable that is
# 1.566 rad/s (0.25 Hz), practically undamped. The cable length changes from lift to lift, so
# the three-hump PEI shaper (PEI-IS3) is used: it keeps the residual swing under 5 % of the
# unshaped one for 0.61..2.25 x omega_n, i.e. cable lengths from about 0.8 m to 10.7 m, at the
# price of 4 half periods (8 s) of shaping delay.
#
#   ros2 run peis_ros peis_shaper --ros-args --params-file config/crane_twist_stamped.yaml
#
# Retune for another cable length L (m): ros2 param set /peis_shaper omega_n <sqrt(9.81 / L)>
/**:
  ros__parameters:
    shaper: pei
    humps: 3
    zeta: 0.0
    omega_n: 1.566               # rad/s: sqrt(9.81 / 4.0)
    vtol: 0.05
    rate_hz: 50.0
    mode: timer
    publish_when_settled: true
    input_timeout_s: 0.5         # no command for 0.5 s: bring the trolley to a shaped stop
    channels: [trolley]
    trolley:
      type: twist_stamped
      input_topic: cmd_vel
      output_topic: cmd_vel_shaped
