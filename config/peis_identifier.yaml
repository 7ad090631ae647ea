# peis_identifier: identifies the plant's modes from a measurement after each move of the
# shaper's output, and (apply: true) retunes the peis_shaper node's omega_n and zeta (node-wide,
# or one axis's element of <channel>.omega_n and .zeta).
#
#   ros2 run peis_ros peis_identifier --ros-args --params-file config/peis_identifier.yaml
#
# This file matches config/peis_shaper.yaml (one Float64MultiArray stream at 100 Hz) and a
# Float64 measurement of the deflection at the same rate. For an IMU, set measurement.type imu,
# measurement.field linear_acceleration, measurement.axes [x] and measurement.rate_hz to the
# IMU's rate.
/**:
  ros__parameters:
    measurement:
      type: float64               # float64, float64_multi_array, joint_state or imu
      topic: measurement
      field: ''                   # imu: linear_acceleration/angular_velocity; joint_state:
                                  # position/velocity/effort
      axes: ['0']                 # imu: x/y/z; joint_state: joint names; arrays: indices
      rate_hz: 100.0              # one sample per message at this rate
    command:
      type: float64_multi_array
      topic: setpoint_shaped      # the shaper's output
      index: 0
    window:
      kind: residual              # residual (after moves) or input_output (moves included)
      min_s: 1.0                  # longer than the gaps between a shaped command's steps
      max_s: 2.0
      settle_s: 0.02
      lead_s: 0.1
    rest_tolerance: 1.0e-09
    max_modes: 3
    trend_order: 1
    min_significance: 50.0

    # Retuning (apply: false only reports on ~/modes and /diagnostics).
    apply: false
    target_node: peis_shaper
    target:
      axis: 0                     # the measured axis whose strongest mode retunes the target
      omega_n_parameter: omega_n  # node-wide omega_n and zeta (target.channel empty)
      zeta_parameter: zeta
      channel: ''                 # or retune one axis: a channel of the shaper (e.g. arm) and
      joint: ''                   # the joint (elbow) or index of its <channel>.omega_n/.zeta
      schedule: ''                # or a table schedule of the shaper (rope): the mode goes into
                                  # its table at the variable's value during the window
      variable_tolerance: 0.01    # schedule: the most the variable may move in a window
    min_confidence: 0.9           # P(true frequency within 1 % of the estimate)
    max_relative_change: 0.3      # larger changes are clipped to 30 % per retune
    min_interval_s: 1.0
    hysteresis: 0.02              # no retune for less than 2 % change
    retune_zeta: true
    zeta_hysteresis: 0.02
