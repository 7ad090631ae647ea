# peis_shaper for a 6-joint arm commanded with sensor_msgs/JointState setpoints (positions and
# velocities), e.g. from a teleop or a joint-space planner, with a flexible first mode at
# about 8 Hz (a light arm carrying a long tool). PEI-IS1 costs no more delay than ZVD (0.13 s
# here) and keeps the residual vibration under 5 % for the mode anywhere from 0.81 to 1.24 x
# omega_n.
#
#   ros2 run peis_ros peis_shaper --ros-args --params-file config/arm_joint_state.yaml \
#     -r joint_command:=/teleop/joint_command
/**:
  ros__parameters:
    shaper: pei
    humps: 1
    zeta: 0.03
    omega_n: 50.0                # rad/s (8 Hz)
    vtol: 0.05
    rate_hz: 125.0               # the arm controller's command rate
    mode: timer
    publish_when_settled: true
    channels: [joint_command]
    joint_command:
      type: joint_state
      input_topic: joint_command
      output_topic: joint_command_shaped
      # Inputs are mapped by name and must name exactly these joints (in any order); the
      # output lists them in this order.
      joints:
        - shoulder_pan_joint
        - shoulder_lift_joint
        - elbow_joint
        - wrist_1_joint
        - wrist_2_joint
        - wrist_3_joint
