# Franka Emika Panda from example-robot-data, retimed on its seven arm joints.
# Velocity and effort limits come from the URDF; acceleration and deceleration limits (rad/s^2)
# and jerk limits (rad/s^3) from Franka's datasheet. The two finger joints are locked closed.
totp_retimer:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
             panda_joint7]
    locked_joint_positions: [0.0, 0.0]  # panda_finger_joint1, panda_finger_joint2 (m)
    velocity_scaling_factor: 1.0
    acceleration_scaling_factor: 1.0
    effort_scaling_factor: 1.0
    jerk_scaling_factor: 1.0
    use_dynamics: true
    sample_period: 0.01
    joint_limits:
      panda_joint1: {has_acceleration_limits: true, max_acceleration: 15.0,
                     has_deceleration_limits: true, max_deceleration: 15.0,
                     has_jerk_limits: true, max_jerk: 7500.0}
      panda_joint2: {has_acceleration_limits: true, max_acceleration: 7.5,
                     has_deceleration_limits: true, max_deceleration: 7.5,
                     has_jerk_limits: true, max_jerk: 3750.0}
      panda_joint3: {has_acceleration_limits: true, max_acceleration: 10.0,
                     has_deceleration_limits: true, max_deceleration: 10.0,
                     has_jerk_limits: true, max_jerk: 5000.0}
      panda_joint4: {has_acceleration_limits: true, max_acceleration: 12.5,
                     has_deceleration_limits: true, max_deceleration: 12.5,
                     has_jerk_limits: true, max_jerk: 6250.0}
      panda_joint5: {has_acceleration_limits: true, max_acceleration: 15.0,
                     has_deceleration_limits: true, max_deceleration: 15.0,
                     has_jerk_limits: true, max_jerk: 7500.0}
      panda_joint6: {has_acceleration_limits: true, max_acceleration: 20.0,
                     has_deceleration_limits: true, max_deceleration: 20.0,
                     has_jerk_limits: true, max_jerk: 10000.0}
      panda_joint7: {has_acceleration_limits: true, max_acceleration: 20.0,
                     has_deceleration_limits: true, max_deceleration: 20.0,
                     has_jerk_limits: true, max_jerk: 10000.0}
