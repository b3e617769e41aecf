# Universal Robots UR5 from example-robot-data, all six joints retimed.
# Velocity and effort limits from the URDF. Universal Robots publish no joint acceleration
# limit; 8 rad/s^2 here is a conservative choice of ours (edit it for your arm and payload).
totp_retimer:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
    use_dynamics: true
    sample_period: 0.01
    joint_limits:
      shoulder_pan_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
      shoulder_lift_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
      elbow_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
      wrist_1_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
      wrist_2_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
      wrist_3_joint: {has_acceleration_limits: true, max_acceleration: 8.0}
